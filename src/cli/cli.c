/* The front ends' shared printing and value parsing (cli.h). */
#include "cli.h"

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

int nc_cli_port(const char *cmd, const char *v, int *port)
{
    char *e;
    long p = strtol(v, &e, 10);
    if (!*v || *e || p < 0 || p > 65535) {
        fprintf(stderr, "%s: --port must be 0..65535 (got '%s')\n", cmd, v);
        return 0;
    }
    *port = (int)p;
    return 1;
}
