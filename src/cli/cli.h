/* What the front ends share: the printing of what the application layer
 * says (stdout) and warns (stderr, after the command's name), and the
 * parsing of option values. */
#ifndef NC_CLI_CLI_H
#define NC_CLI_CLI_H
#include "nerfcl/status.h"
#include "../app/app.h"

/* a sink for the command `cmd` ("nerfcl", "nerfcl colmap"); a warning on a
 * terminal first ends a progress line that nc_cli_progress left open */
nc_app_out nc_cli_out(const char *cmd);
/* a progress line: redrawn in place on a terminal, a line of its own otherwise */
void nc_cli_progress(const char *line);
void nc_cli_progress_end(void);
int nc_cli_is_tty(void);
/* "cmd: <the last error>" on stderr; returns 2 (3 for a numeric stop) */
int nc_cli_fail(const char *cmd, nc_status s);
/* under mpirun: this process's rank and the run's ranks (NULL: one process) */
struct nc_dist *nc_cli_dist(void);
void nc_cli_set_dist(struct nc_dist *d);
/* --port P (0..65535) into *port; prints the refusal and returns 0 when bad */
int nc_cli_port(const char *cmd, const char *v, int *port);
/* --opt V as a whole number (a real) in lo..hi into *out; prints
 * "cmd: OPT V: a whole number, LO..HI" and returns 0 when V is not one */
int nc_cli_int(const char *cmd, const char *opt, const char *v, long lo, long hi, int *out);
int nc_cli_real(const char *cmd, const char *opt, const char *v, double lo, double hi, double *out);
#endif
