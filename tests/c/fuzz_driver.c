/*
 * fuzz_driver.c - random-input stress driver for a controller emitted by lpvgen.
 *
 * Built by tests/codegen/test_c_hardening.py together with the emitted {prefix}.c and lpv_runtime.c
 * (under AddressSanitizer + UndefinedBehaviorSanitizer, or plainly for valgrind):
 *
 *     cc -std=c99 -I<emitted> -DFUZZ_HEADER='"t_pendulum.h"' -DFUZZ_PREFIX=t_pendulum_ \
 *        -DFUZZ_MACRO=T_PENDULUM_ [-DLPV_USE_FLOAT] fuzz_driver.c t_pendulum.c lpv_runtime.c -lm
 *     ./a.out SEED STEPS
 *
 * It makes STEPS random calls of set_period / output / update / step / flags / coordinates in a
 * random order, with its own seeded PRNG (splitmix64), so a run is reproducible from its seed.
 * Periods h include NaN, +-inf, +-0, negatives, subnormals, huge values, values just outside and
 * exactly at [h_min, h_max]; inputs y include NaN (quiet, negative, signalling), +-inf, huge
 * finite values (1e30, the largest finite), subnormals and ordinary values.
 *
 * The calls are grouped into epochs, each starting with {prefix}_init. An epoch is one of
 *   CLEAN    every y is finite and moderate (|y| <= 10);
 *   SKIPPED  as CLEAN, but some y vectors hold NaN/inf entries (the update must skip them);
 *   DIRTY    anything, huge finite y included (the state may overflow: not checked).
 * Checked after every call (any failure prints one line to stderr and exits with 1):
 *   - set_period returns and stores the right LPV_FLAG_H_* flag and the right scheduled h,
 *     and the blended theta is finite and equals that of a fresh controller scheduled at the
 *     same h (theta is a function of h alone);
 *   - output leaves the state untouched (but for LPV_FLAG_U_SATURATED when it clamps u) and
 *     counts non-finite y entries as 0 (bit for bit);
 *   - update/step with a non-finite y leave x, theta and h bit for bit unchanged and OR
 *     LPV_FLAG_Y_NOT_FINITE into the flags; with a finite y they leave the flags alone;
 *   - step equals output followed by update, bit for bit (u, x and flags);
 *   - flags() returns the expected flags;
 *   - coordinates(h), for any h, gives alpha_i in [0, 1] summing to 1;
 *   - in CLEAN and SKIPPED epochs, the state x and every u stay finite.
 * On success it prints counters (key=value, one per line) to stdout and nothing to stderr.
 *
 * math.h is used here, in the driver only (isfinite, isnan, NAN, INFINITY); the library itself
 * must not need libm.
 */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include FUZZ_HEADER

#define CAT_(a, b) a##b
#define CAT(a, b) CAT_(a, b)
#define FN(name) CAT(FUZZ_PREFIX, name)   /* t_pendulum_ ## name */
#define K(name) CAT(FUZZ_MACRO, name)     /* T_PENDULUM_ ## name */

typedef FN(real) real;
typedef FN(state_t) state_t;

#define NX K(NX)
#define NY K(NY)
#define NU K(NU)
#define NV K(NUM_VERTICES)
#define THETA_SIZE K(THETA_SIZE)

#ifdef LPV_USE_FLOAT
#define REAL_MAX FLT_MAX
#define REAL_MIN FLT_MIN
#define REAL_EPSILON FLT_EPSILON
#define SUM_TOLERANCE 1e-5
#else
#define REAL_MAX DBL_MAX
#define REAL_MIN DBL_MIN
#define REAL_EPSILON DBL_EPSILON
#define SUM_TOLERANCE 1e-12
#endif

enum { CLEAN, SKIPPED, DIRTY, NUM_MODES };
enum { OP_SET_PERIOD, OP_OUTPUT, OP_UPDATE, OP_STEP, OP_FLAGS, OP_COORDINATES, NUM_OPS };
static const char *const op_names[NUM_OPS] = {"set_period", "output", "update", "step", "flags",
                                              "coordinates"};
static const char *const mode_names[NUM_MODES] = {"clean", "skipped", "dirty"};

/* ------------------------------------------------------------------------------------ PRNG */
static uint64_t rng_state;

static uint64_t next_u64(void)
{
    uint64_t z = (rng_state += 0x9E3779B97F4A7C15ULL);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}

static double uniform01(void) /* [0, 1) */
{
    return (double)(next_u64() >> 11) * (1.0 / 9007199254740992.0);
}

static unsigned below(unsigned n)
{
    return (unsigned)(next_u64() % n);
}

/* ---------------------------------------------------------------------------- failures */
static long current_step;
static unsigned long long current_seed;

#define CHECK(cond, ...)                                                                       \
    do {                                                                                       \
        if (!(cond)) {                                                                         \
            fprintf(stderr, "fuzz: seed %llu step %ld: ", current_seed, current_step);         \
            fprintf(stderr, __VA_ARGS__);                                                      \
            fprintf(stderr, "\n");                                                             \
            exit(1);                                                                           \
        }                                                                                      \
    } while (0)

/* ------------------------------------------------------------------------ random values */
static real nan_with_payload(int negative, int signalling)
{
    real value;
#ifdef LPV_USE_FLOAT
    uint32_t bits = signalling ? 0x7F800001u : 0x7FC00123u;
    if (negative) {
        bits |= 0x80000000u;
    }
#else
    uint64_t bits = signalling ? 0x7FF0000000000001ULL : 0x7FF8000000000123ULL;
    if (negative) {
        bits |= 0x8000000000000000ULL;
    }
#endif
    memcpy(&value, &bits, sizeof value);
    return value;
}

/* NaN, quiet or signalling, either sign (two draws in a fixed order: reproducible). */
static real random_nan(void)
{
    const int negative = (int)below(2);
    const int signalling = (int)below(2);
    return nan_with_payload(negative, signalling);
}

static long h_category_count[16];

static real random_h(void)
{
    const real lo = K(H_MIN);
    const real hi = K(H_MAX);
    const unsigned category = below(16);
    ++h_category_count[category];
    switch (category) {
    case 0: return (real)NAN;
    case 1: return random_nan();
    case 2: return (real)INFINITY;
    case 3: return -(real)INFINITY;
    case 4: return below(2) ? (real)0 : -(real)0;
    case 5: return -(real)uniform01() * hi * (real)10;              /* negative */
    case 6: return REAL_MIN * (real)uniform01();                    /* subnormal or 0 */
    case 7: return below(2) ? REAL_MAX : (real)1e30;                /* huge */
    case 8: return lo - lo * REAL_EPSILON;                           /* just below h_min */
    case 9: return hi + hi * REAL_EPSILON;                           /* just above h_max */
    case 10: return lo;
    case 11: return hi;
    case 12: return lo * (real)uniform01();                          /* (0, h_min) */
    case 13: return hi * ((real)1 + (real)(10.0 * uniform01()));     /* above h_max */
    default: return lo + (hi - lo) * (real)uniform01();              /* in range */
    }
}

static real moderate(void)
{
    static const double scales[] = {0.0, 1e-3, 1e-1, 1.0, 10.0};
    const double scale = scales[below(5)];
    return (real)(scale * (2.0 * uniform01() - 1.0));
}

static real non_finite(void)
{
    switch (below(5)) {
    case 0: return (real)NAN;
    case 1: return random_nan();
    case 2: return (real)INFINITY;
    default: return -(real)INFINITY;
    }
}

static real huge_finite(void)
{
    const real sign = below(2) ? (real)1 : (real)-1;
    switch (below(4)) {
    case 0: return sign * REAL_MAX;
    case 1: return sign * (real)1e30;
    case 2: return sign * REAL_MIN * (real)uniform01(); /* subnormal */
    default:
#ifdef LPV_USE_FLOAT
        return sign * (real)1e38;
#else
        return sign * 1e300;
#endif
    }
}

/* Fill y for the epoch mode; returns 1 if every entry is finite. */
static int random_y(int mode, real *y)
{
    const int with_non_finite = mode != CLEAN && below(10) < 3;
    for (int i = 0; i < NY; ++i) {
        y[i] = moderate();
        if (with_non_finite && below(2)) {
            y[i] = non_finite();
        } else if (mode == DIRTY && below(4) == 0) {
            y[i] = huge_finite();
        }
    }
    if (with_non_finite) {
        const unsigned index = below(NY);
        y[index] = non_finite(); /* at least one */
    }
    for (int i = 0; i < NY; ++i) {
        if (!isfinite(y[i])) {
            return 0;
        }
    }
    return 1;
}

/* --------------------------------------------------------------------------- checks */
static int expected_h_flag(real h, real before, real *scheduled)
{
    if (isnan(h)) {
        *scheduled = before;
        return LPV_FLAG_H_NOT_A_NUMBER;
    }
    if (h < K(H_MIN) - K(H_END_TOLERANCE)) {
        *scheduled = K(H_MIN);
        return LPV_FLAG_H_BELOW_RANGE;
    }
    if (h > K(H_MAX) + K(H_END_TOLERANCE)) {
        *scheduled = K(H_MAX);
        return LPV_FLAG_H_ABOVE_RANGE;
    }
    /* within the tolerance of an end: scheduled at that end, no flag */
    *scheduled = h <= K(H_MIN) + K(H_END_TOLERANCE) ? K(H_MIN)
                 : h >= K(H_MAX) - K(H_END_TOLERANCE) ? K(H_MAX) : h;
    return LPV_FLAG_OK;
}

static int same_bits(const void *a, const void *b, size_t size)
{
    return memcmp(a, b, size) == 0;
}

/* x, theta and h of two states are bit for bit equal. */
static int same_data(const state_t *a, const state_t *b)
{
    return same_bits(a->x, b->x, sizeof a->x) && same_bits(a->theta, b->theta, sizeof a->theta)
           && same_bits(&a->h, &b->h, sizeof a->h);
}

static int all_finite(const real *v, int n)
{
    for (int i = 0; i < n; ++i) {
        if (!isfinite(v[i])) {
            return 0;
        }
    }
    return 1;
}

static void *allocate(size_t size)
{
    void *p = malloc(size); /* not calloc: valgrind then sees reads of what init did not set */
    if (p == NULL) {
        fprintf(stderr, "fuzz: out of memory\n");
        exit(2);
    }
    return p;
}

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: %s SEED STEPS\n", argv[0]);
        return 2;
    }
    current_seed = strtoull(argv[1], NULL, 10);
    const long steps = strtol(argv[2], NULL, 10);
    rng_state = (uint64_t)current_seed;

    /* Exact-size heap blocks, so that AddressSanitizer sees any access past y, u or alpha. */
    state_t *s = allocate(sizeof *s);
    state_t *before = allocate(sizeof *before);
    state_t *split = allocate(sizeof *split);
    state_t *fresh = allocate(sizeof *fresh);
    real *y = allocate(sizeof(real) * NY);
    real *y_zeroed = allocate(sizeof(real) * NY);
    real *u = allocate(sizeof(real) * NU);
    real *u_split = allocate(sizeof(real) * NU);
    real *alpha = allocate(sizeof(real) * NV);

    long op_count[NUM_OPS] = {0};
    long mode_steps[NUM_MODES] = {0};
    long flag_count[16] = {0};
    long skipped_updates = 0, finite_checks = 0, theta_rechecks = 0, epochs = 0, undone_overflows = 0;
    double largest_clean_state = 0.0;
    int expected_flags = 0;
    int mode = CLEAN;
    long epoch_left = 0;

    for (current_step = 0; current_step < steps; ++current_step) {
        if (epoch_left == 0) {
            FN(init)(s);
            expected_flags = LPV_FLAG_OK;
            CHECK(FN(flags)(s) == LPV_FLAG_OK, "flags after init = %d", FN(flags)(s));
            CHECK(s->h == K(H_MIN), "h after init is not h_min");
            CHECK(all_finite(s->x, NX) && all_finite(s->theta, THETA_SIZE), "init left non-finite data");
            mode = (int)below(NUM_MODES);
            epoch_left = 1 + (long)below(2000);
            ++epochs;
        }
        --epoch_left;
        ++mode_steps[mode];
        const int op = (int)(below(20));
        const int which = op < 5 ? OP_SET_PERIOD : op < 8 ? OP_OUTPUT : op < 12 ? OP_UPDATE
                          : op < 18 ? OP_STEP : op < 19 ? OP_FLAGS : OP_COORDINATES;
        ++op_count[which];
        *before = *s;
        switch (which) {
        case OP_SET_PERIOD: {
            const real h = random_h();
            real scheduled;
            const int expected = expected_h_flag(h, s->h, &scheduled);
            const int flags = FN(set_period)(s, h);
            ++flag_count[flags & 15];
            CHECK(flags == expected, "set_period(%.17g) returned %d, expected %d", (double)h, flags,
                  expected);
            CHECK(FN(flags)(s) == expected, "flags after set_period(%.17g) = %d", (double)h,
                  FN(flags)(s));
            CHECK(same_bits(&s->h, &scheduled, sizeof scheduled),
                  "set_period(%.17g) scheduled h = %.17g, expected %.17g", (double)h, (double)s->h,
                  (double)scheduled);
            CHECK(same_bits(s->x, before->x, sizeof s->x), "set_period changed x");
            CHECK(all_finite(s->theta, THETA_SIZE), "theta not finite after set_period(%.17g)",
                  (double)h);
            if (below(4) == 0) { /* theta depends on h alone, not on the history */
                FN(init)(fresh);
                (void)FN(set_period)(fresh, s->h);
                CHECK(same_bits(fresh->theta, s->theta, sizeof s->theta),
                      "theta at h = %.17g differs from a fresh controller's", (double)s->h);
                ++theta_rechecks;
            }
            expected_flags = expected;
            break;
        }
        case OP_OUTPUT: {
            (void)random_y(mode, y);
            FN(output)(s, y, u);
            /* output may only add LPV_FLAG_U_SATURATED (a u clamped to its actuator limits) */
            CHECK(same_data(s, before) && (s->flags | LPV_FLAG_U_SATURATED) == (before->flags | LPV_FLAG_U_SATURATED),
                  "output changed the state");
            expected_flags |= s->flags & LPV_FLAG_U_SATURATED;
            for (int i = 0; i < NY; ++i) {
                y_zeroed[i] = isfinite(y[i]) ? y[i] : (real)0;
            }
            FN(output)(s, y_zeroed, u_split);
            CHECK(same_bits(u, u_split, sizeof(real) * NU),
                  "output does not count non-finite y as 0");
            if (mode != DIRTY) {
                CHECK(all_finite(u, NU), "u not finite in a %s epoch", mode_names[mode]);
                ++finite_checks;
            }
            break;
        }
        case OP_UPDATE:
        case OP_STEP: {
            const int finite = random_y(mode, y);
            if (which == OP_UPDATE) {
                FN(update)(s, y);
            } else {
                *split = *s;
                FN(step)(s, y, u);
                FN(output)(split, y, u_split);
                FN(update)(split, y);
                CHECK(same_bits(u, u_split, sizeof(real) * NU), "step u differs from output's");
                CHECK(same_data(s, split) && s->flags == split->flags,
                      "step differs from output then update");
                if (mode != DIRTY) {
                    CHECK(all_finite(u, NU), "u not finite in a %s epoch", mode_names[mode]);
                }
                expected_flags |= s->flags & LPV_FLAG_U_SATURATED;
            }
            if (!finite) {
                expected_flags |= LPV_FLAG_Y_NOT_FINITE;
                ++skipped_updates;
                CHECK(same_data(s, before), "%s with a non-finite y changed the state",
                      op_names[which]);
            } else {
                CHECK(same_bits(s->theta, before->theta, sizeof s->theta)
                          && same_bits(&s->h, &before->h, sizeof s->h),
                      "%s changed theta or h", op_names[which]);
                /* A finite but huge y whose update would overflow the state: undone and flagged. */
                if ((s->flags & LPV_FLAG_STATE_OVERFLOW) && !(expected_flags & LPV_FLAG_STATE_OVERFLOW)) {
                    expected_flags |= LPV_FLAG_STATE_OVERFLOW;
                    ++undone_overflows;
                    CHECK(same_data(s, before), "%s: an overflowing update changed the state",
                          op_names[which]);
                }
                CHECK(all_finite(s->x, NX), "%s with a finite y left a non-finite state",
                      op_names[which]);
            }
            CHECK(s->flags == expected_flags, "%s: flags %d, expected %d", op_names[which], s->flags,
                  expected_flags);
            if (mode != DIRTY) {
                CHECK(all_finite(s->x, NX), "x not finite in a %s epoch after %s", mode_names[mode],
                      op_names[which]);
                for (int i = 0; i < NX; ++i) {
                    const double magnitude = fabs((double)s->x[i]);
                    largest_clean_state = magnitude > largest_clean_state ? magnitude
                                                                          : largest_clean_state;
                }
                ++finite_checks;
            }
            break;
        }
        case OP_FLAGS:
            CHECK(FN(flags)(s) == expected_flags, "flags() = %d, expected %d", FN(flags)(s),
                  expected_flags);
            break;
        default: { /* OP_COORDINATES, for any h (also outside the range) */
            const real h = random_h();
            double sum = 0.0;
            FN(coordinates)(h, alpha);
            for (int i = 0; i < NV; ++i) {
                CHECK(alpha[i] >= (real)0 && alpha[i] <= (real)1, "alpha[%d](%.17g) = %.17g", i,
                      (double)h, (double)alpha[i]);
                sum += (double)alpha[i];
            }
            CHECK(fabs(sum - 1.0) <= SUM_TOLERANCE * NV, "sum of alpha(%.17g) = %.17g", (double)h,
                  sum);
            CHECK(same_data(s, before) && s->flags == before->flags, "coordinates changed the state");
            break;
        }
        }
    }

    printf("steps=%ld\nepochs=%ld\n", steps, epochs);
    for (int i = 0; i < NUM_OPS; ++i) {
        printf("op_%s=%ld\n", op_names[i], op_count[i]);
    }
    for (int i = 0; i < NUM_MODES; ++i) {
        printf("mode_%s=%ld\n", mode_names[i], mode_steps[i]);
    }
    for (int i = 0; i < 16; ++i) {
        printf("h_category_%d=%ld\n", i, h_category_count[i]);
    }
    printf("flag_ok=%ld\nflag_below=%ld\nflag_above=%ld\nflag_nan=%ld\n", flag_count[LPV_FLAG_OK],
           flag_count[LPV_FLAG_H_BELOW_RANGE], flag_count[LPV_FLAG_H_ABOVE_RANGE],
           flag_count[LPV_FLAG_H_NOT_A_NUMBER]);
    printf("undone_overflows=%ld\n", undone_overflows);
    printf("skipped_updates=%ld\nfinite_checks=%ld\ntheta_rechecks=%ld\n", skipped_updates,
           finite_checks, theta_rechecks);
    printf("largest_clean_state=%.6g\n", largest_clean_state);
    free(s);
    free(before);
    free(split);
    free(fresh);
    free(y);
    free(y_zeroed);
    free(u);
    free(u_split);
    free(alpha);
    return 0;
}
