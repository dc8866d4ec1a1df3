/* Shared by the fuzz targets: a private scratch directory and the check
 * every target makes on failure (one line, naming something). */
#ifndef NERFCL_FUZZ_UTIL_H
#define NERFCL_FUZZ_UTIL_H

#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "nerfcl/status.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

/* $TMPDIR/nerfcl-fuzz-<pid>, created on first use */
static inline const char *fz_dir(void)
{
    static char dir[512];
    if (!dir[0]) {
        const char *t = getenv("TMPDIR");
        snprintf(dir, sizeof dir, "%s/nerfcl-fuzz-%d", t && *t ? t : "/tmp", (int)getpid());
        char cmd[600];
        snprintf(cmd, sizeof cmd, "mkdir -p '%s'", dir);
        if (system(cmd) != 0)
            abort();
    }
    return dir;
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
