/*
 * gard_fw_types.h - small shared definitions of the firmware: axis counts
 * and the two helpers every module needs (elapsed time, finite floats).
 *
 * No state, no hardware access. Header-only.
 */
#ifndef GARD_FW_TYPES_H
#define GARD_FW_TYPES_H

#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "gard_fw_status.h"

#define GARD_FW_AXES 2u       /* motion axes: 0 = x, 1 = y                   */
#define GARD_FW_AXIS_X 0u
#define GARD_FW_AXIS_Y 1u
#define GARD_FW_FORCE_AXES 3u /* load-cell axes: 0 = x, 1 = y, 2 = z         */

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

/* true when x is neither NaN nor +-Inf. O(1). */
static inline bool gard_fw_finite(float x)
{
    return isfinite(x) != 0;
}

#endif /* GARD_FW_TYPES_H */
