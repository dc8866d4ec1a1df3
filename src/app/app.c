/* The application layer's small shared pieces (app.h). */
#define _POSIX_C_SOURCE 200809L
#include "app.h"

#include <dirent.h>
#include <errno.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

static void emit(const nc_app_out *o, int warn, const char *fmt, va_list ap)
{
    void (*f)(void *, const char *) = o ? (warn ? o->warn : o->say) : NULL;
    if (!f)
        return;
    char buf[8192];
    vsnprintf(buf, sizeof buf, fmt, ap);
    f(o->user, buf);
}

void nc_say(const nc_app_out *o, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    emit(o, 0, fmt, ap);
    va_end(ap);
}

void nc_warn(const nc_app_out *o, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    emit(o, 1, fmt, ap);
    va_end(ap);
}

double nc_now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int nc_mkdir_p(const char *path)
{
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s", path);
    for (char *p = tmp + 1; *p; p++)
        if (*p == '/') {
            *p = 0;
            mkdir(tmp, 0755);
            *p = '/';
        }
    return mkdir(tmp, 0755) == 0 || (errno == EEXIST && nc_is_dir(tmp)) ? 0 : -1;
}

int nc_is_dir(const char *p)
{
    struct stat sb;
    return stat(p, &sb) == 0 && S_ISDIR(sb.st_mode);
}

int nc_remove_tree(const char *p)
{
    struct stat sb;
    if (lstat(p, &sb) != 0)
        return errno == ENOENT ? 0 : -1;
    if (S_ISDIR(sb.st_mode)) {
        DIR *d = opendir(p);
        if (!d)
            return -1;
        struct dirent *e;
        int rc = 0;
        while ((e = readdir(d))) {
            if (!strcmp(e->d_name, ".") || !strcmp(e->d_name, ".."))
                continue;
            char c[4200];
            snprintf(c, sizeof c, "%s/%s", p, e->d_name);
            rc |= nc_remove_tree(c);
        }
        closedir(d);
        return rc | rmdir(p);
    }
    return unlink(p);
}
