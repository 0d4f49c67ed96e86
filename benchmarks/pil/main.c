/*
 * main.c - processor-in-the-loop harness: replays a recorded (h_k, y_k) sequence through a
 * generated lpvgen controller on the bare-metal target and records u_k, x_k and the flags.
 *
 * The controller is chosen at compile time:
 *     -DPIL_HEADER='"t_pendulum.h"' -DPIL_PREFIX=t_pendulum -DPIL_PREFIX_UPPER=T_PENDULUM
 * -DPIL_FIXED: a fixed-point controller (--precision q31/q15): "real" below is then its word type
 * {prefix}_q, h is a uint32 tick count and the period is set with {prefix}_set_period_ticks.
 * -DPIL_BASELINE: the same harness without the controller calls (to count their instructions).
 *
 * Files, through semihosting, relative to QEMU's working folder, little-endian:
 *   pil_input.bin   "LPVPILIN", uint32 sizeof(real), uint32 steps, uint32 ny,
 *                   then steps records of (real h [s], real y[ny]);
 *   pil_output.bin  "LPVPILOU", uint32 sizeof(real), uint32 steps, uint32 nu, uint32 nx,
 *                   then steps records of (real u[nu], real x[nx], int32 flags), where x is the
 *                   state after the update of that step.
 * Each step is the documented call order: set_period(h), output(y, u), update(y).
 * Exit status: 0 ok, 10-14 an I/O or format error (see PIL_EXIT_*), 99 a fault (startup.c).
 */
#include <stddef.h>
#include <stdint.h>

#include "semihosting.h"
#include PIL_HEADER

#define PIL_CAT_(a, b) a##b
#define PIL_CAT(a, b) PIL_CAT_(a, b)
#define P(name) PIL_CAT(PIL_PREFIX, name)
#define PU(name) PIL_CAT(PIL_PREFIX_UPPER, name)

#ifdef PIL_FIXED
typedef P(_q) pil_real;      /* the controller's words */
typedef uint32_t pil_period; /* timer ticks */
#define PIL_SET_PERIOD P(_set_period_ticks)
#else
typedef P(_real) pil_real;
typedef pil_real pil_period; /* s */
#define PIL_SET_PERIOD P(_set_period)
#endif
#define PIL_NY PU(_NY)
#define PIL_NU PU(_NU)
#define PIL_NX PU(_NX)

#define PIL_CHUNK 64 /* records per semihosting read or write */
#define PIL_IN_RECORD (sizeof(pil_period) + PIL_NY * sizeof(pil_real))
#define PIL_OUT_RECORD ((PIL_NU + PIL_NX) * sizeof(pil_real) + sizeof(int32_t))

#define PIL_EXIT_NO_INPUT 10
#define PIL_EXIT_BAD_HEADER 11
#define PIL_EXIT_SHORT_INPUT 12
#define PIL_EXIT_NO_OUTPUT 13
#define PIL_EXIT_WRITE 14

static unsigned char in_buffer[PIL_CHUNK * PIL_IN_RECORD];
static unsigned char out_buffer[PIL_CHUNK * PIL_OUT_RECORD];
static P(_state_t) controller;

static int same_bytes(const unsigned char *a, const char *b, size_t n)
{
    for (size_t i = 0; i < n; ++i) {
        if (a[i] != (unsigned char)b[i]) {
            return 0;
        }
    }
    return 1;
}

static uint32_t read_u32(const unsigned char *bytes)
{
    return (uint32_t)bytes[0] | ((uint32_t)bytes[1] << 8) | ((uint32_t)bytes[2] << 16)
           | ((uint32_t)bytes[3] << 24);
}

static void write_u32(unsigned char *bytes, uint32_t value)
{
    for (int i = 0; i < 4; ++i) {
        bytes[i] = (unsigned char)(value >> (8 * i));
    }
}

int main(void)
{
    unsigned char header[20];
    const int in = sh_open("pil_input.bin", SH_MODE_RB);
    if (in < 0) {
        return PIL_EXIT_NO_INPUT;
    }
    if (sh_read(in, header, 20) != 20 || !same_bytes(header, "LPVPILIN", 8)
        || read_u32(header + 8) != sizeof(pil_real) || read_u32(header + 16) != PIL_NY) {
        return PIL_EXIT_BAD_HEADER;
    }
    const uint32_t steps = read_u32(header + 12);
    const int out = sh_open("pil_output.bin", SH_MODE_WB);
    if (out < 0) {
        return PIL_EXIT_NO_OUTPUT;
    }
    unsigned char out_header[24] = {'L', 'P', 'V', 'P', 'I', 'L', 'O', 'U'};
    write_u32(out_header + 8, (uint32_t)sizeof(pil_real));
    write_u32(out_header + 12, steps);
    write_u32(out_header + 16, PIL_NU);
    write_u32(out_header + 20, PIL_NX);
    if (!sh_write(out, out_header, sizeof out_header)) {
        return PIL_EXIT_WRITE;
    }

    P(_init)(&controller);
    for (uint32_t done = 0; done < steps;) {
        const uint32_t n = steps - done < PIL_CHUNK ? steps - done : PIL_CHUNK;
        if (sh_read(in, in_buffer, n * PIL_IN_RECORD) != n * PIL_IN_RECORD) {
            return PIL_EXIT_SHORT_INPUT;
        }
        for (uint32_t i = 0; i < n; ++i) {
            pil_period h;
            pil_real y[PIL_NY];
            pil_real u[PIL_NU];
            const unsigned char *record = in_buffer + i * PIL_IN_RECORD;
            unsigned char *result = out_buffer + i * PIL_OUT_RECORD;
            __builtin_memcpy(&h, record, sizeof h);
            __builtin_memcpy(y, record + sizeof h, sizeof y);

#ifdef PIL_BASELINE
            (void)h;
            for (int j = 0; j < PIL_NU; ++j) {
                u[j] = y[0];
            }
            const int32_t flags = 0;
#else
            (void)PIL_SET_PERIOD(&controller, h);
            P(_output)(&controller, y, u);
            P(_update)(&controller, y);
            const int32_t flags = (int32_t)P(_flags)(&controller);
#endif

            __builtin_memcpy(result, u, sizeof u);
            __builtin_memcpy(result + sizeof u, controller.x, sizeof controller.x);
            __builtin_memcpy(result + sizeof u + sizeof controller.x, &flags, sizeof flags);
        }
        if (!sh_write(out, out_buffer, n * PIL_OUT_RECORD)) {
            return PIL_EXIT_WRITE;
        }
        done += n;
    }
    (void)sh_close(in);
    return sh_close(out) == 0 ? 0 : PIL_EXIT_WRITE;
}
