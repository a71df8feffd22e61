/*
 * gard_motion.h - the motion source of the RUNNING state: the one seam
 * between the firmware and the control algorithms.
 *
 *   gard_fw_motion_step(m, position mm, measured velocity mm/s, force N,
 *                       dt s) -> target velocity mm/s + status flags
 *
 * The firmware calls it once per tick in RUNNING, after the safety checks
 * and before the limit/clamp stage; whatever it returns is still clamped
 * (speed, acceleration, soft limits) and supervised. The c_core mode
 * pipeline (impedance -> admittance -> IEVC) is integrated behind this
 * function, in src/motion.c only; until then the source is the service jog:
 * a host-set constant velocity, itself limited to jog_limit_mm_s.
 *
 * Inputs, all in axis coordinates of the homed machine: pos_mm[2],
 * vel_mm_s[2] (drive velocity actual), force_n[2] (x, y hand force after
 * the firmware's 80 SPS -> tick-rate estimator; stale or saturated force
 * never reaches here because the supervisor stops first), dt_s (the tick
 * period).
 *
 * Memory: caller-owned struct, no pointers kept. O(1) for the jog.
 */
#ifndef GARD_MOTION_H
#define GARD_MOTION_H

#include "gard_fw_types.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum gard_fw_motion_source {
    GARD_FW_MOTION_NONE = 0, /* no source: target 0                      */
    GARD_FW_MOTION_JOG       /* service jog at a host-set velocity       */
} gard_fw_motion_source_t;

/* Status flags returned by gard_fw_motion_step(). */
#define GARD_FW_MOTION_FLAG_JOG (1u << 0)     /* output comes from the jog  */
#define GARD_FW_MOTION_FLAG_LIMITED (1u << 1) /* request clipped by source  */

typedef struct gard_fw_motion {
    gard_fw_motion_source_t source;
    float jog_limit_mm_s;      /* per-axis jog speed limit                 */
    float jog_mm_s[GARD_FW_AXES];
} gard_fw_motion_t;

/* Source NONE. EINVAL: NULL, jog_limit_mm_s not finite or <= 0. */
gard_fw_status_t gard_fw_motion_init(gard_fw_motion_t *m, float jog_limit_mm_s);

/* Select the jog at (vx, vy) mm/s. EINVAL: NULL or non-finite values. */
gard_fw_status_t gard_fw_motion_set_jog(gard_fw_motion_t *m, float vx_mm_s, float vy_mm_s);

/* Select no source (target 0). EINVAL on NULL. */
gard_fw_status_t gard_fw_motion_stop(gard_fw_motion_t *m);

/* The seam (see above). Writes target_mm_s[2] and *flags. EINVAL: NULL
 * pointers, non-finite inputs, dt_s <= 0 (outputs untouched). */
gard_fw_status_t gard_fw_motion_step(gard_fw_motion_t *m, const float pos_mm[GARD_FW_AXES],
                                     const float vel_mm_s[GARD_FW_AXES],
                                     const float force_n[GARD_FW_AXES], float dt_s,
                                     float target_mm_s[GARD_FW_AXES], uint32_t *flags);

#ifdef __cplusplus
}
#endif

#endif /* GARD_MOTION_H */
