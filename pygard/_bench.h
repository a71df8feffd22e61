/* _bench.h — the host-only timing helper of the binding (pygard/_bench.c),
 * declared for the cffi module that calls it and for its own definition. */
#ifndef PYGARD_BENCH_H
#define PYGARD_BENCH_H
#include <stddef.h>
#include <stdint.h>

#include "gard/gard.h"

/* Runs n controller steps on inputs[0..n), writes each step's time (ns) to
 * ns_out[0..n); returns 0 or the first step's error. */
int gard_bench_steps(gard_ctrl_t *c, const gard_ctrl_input_t *inputs, size_t n, uint64_t *ns_out);

#endif
