/*
 * gard_fw_types.h - small shared definitions of the firmware: axis counts,
 * elapsed time and the compile-time check of the size budgets. The status codes (gard/gard_status.h) and the numeric
 * helpers (gard/gard_num.h: gard_finite, ...) are the core's, shared.
 *
 * No state, no hardware access. Header-only.
 */
#ifndef GARD_FW_TYPES_H
#define GARD_FW_TYPES_H

#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "gard/gard_num.h"
#include "gard/gard_status.h"

#define GARD_FW_AXES 2u       /* motion axes: 0 = x, 1 = y                   */
#define GARD_FW_AXIS_X 0u
#define GARD_FW_AXIS_Y 1u
#define GARD_FW_FORCE_AXES 3u /* load-cell axes: 0 = x, 1 = y, 2 = z         */

/* A compile-time check (a size budget, a layout fact), at file or block
 * scope: the build fails when `cond` is false. C11's _Static_assert, which
 * GCC and clang accept in C99 as an extension (`__extension__` keeps
 * -pedantic quiet); elsewhere the C99 idiom of an array of size -1. */
#if defined(__GNUC__) || (defined(__STDC_VERSION__) && __STDC_VERSION__ >= 201112L)
#define GARD_FW_STATIC_ASSERT(cond, name) __extension__ _Static_assert(cond, #name)
#else
#define GARD_FW_STATIC_ASSERT(cond, name) typedef char gard_fw_static_assert_##name[(cond) ? 1 : -1]
#endif

/* Microseconds from then_us to now_us; 0 if the clock ran backwards,
 * saturated at UINT32_MAX (71 minutes). O(1). */
static inline uint32_t gard_fw_elapsed_us(uint64_t now_us, uint64_t then_us)
{
    uint64_t d;
    if (now_us <= then_us) {
        return 0u;
    }
    d = now_us - then_us;
    return (d > (uint64_t)UINT32_MAX) ? UINT32_MAX : (uint32_t)d;
}

#endif /* GARD_FW_TYPES_H */
