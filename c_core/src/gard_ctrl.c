/* gard_ctrl.c — operation modes and output limits; see gard_ctrl.h. */
#include "gard/gard_ctrl.h"

#include <stddef.h>

#include "gard/gard_guard.h"
#include "gard/gard_num.h"

/* dt used to shape the safe output when the given dt itself is invalid. */
#define SAFE_DT_S 1.0e-3f

const char *gard_mode_name(uint32_t mode)
{
#define NAME_(name, value) [(value)] = #name,
    static const char *const names[] = {GARD_MODE_LIST(NAME_)};
#undef NAME_
    return (mode < (uint32_t)GARD_MODE_COUNT && names[mode] != NULL) ? names[mode] : "?";
}

void gard_ctrl_default_params(gard_ctrl_params_t *p)
{
    if (p == NULL) {
        return;
    }
    p->v_max_mm_s = 160.0f;
    p->a_max_mm_s2 = 1600.0f;
    p->workspace_min_mm[0] = 0.0f;
    p->workspace_min_mm[1] = 0.0f;
    p->workspace_max_mm[0] = 650.0f;
    p->workspace_max_mm[1] = 550.0f;
    p->ievc.lookahead_s = 0.02f;
    p->ievc.recovery_speed_mm_s = 10.0f;
    p->ievc.brake_mm_s2 = 1600.0f;
    p->ievc.wall_decel_mm_s2 = 1600.0f; /* a_max: the lag is the margin (gard_guard.h) */
    p->ievc.lag_s = 0.005f;
    p->ievc.variant = GARD_IEVC_SUBCELL;
    p->ievc.centerline = 1u;
    p->path_centerline = 1u;
    p->path_speed_mm_s = 20.0f;
    p->path_dir[0] = 1.0f;
    p->path_dir[1] = 0.0f;
    p->admittance.mass_kg = 10.0f;
    p->admittance.damping_n_s_per_m = 0.0f;
    p->admittance.friction_mu = 0.02f;
    p->impedance.k_n_per_mm = 1.0f;
    p->impedance.c_n_s_per_mm = 0.0f;
    p->guide_k_n_per_mm = 0.5f;
    p->guide_c_n_s_per_mm = 0.05f;
    p->guide_lead_mm = 20.0f;
}

static int in_range(float v, float lo, float hi)
{
    return v >= lo && v <= hi;
}

gard_status_t gard_ctrl_params_check(const gard_ctrl_params_t *p)
{
    if (p == NULL) {
        return GARD_EINVAL;
    }
    const float vals[] = {p->v_max_mm_s,         p->a_max_mm_s2,        p->workspace_min_mm[0],
                          p->workspace_min_mm[1], p->workspace_max_mm[0], p->workspace_max_mm[1],
                          p->path_speed_mm_s,     p->path_dir[0],        p->path_dir[1],
                          p->guide_k_n_per_mm,    p->guide_c_n_s_per_mm, p->guide_lead_mm};
    for (size_t i = 0; i < sizeof vals / sizeof vals[0]; i++) {
        if (!gard_finite(vals[i])) {
            return GARD_EINVAL;
        }
    }
    gard_status_t st = gard_ievc_params_check(&p->ievc);
    if (st == GARD_OK) {
        st = gard_admittance_params_check(&p->admittance);
    }
    if (st == GARD_OK) {
        st = gard_impedance_params_check(&p->impedance);
    }
    if (st != GARD_OK) {
        return st;
    }
    if (!(p->v_max_mm_s > 0.0f && p->v_max_mm_s <= 1000.0f) ||
        !(p->a_max_mm_s2 > 0.0f && p->a_max_mm_s2 <= 1.0e5f) ||
        !(p->workspace_max_mm[0] > p->workspace_min_mm[0]) ||
        !(p->workspace_max_mm[1] > p->workspace_min_mm[1]) ||
        !in_range(p->workspace_min_mm[0], -1.0e5f, 1.0e5f) ||
        !in_range(p->workspace_min_mm[1], -1.0e5f, 1.0e5f) ||
        !in_range(p->workspace_max_mm[0], -1.0e5f, 1.0e5f) ||
        !in_range(p->workspace_max_mm[1], -1.0e5f, 1.0e5f) ||
        !in_range(p->path_speed_mm_s, 0.0f, p->v_max_mm_s) ||
        !(gard_norm2(p->path_dir[0], p->path_dir[1]) > 1.0e-6f) || p->path_centerline > 1u ||
        !in_range(p->guide_k_n_per_mm, 0.0f, 100.0f) ||
        !in_range(p->guide_c_n_s_per_mm, 0.0f, 10.0f) ||
        !(p->guide_lead_mm > 0.0f && p->guide_lead_mm <= 1000.0f)) {
        return GARD_ERANGE;
    }
    return GARD_OK;
}

static void unit(const float v[2], float out[2])
{
    const float n = gard_norm2(v[0], v[1]);
    out[0] = v[0] / n;
    out[1] = v[1] / n;
}

/* A spring field serves the map it was made for, and only that one. */
static int field_of(const gard_spring_field_t *field, const gard_map_t *map)
{
    return field == NULL ||
           (field->map == map &&
            field->grid.width == gard_spring_field_side(map->grid.width, field->shift) &&
            field->grid.height == gard_spring_field_side(map->grid.height, field->shift));
}

gard_status_t gard_ctrl_init(gard_ctrl_t *c, const gard_ctrl_params_t *p, const gard_map_t *map,
                             const gard_spring_field_t *field, const gard_ring_cache_t *rings)
{
    if (c == NULL || map == NULL || rings == NULL || rings->points == NULL ||
        !field_of(field, map)) {
        return GARD_EINVAL;
    }
    const gard_status_t st = gard_ctrl_params_check(p);
    if (st != GARD_OK) {
        return st;
    }
    c->params = *p;
    c->map = map;
    c->field = field;
    c->rings = rings;
    gard_ctrl_reset(c);
    return GARD_OK;
}

gard_status_t gard_ctrl_set_params(gard_ctrl_t *c, const gard_ctrl_params_t *p)
{
    if (c == NULL) {
        return GARD_EINVAL;
    }
    const gard_status_t st = gard_ctrl_params_check(p);
    if (st != GARD_OK) {
        return st;
    }
    c->params = *p;
    return GARD_OK;
}

gard_status_t gard_ctrl_set_field(gard_ctrl_t *c, const gard_spring_field_t *field)
{
    if (c == NULL) {
        return GARD_EINVAL;
    }
    if (!field_of(field, c->map)) {
        return GARD_EINVAL;
    }
    if (field == NULL && c->mode == (uint32_t)GARD_MODE_AAN_SOFT) {
        return GARD_ESTATE;
    }
    c->field = field;
    return GARD_OK;
}

void gard_ctrl_reset(gard_ctrl_t *c)
{
    if (c == NULL) {
        return;
    }
    c->mode = GARD_MODE_IDLE;
    gard_admittance_reset(&c->adm);
    c->v_cmd_mm_s[0] = c->v_cmd_mm_s[1] = 0.0f;
    unit(c->params.path_dir, c->dir);
    c->vlp_dir[0] = c->dir[0];
    c->vlp_dir[1] = c->dir[1];
    c->vlp_mm[0] = c->vlp_mm[1] = 0.0f;
    c->search = (gard_ievc_search_t){0};
    c->vlp_search = (gard_ievc_search_t){0};
}

gard_status_t gard_ctrl_set_mode(gard_ctrl_t *c, uint32_t mode, const float pos_mm[2])
{
    if (c == NULL || pos_mm == NULL || !gard_finite(pos_mm[0]) || !gard_finite(pos_mm[1])) {
        return GARD_EINVAL;
    }
    if (mode >= GARD_MODE_COUNT) {
        return GARD_ERANGE;
    }
    if (mode == (uint32_t)GARD_MODE_AAN_SOFT && (c->field == NULL || !c->field->valid)) {
        return GARD_ESTATE;
    }
    c->mode = mode;
    c->adm.v_mm_s[0] = c->v_cmd_mm_s[0];
    c->adm.v_mm_s[1] = c->v_cmd_mm_s[1];
    c->adm.f_last_n[0] = c->adm.f_last_n[1] = 0.0f;
    unit(c->params.path_dir, c->dir);
    c->vlp_dir[0] = c->dir[0];
    c->vlp_dir[1] = c->dir[1];
    c->vlp_mm[0] = pos_mm[0];
    c->vlp_mm[1] = pos_mm[1];
    c->search = (gard_ievc_search_t){0};
    c->vlp_search = (gard_ievc_search_t){0};
    return GARD_OK;
}

static int input_ok(const gard_ctrl_input_t *in)
{
    for (int i = 0; i < 2; i++) {
        if (!gard_finite(in->pos_mm[i]) || !gard_finite(in->vel_mm_s[i]) ||
            !gard_finite(in->force_n[i])) {
            return 0;
        }
    }
    return gard_finite(in->dt_s) && in->dt_s > 0.0f && in->dt_s <= 0.1f;
}

/* Decelerate v toward zero by at most a*dt per axis, keeping direction. */
static void decelerate(const float v[2], float a_dt, float out[2])
{
    const float m = fabsf(v[0]) > fabsf(v[1]) ? fabsf(v[0]) : fabsf(v[1]);
    const float k = m > a_dt ? (m - a_dt) / m : 0.0f;
    out[0] = v[0] * k;
    out[1] = v[1] * k;
}

/* Speed limit, workspace braking, acceleration limit, in that order. */
static void limit_output(const gard_ctrl_params_t *p, const float v_prev[2], const float pos[2],
                         float dt, float v[2], uint32_t *flags)
{
    const float s = gard_norm2(v[0], v[1]);
    if (s > p->v_max_mm_s) {
        v[0] *= p->v_max_mm_s / s;
        v[1] *= p->v_max_mm_s / s;
        *flags |= GARD_FLAG_SPEED_LIMIT;
    }
    for (int i = 0; i < 2; i++) {
        const float room_hi = p->workspace_max_mm[i] - pos[i];
        const float room_lo = pos[i] - p->workspace_min_mm[i];
        /* Brake at half the acceleration limit: the other half is headroom
         * for the drives' velocity-loop lag and the tick quantisation. */
        const float up = room_hi > 0.0f ? sqrtf(p->a_max_mm_s2 * room_hi) : 0.0f;
        const float down = room_lo > 0.0f ? sqrtf(p->a_max_mm_s2 * room_lo) : 0.0f;
        if (v[i] > up) {
            v[i] = up;
            *flags |= GARD_FLAG_WORKSPACE;
        } else if (v[i] < -down) {
            v[i] = -down;
            *flags |= GARD_FLAG_WORKSPACE;
        }
    }
    const float dvx = v[0] - v_prev[0];
    const float dvy = v[1] - v_prev[1];
    const float m = fabsf(dvx) > fabsf(dvy) ? fabsf(dvx) : fabsf(dvy);
    const float a_dt = p->a_max_mm_s2 * dt;
    if (m > a_dt) {
        v[0] = v_prev[0] + dvx * (a_dt / m);
        v[1] = v_prev[1] + dvy * (a_dt / m);
        *flags |= GARD_FLAG_ACCEL_LIMIT;
    }
}

/* Follow the map at path speed from q along dir; reverses at dead ends.
 * Updates dir; returns the velocity. */
static void march(const gard_ctrl_t *c, const float q[2], float dir[2], float v[2],
                  uint32_t *flags, gard_ievc_search_t *search)
{
    const gard_view_t view = gard_view_of_map(c->map);
    const float speed = c->params.path_speed_mm_s;
    gard_ievc_params_t ip = c->params.ievc;
    ip.centerline = c->params.path_centerline != 0u ? (uint32_t)GARD_IEVC_CENTERLINE_PATH
                                                    : (uint32_t)GARD_IEVC_CENTERLINE_OFF;
    if (search->started == 0u) {
        /* the first step: along the band the nearer way from the direction
         * asked for, even when that points across it (off the band the
         * recovery below finds the way back first) */
        search->started = 1u;
        (void)gard_ievc_path_start(c->rings, c->map, &view, q, dir, dir);
    }
    float want[2] = {speed * dir[0], speed * dir[1]};
    uint32_t f = 0;
    (void)gard_ievc_step_search(&ip, c->rings, c->map, &view, q, want, v, &f, search);
    /* reverse at a dead end, not while a recovery search is still going on
     * (that would spend its budget twice and report a reversal), nor when
     * nothing is within reach at all (LOST: the search looks every way, so
     * the way back finds nothing either; it searched twice a tick) */
    if (speed > 0.0f && (f & GARD_FLAG_BLOCKED) != 0u && (f & GARD_FLAG_SEARCHING) == 0u) {
        dir[0] = -dir[0];
        dir[1] = -dir[1];
        want[0] = -want[0];
        want[1] = -want[1];
        f = GARD_FLAG_REVERSED;
        (void)gard_ievc_step_search(&ip, c->rings, c->map, &view, q, want, v, &f, search);
    }
    const float n = gard_norm2(v[0], v[1]);
    /* The direction of travel is where the band goes on (IEVC's aim before
     * the recovery and the limits: through a crossing, straight on). */
    if (search->has_ahead != 0u) {
        dir[0] = search->ahead[0];
        dir[1] = search->ahead[1];
    } else if (n > GARD_IEVC_SPEED_EPS_MM_S) {
        dir[0] = v[0] / n;
        dir[1] = v[1] / n;
    }
    *flags |= f;
}

/* The virtual leading point moves as march() says, but never from a
 * permitted cell onto a prohibited one: it has no drives, so no stopping
 * guard keeps it on the map, and across the inner corner of a narrow band
 * IEVC's straight step cuts the corner, its recovery brings it back the
 * next tick, and it stayed there for ever (a drawn L in a 2 mm band: the
 * guided handle stopped at the corner). A step that would leave the map
 * slides: the same step turned by 15, 30 ... 90 degrees either way, the
 * smaller turn first, shortened to its projection on the step (a wall
 * takes the normal part), the first that stays on the map; none: it waits.
 * Off the map (a start beyond reach) the recovery moves it as before. */
static void vlp_advance(const gard_map_t *m, float vlp[2], const float vv[2], float dt)
{
    /* cos and sin of 15 degrees: the turns are built up by rotation */
    const float c15 = 0.96592583f, s15 = 0.25881905f;
    const float dx = vv[0] * dt, dy = vv[1] * dt;
    if (gard_map_permitted_at(m, vlp[0] + dx, vlp[1] + dy) != 0 ||
        gard_map_permitted_at(m, vlp[0], vlp[1]) == 0) {
        vlp[0] += dx;
        vlp[1] += dy;
        return;
    }
    float cs = 1.0f, sn = 0.0f; /* the turn so far */
    for (int k = 1; k <= 6; k++) {
        const float c2 = cs * c15 - sn * s15;
        sn = sn * c15 + cs * s15;
        cs = c2;
        for (int side = -1; side <= 1; side += 2) {
            const float sv = (float)side * sn;
            const float tx = cs * (cs * dx - sv * dy), ty = cs * (sv * dx + cs * dy);
            if (gard_map_permitted_at(m, vlp[0] + tx, vlp[1] + ty) != 0) {
                vlp[0] += tx;
                vlp[1] += ty;
                return;
            }
        }
    }
}

static gard_view_t outer_view(const gard_ctrl_t *c)
{
    if (c->field != NULL && c->field->valid) {
        return gard_view_of_spring(c->field);
    }
    return gard_view_of_map(c->map);
}

/* The stopping guard (gard_guard.h) on the final command v: the speed along
 * v must let the drives stop, after their lag, before the first prohibited
 * point of `keep` ahead. Else the fastest command along v that does and that
 * the acceleration limit reaches from v_prev, else v_prev braked at a_max. */
static void guard(const gard_ctrl_t *c, const gard_view_t *keep, const gard_ievc_search_t *search,
                  const float pos[2], float dt, float v[2], uint32_t *flags)
{
    const gard_ctrl_params_t *p = &c->params;
    const float decel = p->ievc.wall_decel_mm_s2;
    const float s = gard_norm2(v[0], v[1]);
    float anchor[2];
    if (!(decel > 0.0f) || !(s >= GARD_IEVC_SPEED_EPS_MM_S) ||
        !gard_guard_anchor(c->map, keep, pos, search, anchor)) {
        return;
    }
    const float u[2] = {v[0] / s, v[1] / s};
    const float need = gard_guard_stop_mm(s, p->ievc.lag_s, decel);
    const float d = gard_guard_clearance(c->map, keep, anchor, u, need);
    if (d >= need) {
        return;
    }
    const float s_ok = gard_guard_stop_speed(d, p->ievc.lag_s, decel);
    /* the smallest k with k u inside the acceleration box around v_prev */
    const float a_dt = p->a_max_mm_s2 * dt;
    float k_lo = 0.0f;
    for (int i = 0; i < 2; i++) {
        const float lo = c->v_cmd_mm_s[i] - a_dt, hi = c->v_cmd_mm_s[i] + a_dt;
        if (u[i] > 1.0e-6f) {
            k_lo = fmaxf(k_lo, lo / u[i]);
        } else if (u[i] < -1.0e-6f) {
            k_lo = fmaxf(k_lo, hi / u[i]);
        }
    }
    if (s_ok >= k_lo) {
        v[0] = s_ok * u[0];
        v[1] = s_ok * u[1];
    } else {
        decelerate(c->v_cmd_mm_s, a_dt, v);
    }
    *flags |= GARD_FLAG_GUARD;
}

gard_status_t gard_ctrl_step(gard_ctrl_t *c, const gard_ctrl_input_t *in,
                             gard_ctrl_output_t *out)
{
    if (c == NULL || out == NULL) {
        return GARD_EINVAL;
    }
    const gard_ctrl_params_t *p = &c->params;
    if (in == NULL || !input_ok(in)) {
        const float dt = (in != NULL && gard_finite(in->dt_s) && in->dt_s > 0.0f &&
                          in->dt_s <= 0.1f) ? in->dt_s : SAFE_DT_S;
        decelerate(c->v_cmd_mm_s, p->a_max_mm_s2 * dt, out->v_mm_s);
        /* The drives are told this command, so it is the last one: repeated
         * bad input brakes tick by tick, and the acceleration limit holds
         * from it when valid input returns. The virtual mass moves with it. */
        c->v_cmd_mm_s[0] = c->adm.v_mm_s[0] = out->v_mm_s[0];
        c->v_cmd_mm_s[1] = c->adm.v_mm_s[1] = out->v_mm_s[1];
        out->force_total_n[0] = out->force_total_n[1] = 0.0f;
        out->spring_n[0] = out->spring_n[1] = 0.0f;
        out->vlp_mm[0] = c->vlp_mm[0];
        out->vlp_mm[1] = c->vlp_mm[1];
        out->flags = GARD_FLAG_BAD_INPUT;
        return GARD_EINVAL;
    }
    const float dt = in->dt_s;
    uint32_t flags = 0;
    float v[2] = {0.0f, 0.0f};
    float force[2] = {in->force_n[0], in->force_n[1]};
    float spring[2] = {0.0f, 0.0f};
    float dir[2] = {c->dir[0], c->dir[1]};
    float vlp[2] = {c->vlp_mm[0], c->vlp_mm[1]};
    float vlp_dir[2] = {c->vlp_dir[0], c->vlp_dir[1]};
    gard_admittance_t adm = c->adm;
    int uses_admittance = 0;
    gard_view_t keep = gard_view_of_map(c->map); /* the set the handle is kept in */
    int guarded = 1;

    switch (c->mode) {
    case GARD_MODE_POWERED:
        march(c, in->pos_mm, dir, v, &flags, &c->search);
        break;
    case GARD_MODE_TRANSPARENT:
    case GARD_MODE_AAN_HARD: {
        const gard_view_t view = gard_view_of_map(c->map);
        float vd[2];
        (void)gard_admittance_step(&adm, &p->admittance, force, dt, vd);
        (void)gard_ievc_step_search(&p->ievc, c->rings, c->map, &view, in->pos_mm, vd, v,
                                    &flags, &c->search);
        uses_admittance = 1;
        break;
    }
    case GARD_MODE_AAN_SOFT: {
        if (c->field == NULL || !c->field->valid) {
            /* The field went invalid (failed update): hold still. */
            flags |= GARD_FLAG_BLOCKED;
            break;
        }
        const gard_view_t view = gard_view_of_spring(c->field);
        keep = view;
        float fo[2];
        float vd[2];
        (void)gard_impedance_step(&p->impedance, c->field, in->pos_mm, adm.v_mm_s, force, fo,
                                  spring, &flags);
        force[0] = fo[0];
        force[1] = fo[1];
        (void)gard_admittance_step(&adm, &p->admittance, force, dt, vd);
        (void)gard_ievc_step_search(&p->ievc, c->rings, c->map, &view, in->pos_mm, vd, v,
                                    &flags, &c->search);
        uses_admittance = 1;
        break;
    }
    case GARD_MODE_GUIDED: {
        const float ex = vlp[0] - in->pos_mm[0];
        const float ey = vlp[1] - in->pos_mm[1];
        if (gard_norm2(ex, ey) > p->guide_lead_mm) {
            flags |= GARD_FLAG_VLP_WAITING;
        } else {
            float vv[2];
            march(c, vlp, vlp_dir, vv, &flags, &c->vlp_search);
            vlp_advance(c->map, vlp, vv, dt);
        }
        spring[0] = p->guide_k_n_per_mm * (vlp[0] - in->pos_mm[0]) -
                    p->guide_c_n_s_per_mm * adm.v_mm_s[0];
        spring[1] = p->guide_k_n_per_mm * (vlp[1] - in->pos_mm[1]) -
                    p->guide_c_n_s_per_mm * adm.v_mm_s[1];
        force[0] += spring[0];
        force[1] += spring[1];
        const gard_view_t view = outer_view(c);
        keep = view;
        float vd[2];
        (void)gard_admittance_step(&adm, &p->admittance, force, dt, vd);
        (void)gard_ievc_step_search(&p->ievc, c->rings, c->map, &view, in->pos_mm, vd, v,
                                    &flags, &c->search);
        uses_admittance = 1;
        break;
    }
    default: /* IDLE: come to rest */
        guarded = 0;
        break;
    }

    limit_output(p, c->v_cmd_mm_s, in->pos_mm, dt, v, &flags);
    if (guarded) {
        guard(c, &keep, &c->search, in->pos_mm, dt, v, &flags);
    }

    /* Commit. The virtual mass moves as the drives are told to: a wall or a
     * limit takes its momentum (the paper's projection). */
    if (uses_admittance) {
        adm.v_mm_s[0] = v[0];
        adm.v_mm_s[1] = v[1];
    }
    c->adm = adm;
    c->dir[0] = dir[0];
    c->dir[1] = dir[1];
    c->vlp_mm[0] = vlp[0];
    c->vlp_mm[1] = vlp[1];
    c->vlp_dir[0] = vlp_dir[0];
    c->vlp_dir[1] = vlp_dir[1];
    c->v_cmd_mm_s[0] = v[0];
    c->v_cmd_mm_s[1] = v[1];
    out->v_mm_s[0] = v[0];
    out->v_mm_s[1] = v[1];
    out->force_total_n[0] = force[0];
    out->force_total_n[1] = force[1];
    out->spring_n[0] = spring[0];
    out->spring_n[1] = spring[1];
    out->vlp_mm[0] = vlp[0];
    out->vlp_mm[1] = vlp[1];
    out->flags = flags;
    return GARD_OK;
}
