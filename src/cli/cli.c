/* The front ends' shared printing and value parsing (cli.h). */
#include "cli.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

static int open_line; /* a progress line drawn without its newline */
static struct nc_dist *dist;

struct nc_dist *nc_cli_dist(void) { return dist; }
void nc_cli_set_dist(struct nc_dist *d) { dist = d; }

int nc_cli_is_tty(void) { return isatty(fileno(stdout)); }

static void say(void *user, const char *text)
{
    (void)user;
    nc_cli_progress_end();
    fputs(text, stdout);
    fflush(stdout);
}

static void warn(void *user, const char *text)
{
    nc_cli_progress_end();
    fprintf(stderr, "%s: %s\n", (const char *)user, text);
}

nc_app_out nc_cli_out(const char *cmd)
{
    nc_app_out o = {say, warn, (void *)cmd};
    return o;
}

void nc_cli_progress(const char *line)
{
    if (nc_cli_is_tty()) {
        printf("\r%s   ", line);
        open_line = 1;
    } else
        printf("%s\n", line);
    fflush(stdout);
}

void nc_cli_progress_end(void)
{
    if (open_line)
        printf("\n");
    open_line = 0;
}

int nc_cli_fail(const char *cmd, nc_status s)
{
    nc_cli_progress_end();
    fprintf(stderr, "%s: %s\n", cmd, nc_last_error());
    return s == NC_ERR_NUMERIC ? 3 : 2;
}

int nc_cli_port(const char *cmd, const char *v, int *port) { return nc_cli_int(cmd, "--port", v, 0, 65535, port); }

int nc_cli_int(const char *cmd, const char *opt, const char *v, long lo, long hi, int *out)
{
    char *e;
    errno = 0;
    long n = strtol(v, &e, 10);
    if (!*v || *e || errno || n < lo || n > hi) {
        fprintf(stderr, "%s: %s %s: a whole number, %ld..%ld\n", cmd, opt, v, lo, hi);
        return 0;
    }
    *out = (int)n;
    return 1;
}

int nc_cli_real(const char *cmd, const char *opt, const char *v, double lo, double hi, double *out)
{
    char *e;
    double x = strtod(v, &e);
    if (!*v || *e || !isfinite(x) || x < lo || x > hi) {
        fprintf(stderr, "%s: %s %s: a number, %g..%g\n", cmd, opt, v, lo, hi);
        return 0;
    }
    *out = x;
    return 1;
}
