/* _bench.c — host-only timing helper compiled into the binding (not part of
 * c_core): times each controller step with the monotonic clock. */
#define _POSIX_C_SOURCE 200809L
#include <stdint.h>
#include <time.h>

#include "_bench.h"

static uint64_t now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec;
}

int gard_bench_steps(gard_ctrl_t *c, const gard_ctrl_input_t *inputs, size_t n, uint64_t *ns_out)
{
    gard_ctrl_output_t out;
    for (size_t i = 0; i < n; i++) {
        const uint64_t t0 = now_ns();
        const int st = gard_ctrl_step(c, &inputs[i], &out);
        const uint64_t t1 = now_ns();
        if (st != GARD_OK) {
            return st;
        }
        ns_out[i] = t1 - t0;
    }
    return 0;
}
