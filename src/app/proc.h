/* Other programs the application runs (colmap, ffmpeg): found on PATH, started with
 * fork and exec of an argument vector (no shell, so no quoting of paths),
 * their output appended to a log file or discarded. */
#ifndef NC_APP_PROC_H
#define NC_APP_PROC_H

#include <stddef.h>

/* an explicit path (with a '/') if executable, else the first `name` on PATH;
 * 1 if found */
int nc_find_program(const char *name, char *out, size_t len);
/* Run exe with argv (NULL-terminated, argv[0] the program), stdin from
 * /dev/null, stdout and stderr appended to `log` (NULL: discarded), with
 * the environment plus QT_QPA_PLATFORM=offscreen (headless).  Returns the
 * wait status as waitpid gives it, or -1 when it could not be started. */
int nc_run_program(const char *exe, char *const *argv, const char *log);

#endif
