/* Shared by the fuzz targets: a private scratch directory and the check
 * every target makes on failure (one line, naming something). */
#ifndef NERFCL_FUZZ_UTIL_H
#define NERFCL_FUZZ_UTIL_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <errno.h>
#include <dirent.h>
#include <sys/stat.h>

#include "nerfcl/status.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static char fz_dir_path[512];

/* a directory and what it holds (the targets write files and
 * subdirectories only; links are removed, never followed) */
static inline void fz_rmtree(const char *dir)
{
    DIR *d = opendir(dir);
    if (d) {
        struct dirent *e;
        char p[1024];
        struct stat st;
        while ((e = readdir(d)))
            if (strcmp(e->d_name, ".") && strcmp(e->d_name, "..")) {
                snprintf(p, sizeof p, "%s/%s", dir, e->d_name);
                if (lstat(p, &st) == 0 && S_ISDIR(st.st_mode))
                    fz_rmtree(p);
                else
                    unlink(p);
            }
        closedir(d);
    }
    rmdir(dir);
}

/* the scratch directory, removed at exit; a crash keeps it */
static inline void fz_cleanup(void)
{
    fz_rmtree(fz_dir_path);
}

/* $TMPDIR/nerfcl-fuzz-<pid>, created on first use, removed at exit */
static inline const char *fz_dir(void)
{
    if (!fz_dir_path[0]) {
        const char *t = getenv("TMPDIR");
        snprintf(fz_dir_path, sizeof fz_dir_path, "%s/nerfcl-fuzz-%d", t && *t ? t : "/tmp", (int)getpid());
        if (mkdir(fz_dir_path, 0700) != 0 && errno != EEXIST)
            abort();
        atexit(fz_cleanup);
    }
    return fz_dir_path;
}

static inline void fz_write(const char *path, const uint8_t *data, size_t size)
{
    FILE *f = fopen(path, "wb");
    if (!f)
        abort();
    if (size && fwrite(data, 1, size, f) != size)
        abort();
    fclose(f);
}

/* a failure must leave one line of text */
static inline void fz_check_error(nc_status s)
{
    if (s == NC_OK)
        return;
    const char *e = nc_last_error();
    if (!e[0] || strchr(e, '\n'))
        abort();
}

#endif
