/*
 * gard_sim.h — simulation aids in C, so a Python (or target) caller can run
 * N control ticks in one call: a plant that integrates velocity under the
 * motors' speed and acceleration limits, and a hand (patient) model.
 *
 * Plant: per axis, the drive's velocity loop is a first-order lag of time
 * constant tau_s (0 = ideal) whose change is limited to a_max * dt, speed
 * to v_max; position integrates the velocity (trapezoid) and is clamped to
 * [pos_min, pos_max] (the end stops). Non-backdrivable: force never enters.
 * Hand: f = k (target - p) - c v + extra, magnitude capped at f_max.
 * Memory: the caller's arrays; no allocation. Time O(n) control steps.
 */
#ifndef GARD_SIM_H
#define GARD_SIM_H

#include <stddef.h>
#include <stdint.h>

#include "gard_ctrl.h"

typedef struct {
    float v_max_mm_s;      /* per axis */
    float a_max_mm_s2;     /* per axis */
    float tau_s;           /* velocity-loop lag, [0, 1] */
    float pos_min_mm[2];
    float pos_max_mm[2];
    float pos_mm[2];       /* state */
    float vel_mm_s[2];     /* state */
} gard_plant_t;

/* GARD defaults: 160 mm/s, 1600 mm/s^2, tau 2 ms, 650 x 550 mm, at (x, y). */
void gard_plant_default(gard_plant_t *p, float x_mm, float y_mm);

/* One plant step toward the commanded velocity. EINVAL on non-finite input. */
gard_status_t gard_plant_step(gard_plant_t *p, const float cmd_mm_s[2], float dt_s);

typedef struct {
    const float *target_mm; /* n x 2 hand targets, or NULL for no spring */
    const float *extra_n;   /* n x 2 added forces (noise, pushes), or NULL */
    float k_n_per_mm;       /* hand stiffness toward the target */
    float c_n_s_per_mm;     /* hand damping */
    float f_max_n;          /* cap on the force magnitude, > 0 */
} gard_hand_t;

/* Per-tick record written by gard_sim_run (each array n x 2, flags n; any
 * may be NULL). */
typedef struct {
    float *pos_mm;
    float *vel_mm_s;
    float *cmd_mm_s;
    float *force_n;
    float *spring_n;
    uint32_t *flags;
} gard_trace_t;

/*
 * Run n ticks of period dt_s: hand force from the plant state → controller
 * step (measured velocity = plant velocity) → plant step. Stops at the first
 * controller error and returns it; *done = ticks completed.
 */
gard_status_t gard_sim_run(gard_ctrl_t *c, gard_plant_t *plant, const gard_hand_t *hand,
                           size_t n, float dt_s, const gard_trace_t *trace, size_t *done);

#endif /* GARD_SIM_H */
