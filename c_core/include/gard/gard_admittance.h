/*
 * gard_admittance.h — Admittance Virtual Dynamics (paper §5.2, Eq. 1-3,
 * Algorithm 2): the end-effector behaves as a virtual mass on a rough
 * surface with viscous damping.
 *
 *   v_k = v_{k-1} (1 - b T / m) + (T / m) (f_k + f_{k-1}) / 2   (Tustin, Eq. 3)
 *   |v_k| -= mu g T, not below 0 (Coulomb friction on the magnitude)
 *
 * Units (the paper's k_r): force N, mass kg, damping b in N s/m, velocity
 * mm/s. F/m is in m/s^2, so the velocity gain is T/(m k_r) with
 * k_r = 1e-3 m/mm: Y = 1000 T / m (mm/s per N). g = 9.80665 m/s^2.
 * Friction is applied to the magnitude of the velocity vector, so it only
 * ever shrinks the speed and never reverses the direction.
 *
 * The state is explicit: the velocity of the last step (set it to what the
 * motion restriction finally commanded, so a wall takes the momentum, as the
 * paper's projection intends) and the last force sample. O(1), no memory.
 */
#ifndef GARD_ADMITTANCE_H
#define GARD_ADMITTANCE_H

#include "gard_status.h"

#define GARD_G_M_S2 9.80665f
/* Inputs are clamped to these so the state stays finite for any finite input. */
#define GARD_ADM_MAX_FORCE_N 1.0e5f
#define GARD_ADM_MAX_SPEED_MM_S 1.0e5f

typedef struct {
    float mass_kg;           /* (0.01, 1000] */
    float damping_n_s_per_m; /* [0, 1e5]; b T / m is clamped to 1 */
    float friction_mu;       /* [0, 10] */
} gard_admittance_params_t;

typedef struct {
    float v_mm_s[2];  /* velocity of the last step */
    float f_last_n[2];/* force of the last step (Tustin) */
} gard_admittance_t;

gard_status_t gard_admittance_params_check(const gard_admittance_params_t *p);

/* Zero velocity and force memory. */
void gard_admittance_reset(gard_admittance_t *a);

/*
 * One step: force f_n (N), period dt_s in (0, 0.1]. Writes the desired
 * velocity to v_out (mm/s) and stores it as the state velocity and f_n as
 * the last force. EINVAL/ERANGE on bad input, state unchanged.
 */
gard_status_t gard_admittance_step(gard_admittance_t *a, const gard_admittance_params_t *p,
                                   const float f_n[2], float dt_s, float v_out_mm_s[2]);

#endif /* GARD_ADMITTANCE_H */
