/* Fuzz target: the viewer's render request (src/app/viewer.c): the query
 * fields c2w, fx, fy, w, h, mode as lines of the input, as libmicrohttpd
 * hands them over (decoded, NUL-terminated, any bytes). */
#include <math.h>

#include "app/viewer.h"
#include "fuzz_util.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    char *buf = malloc(size + 1), *f[6] = {NULL, NULL, NULL, NULL, NULL, NULL};
    if (!buf)
        return 0;
    memcpy(buf, data, size);
    buf[size] = 0;
    int n = 0;
    for (char *p = buf; n < 6 && p;) { /* a line "-" stands for an absent field */
        char *q = strchr(p, '\n');
        if (q)
            *q = 0;
        f[n++] = strcmp(p, "-") ? p : NULL;
        p = q ? q + 1 : NULL;
    }
    nc_view_req rq;
    nc_status s = nc_view_parse(f[0], f[1], f[2], f[3], f[4], f[5], &rq);
    fz_check_error(s);
    if (s == NC_OK) { /* what it accepts is renderable: sizes in range, every number finite */
        if (rq.w < 8 || rq.h < 8 || rq.w > NC_VIEW_MAX_SIDE || rq.h > NC_VIEW_MAX_SIDE || rq.mode < 0 || rq.mode > 2)
            abort();
        for (int k = 0; k < NC_CAM_FLOATS; k++)
            if (!isfinite(rq.cam[k]))
                abort();
    }
    free(buf);
    return 0;
}
