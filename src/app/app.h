/* How the application layer speaks to the front end that drives it: what it
 * decided and why, what it did (say), what went wrong but did not stop it
 * (warn).  Failures are returned as nc_status with nc_last_error() naming
 * the file; printing belongs to the front end (src/cli). */
#ifndef NC_APP_APP_H
#define NC_APP_APP_H

#include <stddef.h>

/* a macro's value as a string literal, commas kept (a default spelled once,
 * in its header, and in the usage text and the command line built from it) */
#define NC_STR_(...) #__VA_ARGS__
#define NC_STR(...) NC_STR_(__VA_ARGS__)

typedef struct {
    /* text as it is to be shown: a line ends in '\n' (a long stage's start may not) */
    void (*say)(void *user, const char *text);
    void (*warn)(void *user, const char *text); /* one line, no program name, no '\n' */
    void *user;
} nc_app_out;

/* printf-like into o (NULL or a NULL sink: nothing) */
void nc_say(const nc_app_out *o, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
void nc_warn(const nc_app_out *o, const char *fmt, ...) __attribute__((format(printf, 2, 3)));

double nc_now(void);                /* monotonic seconds */
int nc_mkdir_p(const char *path);   /* 0 when the directory exists afterwards */
int nc_is_dir(const char *path);
int nc_remove_tree(const char *path); /* rm -rf, for work directories; 0 when gone */
#endif
