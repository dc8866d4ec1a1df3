/* Kernel sources embedded at build time (kernels/embed.py). */
#ifndef NERFCL_CL_SOURCES_H
#define NERFCL_CL_SOURCES_H

typedef struct {
    const char *name; /* file name without .cl */
    const char *text;
} nc_cl_source;

extern const nc_cl_source nc_cl_sources[]; /* ends with {NULL, NULL} */

#endif
