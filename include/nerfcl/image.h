/* Image I/O through OpenImageIO (a thin C++ shim with this C API). */
#ifndef NERFCL_IMAGE_H
#define NERFCL_IMAGE_H

#include "nerfcl/status.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    int w, h, c;  /* c: channels as stored (1 gray, 2 gray+alpha, 3 RGB, 4 RGBA) */
    float *data;  /* [h][w][c], values in [0,1] as in the file (no colour conversion) */
} nc_image;

/* The largest image read: 2^26 pixels (67 Mpixel, 8192 x 8192), 1 GiB as
 * float RGBA; a header claiming more is refused before anything is
 * allocated (NeRF photos are downscaled far below this). */
#define NC_IMAGE_MAX_PIXELS ((size_t)1 << 26)

/* Any 8/16-bit or float image OpenImageIO reads; one line naming the file on failure. */
nc_status nc_image_read(const char *path, nc_image *out);
/* 8-bit PNG (or any format OIIO infers from the name), values clamped to [0,1]. */
nc_status nc_image_write(const char *path, int w, int h, int c, const float *data);
/* Pixel type of a written file: 8 or 16 bit (clamped to [0,1]) or 32-bit float
 * (written as is: depth maps in EXR). */
typedef enum { NC_PIX_U8 = 8, NC_PIX_U16 = 16, NC_PIX_F32 = 32 } nc_pix_type;
nc_status nc_image_write_typed(const char *path, int w, int h, int c, const float *data, nc_pix_type type);
void nc_image_free(nc_image *img);

#ifdef __cplusplus
}
#endif
#endif
