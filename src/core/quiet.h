/* fd 2 silenced while a library that prints on its own runs (image
 * decoders, OpenCL compilers): process-wide and counted, so threads (one
 * per device) may overlap: the first in redirects, the last out restores. */
#ifndef NC_CORE_QUIET_H
#define NC_CORE_QUIET_H
#ifdef __cplusplus
extern "C" {
#endif
void nc_quiet_stderr_begin(void);
void nc_quiet_stderr_end(void);
#ifdef __cplusplus
}
#endif
#endif
