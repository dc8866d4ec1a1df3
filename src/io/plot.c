/* Line plots as PNG; see include/nerfcl/plot.h. */
#include "nerfcl/plot.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "nerfcl/image.h"

/* 3x5 glyphs, rows top to bottom, 3 bits each (MSB left) */
static const struct {
    char c;
    unsigned char rows[5];
} font[] = {
    {'0', {7, 5, 5, 5, 7}}, {'1', {2, 6, 2, 2, 7}}, {'2', {7, 1, 7, 4, 7}}, {'3', {7, 1, 7, 1, 7}},
    {'4', {5, 5, 7, 1, 1}}, {'5', {7, 4, 7, 1, 7}}, {'6', {7, 4, 7, 5, 7}}, {'7', {7, 1, 1, 1, 1}},
    {'8', {7, 5, 7, 5, 7}}, {'9', {7, 5, 7, 1, 7}}, {'.', {0, 0, 0, 0, 2}}, {'-', {0, 0, 7, 0, 0}},
    {'/', {1, 1, 2, 4, 4}}, {'(', {2, 4, 4, 4, 2}}, {')', {2, 1, 1, 1, 2}}, {'A', {2, 5, 7, 5, 5}},
    {'B', {6, 5, 6, 5, 6}}, {'C', {7, 4, 4, 4, 7}}, {'D', {6, 5, 5, 5, 6}}, {'E', {7, 4, 6, 4, 7}},
    {'F', {7, 4, 6, 4, 4}}, {'G', {7, 4, 5, 5, 7}}, {'H', {5, 5, 7, 5, 5}}, {'I', {7, 2, 2, 2, 7}},
    {'K', {5, 5, 6, 5, 5}}, {'L', {4, 4, 4, 4, 7}}, {'M', {5, 7, 7, 5, 5}}, {'N', {6, 5, 5, 5, 5}},
    {'O', {7, 5, 5, 5, 7}}, {'P', {6, 5, 6, 4, 4}}, {'R', {6, 5, 6, 5, 5}}, {'S', {3, 4, 2, 1, 6}},
    {'T', {7, 2, 2, 2, 2}}, {'U', {5, 5, 5, 5, 7}}, {'V', {5, 5, 5, 5, 2}}, {'W', {5, 5, 7, 7, 5}},
    {'X', {5, 5, 2, 5, 5}}, {'Y', {5, 5, 2, 2, 2}},
};

typedef struct {
    int w, h;
    float *px;
} canvas;

static void put(canvas *c, int x, int y, const float rgb[3])
{
    if (x < 0 || y < 0 || x >= c->w || y >= c->h)
        return;
    memcpy(c->px + 3 * ((size_t)y * c->w + x), rgb, 3 * sizeof(float));
}

static void rect(canvas *c, int x0, int y0, int x1, int y1, const float rgb[3])
{
    for (int y = y0; y <= y1; y++)
        for (int x = x0; x <= x1; x++)
            put(c, x, y, rgb);
}

/* 2-pixel-wide line (Bresenham) */
static void line(canvas *c, int x0, int y0, int x1, int y1, const float rgb[3])
{
    int dx = abs(x1 - x0), dy = -abs(y1 - y0), sx = x0 < x1 ? 1 : -1, sy = y0 < y1 ? 1 : -1, e = dx + dy;
    for (;;) {
        rect(c, x0, y0, x0 + 1, y0 + 1, rgb);
        if (x0 == x1 && y0 == y1)
            break;
        int e2 = 2 * e;
        if (e2 >= dy) {
            e += dy;
            x0 += sx;
        }
        if (e2 <= dx) {
            e += dx;
            y0 += sy;
        }
    }
}

enum { SCALE = 2, GW = 4 * SCALE }; /* glyph advance */

/* text at (x, y) = its top-left; vertical text reads bottom to top */
static void text(canvas *c, int x, int y, const char *s, const float rgb[3], int vertical)
{
    for (int i = 0; s[i]; i++) {
        char ch = s[i] >= 'a' && s[i] <= 'z' ? (char)(s[i] - 32) : s[i];
        for (size_t g = 0; g < sizeof font / sizeof font[0]; g++) {
            if (font[g].c != ch)
                continue;
            for (int r = 0; r < 5; r++)
                for (int b = 0; b < 3; b++)
                    if (font[g].rows[r] >> (2 - b) & 1) {
                        int gx = b * SCALE, gy = r * SCALE;
                        if (vertical)
                            rect(c, x + gy, y - i * GW - gx - SCALE + 1, x + gy + SCALE - 1, y - i * GW - gx, rgb);
                        else
                            rect(c, x + i * GW + gx, y + gy, x + i * GW + gx + SCALE - 1, y + gy + SCALE - 1, rgb);
                    }
        }
    }
}

/* tick spacing 1, 2 or 5 x 10^k giving about `want` intervals */
static double nice_step(double range, int want)
{
    double raw = range / want, p = pow(10.0, floor(log10(raw))), f = raw / p;
    return (f < 1.5 ? 1 : f < 3.5 ? 2 : f < 7.5 ? 5 : 10) * p;
}

static void axis_range(const nc_plot_series *s, int ns, int use_x, double *lo, double *hi)
{
    *lo = INFINITY;
    *hi = -INFINITY;
    for (int k = 0; k < ns; k++)
        for (int i = 0; i < s[k].n; i++) {
            double v = use_x ? s[k].x[i] : s[k].y[i];
            if (isfinite(s[k].x[i]) && isfinite(s[k].y[i])) {
                *lo = v < *lo ? v : *lo;
                *hi = v > *hi ? v : *hi;
            }
        }
    if (!(*lo <= *hi)) {
        *lo = 0;
        *hi = 1;
    }
    if (*hi - *lo < 1e-9 * (fabs(*hi) + 1)) {
        *lo -= 0.5;
        *hi += 0.5;
    }
}

nc_status nc_plot_png(const char *path, const nc_plot_params *p, const nc_plot_series *s, int ns)
{
    if (p->w < 160 || p->h < 120)
        return nc_set_error(NC_ERR_INVALID, "%s: plot of %dx%d is too small", path, p->w, p->h);
    canvas c = {p->w, p->h, malloc(sizeof(float) * 3 * (size_t)p->w * p->h)};
    if (!c.px)
        return nc_set_error(NC_ERR_NOMEM, "%s: no memory for the plot", path);
    for (size_t q = 0; q < 3 * (size_t)c.w * c.h; q++)
        c.px[q] = 1.0f;
    const float black[3] = {0, 0, 0}, grid[3] = {0.88f, 0.88f, 0.88f};
    int L = 14 + 7 * GW, R = c.w - 12, T = 12, B = c.h - 14 - 2 * 5 * SCALE - 6; /* plot box */
    double xl, xh, yl, yh;
    axis_range(s, ns, 1, &xl, &xh);
    axis_range(s, ns, 0, &yl, &yh);
    double xs = nice_step(xh - xl, 6), ys = nice_step(yh - yl, 5);
    yl = floor(yl / ys) * ys;
    yh = ceil(yh / ys) * ys;
#define PX(v) (L + (int)lround(((v) - xl) / (xh - xl) * (R - L)))
#define PY(v) (B - (int)lround(((v) - yl) / (yh - yl) * (B - T)))
    char lab[32];
    for (double v = ceil(xl / xs) * xs; v <= xh + 1e-9 * xs; v += xs) {
        int x = PX(v);
        rect(&c, x, T, x, B, grid);
        snprintf(lab, sizeof lab, "%g", fabs(v) < 1e-12 * xs ? 0.0 : v);
        text(&c, x - (int)strlen(lab) * GW / 2, B + 5, lab, black, 0);
    }
    for (double v = yl; v <= yh + 1e-9 * ys; v += ys) {
        int y = PY(v);
        rect(&c, L, y, R, y, grid);
        snprintf(lab, sizeof lab, "%g", fabs(v) < 1e-12 * ys ? 0.0 : v);
        text(&c, L - 4 - (int)strlen(lab) * GW, y - 5 * SCALE / 2, lab, black, 0);
    }
    rect(&c, L, T, L, B, black);
    rect(&c, L, B, R, B, black);
    if (p->xlabel)
        text(&c, (L + R) / 2 - (int)strlen(p->xlabel) * GW / 2, c.h - 5 * SCALE - 3, p->xlabel, black, 0);
    if (p->ylabel)
        text(&c, 3, (T + B) / 2 + (int)strlen(p->ylabel) * GW / 2, p->ylabel, black, 1);
    for (int k = 0; k < ns; k++) {
        int have = 0, px = 0, py = 0;
        for (int i = 0; i < s[k].n; i++) {
            if (!isfinite(s[k].x[i]) || !isfinite(s[k].y[i])) {
                have = 0;
                continue;
            }
            int x = PX(s[k].x[i]), y = PY(s[k].y[i]);
            if (s[k].dots)
                rect(&c, x - 2, y - 2, x + 2, y + 2, s[k].rgb);
            else if (have)
                line(&c, px, py, x, y, s[k].rgb);
            have = 1;
            px = x;
            py = y;
        }
        if (s[k].label) { /* legend, top left */
            int y = T + 6 + k * (5 * SCALE + 6);
            rect(&c, L + 8, y + 3, L + 26, y + 5, s[k].rgb);
            text(&c, L + 32, y, s[k].label, black, 0);
        }
    }
#undef PX
#undef PY
    char tmp[4200];
    snprintf(tmp, sizeof tmp, "%s.partial", path);
    nc_status st = nc_image_write(tmp, c.w, c.h, 3, c.px);
    free(c.px);
    if (st == NC_OK && rename(tmp, path) != 0)
        st = nc_set_error(NC_ERR_IO, "%s: cannot rename into place", path);
    return st;
}
