/* Status codes and the thread-local last error line. */
#include "nerfcl/status.h"

#include <stdarg.h>
#include <stdio.h>

static _Thread_local char last_error[4096];

const char *nc_status_str(nc_status s)
{
    switch (s) {
    case NC_OK: return "ok";
    case NC_ERR_INVALID: return "invalid argument";
    case NC_ERR_NO_DEVICE: return "no OpenCL device";
    case NC_ERR_CL: return "OpenCL error";
    case NC_ERR_BUILD: return "kernel build failed";
    case NC_ERR_NOMEM: return "out of memory";
    case NC_ERR_IO: return "I/O error";
    case NC_ERR_PARSE: return "parse error";
    case NC_ERR_UNSUPPORTED: return "unsupported";
    case NC_ERR_NUMERIC: return "non-finite values in training";
    }
    return "unknown status";
}

const char *nc_last_error(void) { return last_error[0] ? last_error : "no error"; }

nc_status nc_set_error(nc_status s, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(last_error, sizeof last_error, fmt, ap);
    va_end(ap);
    /* an error is one line, whatever file contents it quotes */
    for (char *c = last_error; *c; c++)
        if ((unsigned char)*c < 0x20 || *c == 0x7f)
            *c = ' ';
    return s;
}
