/* nerfcl: status codes and error reporting. */
#ifndef NERFCL_STATUS_H
#define NERFCL_STATUS_H

#ifdef __cplusplus
extern "C" {
#endif

/* Runtime failures are returned as nc_status; programmer errors assert. */
typedef enum {
    NC_OK = 0,
    NC_ERR_INVALID = 1,     /* bad argument or shape */
    NC_ERR_NO_DEVICE = 2,   /* no OpenCL platform/device matched */
    NC_ERR_CL = 3,          /* an OpenCL call failed (code in the message) */
    NC_ERR_BUILD = 4,       /* kernel program failed to build (log in the message) */
    NC_ERR_NOMEM = 5,       /* host or device allocation failed */
    NC_ERR_IO = 6,          /* file missing, unreadable, unwritable */
    NC_ERR_PARSE = 7,       /* malformed file contents */
    NC_ERR_UNSUPPORTED = 8, /* backend does not support this op/config */
    NC_ERR_NUMERIC = 9      /* training produced NaN/inf (loss or weights) */
} nc_status;

const char *nc_status_str(nc_status s);

/* The last error message (thread-local), set by nc_set_error.  Every failing
 * call sets one line that names the object (file, kernel, device) at fault. */
const char *nc_last_error(void);
nc_status nc_set_error(nc_status s, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

#define NC_CHECK(expr)                      \
    do {                                    \
        nc_status nc_check_s_ = (expr);     \
        if (nc_check_s_ != NC_OK)           \
            return nc_check_s_;             \
    } while (0)

#ifdef __cplusplus
}
#endif
#endif
