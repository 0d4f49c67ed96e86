/*
 * lpv_fixed.c - the external definitions of the inline kernels of lpv_fixed.h (C99 6.7.4): used
 * wherever the compiler does not inline a call. Compile with the same precision (LPV_FIXED_Q15 or
 * not) as the controller.
 */
#include "lpv_fixed.h"

extern lpv_acc lpv_fx_round_shift(lpv_acc v, int s);
extern int64_t lpv_fx_round_shift64(int64_t v, int s);
extern int lpv_fx_period_fraction(uint32_t count, const lpv_fx_time_base *base, lpv_q *fraction);
extern void lpv_fx_alpha_reduced(lpv_q fraction, int order, lpv_q *alpha);
extern void lpv_fx_blend(const lpv_q *vertex_tables, const lpv_q *alpha, int r, int size, lpv_q *out);
extern int lpv_fx_load(const lpv_fx_layout *layout, const lpv_q *x, const lpv_q *y, lpv_q *z);
extern lpv_acc lpv_fx_dot(const lpv_q *row, const lpv_q *z, int n);
extern int lpv_fx_outputs(const lpv_fx_layout *layout, const lpv_q *theta, const lpv_q *z, lpv_q *u);
extern int lpv_fx_update(const lpv_fx_layout *layout, const lpv_q *theta, const lpv_q *z, lpv_q *x);
