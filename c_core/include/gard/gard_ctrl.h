/*
 * gard_ctrl.h — the GARD operation modes (paper §4, §6.6) as one controller
 * with one step per control tick:
 *
 *   POWERED      speed * direction --------------------------> IEVC(map)
 *   TRANSPARENT  force -> admittance --------------------------> IEVC(map)
 *   AAN_HARD     same pipeline as TRANSPARENT (a trajectory map)
 *   AAN_SOFT     force -> impedance(spring map) -> admittance -> IEVC(zone edge)
 *   GUIDED       virtual leading point marches along the map (as POWERED);
 *                force + spring to the point -> admittance -> IEVC(zone edge
 *                if a spring map is attached, else the map)
 *
 * then, in every mode: speed limit (whole vector scaled, so IEVC's direction
 * survives), workspace braking (an axis may only approach a workspace edge at
 * a speed it can shed within the remaining distance at a_max / 2, the other
 * half being headroom for the drives' lag), the acceleration limit on the
 * change of the command, and the stopping guard (gard_guard.h) against the
 * set the mode keeps the handle in: the map, or in AAN_SOFT (and GUIDED with
 * a field) the spring zone's outer edge, and its ridges inside walls thinner
 * than two zones (gard_spring.h).
 *
 * The guarantee (docs/algorithms.md, "The wall", argues it and says how it
 * is tested): for every map, mode, mass, force and parameter in range, the
 * handle is never farther than one cell (point to the nearest permitted
 * cell's square) outside that set, at every tick: sliding, in corners, into
 * dead ends, at any speed up to v_max. A handle that is outside (after an
 * edit, a fault, power-up) moves back in at recovery_speed_mm_s without the
 * user's help and is never BLOCKED from moving back in or along the wall:
 * back within 200 ms from a cell out at every resolution in 0.25-1 mm, and
 * from up to 1.5 mm out at the default 10 mm/s (farther takes
 * distance / recovery speed). It rests on:
 *  - the drives following the command within ievc.lag_s and braking at
 *    ievc.wall_decel_mm_s2 <= a_max (defaults 5 ms and a_max: the emulated
 *    CiA 402 drive's 2 ms velocity loop plus the SYNC/PDO latency; a slower
 *    loop needs its lag set here);
 *  - the position input being where the handle is (the drives'
 *    encoders); the force moves nothing by itself (non-backdrivable drives:
 *    a patient, however strong, only changes the command);
 *  - the map as it stands: a live edit that puts the handle outside starts
 *    a recovery, it does not breach the guarantee.
 * Where the drives' lag exceeds lag_s (or their braking is weaker than
 * wall_decel) no command can keep the bound, and the guard can only brake.
 * Sticking: a push of >= 5 N along a corridor or band >= 1 mm wide moves the
 * handle from any permitted start, with the defaults. POWERED and the guided
 * point reverse only where a band ends (BLOCKED on the path's circle), and
 * complete open and closed paths, spirals, hairpins and 10 mm turns at 1 to
 * 160 mm/s within a cell of the band; at shallow crossings of two bands
 * (15-45 degrees) they still take the other band in 12 of 96 measured runs
 * (docs/algorithms.md, "Following a path").
 *
 * Inputs: position (mm), measured velocity (mm/s), force (N), period (s).
 * Output: target velocity (mm/s) per axis and GARD_FLAG_* status flags.
 * The output is finite and within the speed and acceleration limits for any
 * input: on invalid input (NaN/Inf, dt out of range) the step returns
 * GARD_EINVAL and writes a safe output, the last command decelerated at
 * a_max toward zero, with GARD_FLAG_BAD_INPUT; that output becomes the last
 * command (and the virtual mass's velocity), so repeated bad input brakes to
 * rest tick by tick and the first valid step after it keeps to the
 * acceleration limit. Nothing else of the state changes.
 *
 * Ownership: the controller keeps pointers to the map, the optional spring
 * field and the ring cache; the caller owns them and may edit the map
 * between steps (then call gard_spring_update for the touched rectangle).
 * Memory: sizeof(gard_ctrl_t), no allocation. Time per step: O(1) plus the
 * IEVC search (gard_ievc.h).
 */
#ifndef GARD_CTRL_H
#define GARD_CTRL_H

#include <stdint.h>

#include "gard_admittance.h"
#include "gard_ievc.h"
#include "gard_map.h"
#include "gard_spring.h"

/* The operation modes, in one list: the enum and gard_mode_name() are made
 * from it. X(name, value). */
#define GARD_MODE_LIST(X) \
    X(IDLE, 0)            \
    X(POWERED, 1)         \
    X(TRANSPARENT, 2)     \
    X(AAN_HARD, 3)        \
    X(AAN_SOFT, 4)        \
    X(GUIDED, 5)

#define GARD_MODE_ENUM_(name, value) GARD_MODE_##name = (value),
typedef enum { GARD_MODE_LIST(GARD_MODE_ENUM_) } gard_mode_t;
#undef GARD_MODE_ENUM_

/* The number of modes (values 0 .. GARD_MODE_COUNT - 1). */
#define GARD_MODE_ONE_(name, value) +1
enum { GARD_MODE_COUNT = 0 GARD_MODE_LIST(GARD_MODE_ONE_) };
#undef GARD_MODE_ONE_

/* Name of a mode without the prefix ("IDLE", "POWERED", ...); "?" for a
 * value that is no mode. Never NULL. O(1). */
const char *gard_mode_name(uint32_t mode);

typedef struct {
    /* limits, every mode */
    float v_max_mm_s;            /* (0, 1000]: per-axis and vector speed limit */
    float a_max_mm_s2;           /* (0, 1e5]: per-axis acceleration limit */
    float workspace_min_mm[2];   /* soft workspace limits */
    float workspace_max_mm[2];
    /* motion restriction */
    gard_ievc_params_t ievc;
    /* POWERED and the guided point */
    float path_speed_mm_s;       /* [0, v_max] */
    float path_dir[2];           /* initial direction (need not be unit, non-zero) */
    uint32_t path_centerline;    /* 1 (default): follow the band's centre line */
    /* TRANSPARENT / AAN / GUIDED */
    gard_admittance_params_t admittance;
    /* AAN_SOFT */
    gard_impedance_params_t impedance;
    /* GUIDED */
    float guide_k_n_per_mm;      /* [0, 100] spring from the end-effector to the point */
    float guide_c_n_s_per_mm;    /* [0, 10] damper on the end-effector velocity */
    float guide_lead_mm;         /* (0, 1000] the point waits when farther ahead */
} gard_ctrl_params_t;

typedef struct {
    float pos_mm[2];
    float vel_mm_s[2];
    float force_n[2];
    float dt_s;                  /* (0, 0.1] */
} gard_ctrl_input_t;

typedef struct {
    float v_mm_s[2];             /* target velocity for the drives */
    float force_total_n[2];      /* force fed to the admittance (diagnostic) */
    float spring_n[2];           /* impedance spring + damper force */
    float vlp_mm[2];             /* virtual leading point (GUIDED) */
    uint32_t flags;              /* GARD_FLAG_* */
} gard_ctrl_output_t;

typedef struct {
    gard_ctrl_params_t params;
    const gard_map_t *map;
    const gard_spring_field_t *field;  /* may be NULL */
    const gard_ring_cache_t *rings;
    uint32_t mode;                     /* gard_mode_t */
    gard_admittance_t adm;
    float v_cmd_mm_s[2];               /* last output (acceleration limit) */
    float dir[2];                      /* POWERED direction of travel, unit */
    float vlp_mm[2];                   /* GUIDED virtual leading point */
    float vlp_dir[2];
    gard_ievc_search_t search;         /* the handle's recovery search (bounded per step) */
    gard_ievc_search_t vlp_search;     /* the virtual leading point's (GUIDED) */
} gard_ctrl_t;

/* Defaults for a GARD of docs/hardware.md at 1 kHz: v_max 160 mm/s, a_max 1600
 * mm/s^2, 650 x 550 mm workspace, look-ahead 20 ms, 10 kg, mu 0.02,
 * K 1 N/mm, path speed 20 mm/s. */
void gard_ctrl_default_params(gard_ctrl_params_t *p);

gard_status_t gard_ctrl_params_check(const gard_ctrl_params_t *p);

/* Initialise in IDLE. field may be NULL (then AAN_SOFT is refused); a field
 * initialised for another map is GARD_EINVAL. */
gard_status_t gard_ctrl_init(gard_ctrl_t *c, const gard_ctrl_params_t *p, const gard_map_t *map,
                             const gard_spring_field_t *field, const gard_ring_cache_t *rings);

/* Replace the parameters (checked; state kept). */
gard_status_t gard_ctrl_set_params(gard_ctrl_t *c, const gard_ctrl_params_t *p);

/* Attach another spring field (or NULL); one initialised for another map
 * (gard_spring_init) is refused with GARD_EINVAL, as by gard_ctrl_init. */
gard_status_t gard_ctrl_set_field(gard_ctrl_t *c, const gard_spring_field_t *field);

/*
 * Enter a mode at position pos_mm. Velocity memory is carried over (bumpless),
 * the guided point starts at pos_mm. ERANGE for an unknown mode, ESTATE for
 * AAN_SOFT without a valid spring field.
 */
gard_status_t gard_ctrl_set_mode(gard_ctrl_t *c, uint32_t mode, const float pos_mm[2]);

/* Forget all motion memory (after a protective stop): command 0, IDLE. */
void gard_ctrl_reset(gard_ctrl_t *c);

/* One control tick. See the file comment for the contract. */
gard_status_t gard_ctrl_step(gard_ctrl_t *c, const gard_ctrl_input_t *in,
                             gard_ctrl_output_t *out);

#endif /* GARD_CTRL_H */
