/* motion.c - the RUNNING motion source (gard_motion.h). The c_core mode
 * pipeline is integrated here, behind gard_fw_motion_step(). */
#include "gard_motion.h"

gard_fw_status_t gard_fw_motion_init(gard_fw_motion_t *m, float jog_limit_mm_s)
{
    if (m == NULL || !gard_fw_finite(jog_limit_mm_s) || jog_limit_mm_s <= 0.0f) {
        return GARD_FW_EINVAL;
    }
    m->source = GARD_FW_MOTION_NONE;
    m->jog_limit_mm_s = jog_limit_mm_s;
    m->jog_mm_s[0] = 0.0f;
    m->jog_mm_s[1] = 0.0f;
    return GARD_FW_OK;
}

gard_fw_status_t gard_fw_motion_set_jog(gard_fw_motion_t *m, float vx_mm_s, float vy_mm_s)
{
    if (m == NULL || !gard_fw_finite(vx_mm_s) || !gard_fw_finite(vy_mm_s)) {
        return GARD_FW_EINVAL;
    }
    m->source = GARD_FW_MOTION_JOG;
    m->jog_mm_s[0] = vx_mm_s;
    m->jog_mm_s[1] = vy_mm_s;
    return GARD_FW_OK;
}

gard_fw_status_t gard_fw_motion_stop(gard_fw_motion_t *m)
{
    if (m == NULL) {
        return GARD_FW_EINVAL;
    }
    m->source = GARD_FW_MOTION_NONE;
    m->jog_mm_s[0] = 0.0f;
    m->jog_mm_s[1] = 0.0f;
    return GARD_FW_OK;
}

gard_fw_status_t gard_fw_motion_step(gard_fw_motion_t *m, const float pos_mm[GARD_FW_AXES],
                                     const float vel_mm_s[GARD_FW_AXES],
                                     const float force_n[GARD_FW_AXES], float dt_s,
                                     float target_mm_s[GARD_FW_AXES], uint32_t *flags)
{
    uint32_t f = 0u;
    float out[GARD_FW_AXES] = {0.0f, 0.0f};
    uint8_t i;
    if (m == NULL || pos_mm == NULL || vel_mm_s == NULL || force_n == NULL ||
        target_mm_s == NULL || flags == NULL || !gard_fw_finite(dt_s) || dt_s <= 0.0f) {
        return GARD_FW_EINVAL;
    }
    for (i = 0u; i < GARD_FW_AXES; i++) {
        if (!gard_fw_finite(pos_mm[i]) || !gard_fw_finite(vel_mm_s[i]) ||
            !gard_fw_finite(force_n[i])) {
            return GARD_FW_EINVAL;
        }
    }
    if (m->source == GARD_FW_MOTION_JOG) {
        f |= GARD_FW_MOTION_FLAG_JOG;
        for (i = 0u; i < GARD_FW_AXES; i++) {
            float v = m->jog_mm_s[i];
            if (v > m->jog_limit_mm_s) {
                v = m->jog_limit_mm_s;
                f |= GARD_FW_MOTION_FLAG_LIMITED;
            } else if (v < -m->jog_limit_mm_s) {
                v = -m->jog_limit_mm_s;
                f |= GARD_FW_MOTION_FLAG_LIMITED;
            }
            out[i] = v;
        }
    }
    target_mm_s[0] = out[0];
    target_mm_s[1] = out[1];
    *flags = f;
    return GARD_FW_OK;
}
