/*
 * lpv_runtime.c - the external definitions of the inline kernels of lpv_runtime.h (C99
 * 6.7.4): used wherever the compiler does not inline a call. Compile with the same
 * precision (LPV_USE_FLOAT or not) as the controller.
 */
#include "lpv_runtime.h"

extern int lpv_is_nan(lpv_real x);
extern int lpv_is_finite(lpv_real x);
extern int lpv_clamp_period(lpv_real h, lpv_real h_min, lpv_real h_max, lpv_real tolerance,
                            lpv_real *h_scheduled);
extern int lpv_saturate(lpv_real *u, lpv_real u_min, lpv_real u_max);
extern lpv_real lpv_clamp_unit(lpv_real s);
extern void lpv_blend(const lpv_real *vertex_tables, const lpv_real *alpha, int r, int size,
                      lpv_real *out);
extern void lpv_matvec(const lpv_real *m, const lpv_real *v, const lpv_real *base, int rows,
                       int cols, lpv_real *out);
extern int lpv_load_input(const lpv_real *x, int nx, const lpv_real *y, int ny, lpv_real *z);
extern void lpv_output(const lpv_real *theta, const lpv_real *x, const lpv_real *y, int nx,
                       int ny, int nu, lpv_real *z, lpv_real *u);
extern int lpv_step(const lpv_real *theta, lpv_real *x, const lpv_real *y, int nx, int ny,
                    int nu, lpv_real *z, lpv_real *u);
