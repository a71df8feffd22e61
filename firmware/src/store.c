/* store.c - the device's store (gard_store.h): the controller and its
 * memory, the host's parameters and clinician limits, the map upload and its
 * commit, the map edit queue, and the main-loop work they leave. The object
 * dictionary's handlers (device_od.c) call the gard_fw_store_* functions; the
 * SDO abort codes they return are the answers of docs/device-od.md. */
#include "gard_store.h"

#include <string.h>

#include "gard_fw.h"
#include "gard_map_codec.h"
#include "gard_sdo_abort.h"

#define A_OK 0u

static float minf(float a, float b)
{
    return a < b ? a : b;
}

static float maxf(float a, float b)
{
    return a > b ? a : b;
}

float gard_fw_device_speed_mm_s(const gard_fw_t *fw)
{
    return minf(fw->cfg.safety.speed_limit_mm_s[0], fw->cfg.safety.speed_limit_mm_s[1]);
}

float gard_fw_device_force_n(const gard_fw_t *fw)
{
    return minf(fw->cfg.safety.force_limit_n[0], fw->cfg.safety.force_limit_n[1]);
}

bool gard_fw_configuration_state(const gard_fw_t *fw)
{
    return fw->state != GARD_FW_STATE_RUNNING;
}

void gard_fw_store_init(gard_fw_t *fw)
{
    gard_fw_store_t *s = &fw->store;
    uint8_t i;
    memset(s, 0, sizeof(*s));
    gard_ctrl_default_params(&s->params);
    s->limits.max_speed_mm_s = gard_fw_device_speed_mm_s(fw);
    s->limits.max_force_n = gard_fw_device_force_n(fw);
    for (i = 0u; i < GARD_FW_AXES; i++) {
        s->limits.ws_min_mm[i] = fw->cfg.safety.soft_min_mm[i];
        s->limits.ws_max_mm[i] = fw->cfg.safety.soft_max_mm[i];
        /* the positions boot inside the workspace, so each reads back as a
         * value its own write would take (the EDS DefaultValue) */
        s->move_mm[i] = s->limits.ws_min_mm[i];
        s->vlp_mm[i] = s->limits.ws_min_mm[i];
        s->game_mm[i] = s->limits.ws_min_mm[i];
    }
}

gard_status_t gard_fw_attach_core(gard_fw_t *fw, gard_ctrl_t *ctrl, gard_map_t *map,
                                     gard_spring_field_t *field, void *scratch,
                                     size_t scratch_bytes)
{
    gard_fw_store_t *s;
    gard_status_t st;
    if (fw == NULL || fw->hal == NULL || (scratch == NULL && scratch_bytes != 0u)) {
        return GARD_EINVAL;
    }
    if (ctrl != NULL && (map == NULL || ctrl->map != map || ctrl->field != field ||
                         (field != NULL && scratch_bytes < gard_spring_scratch_bytes(field)))) {
        return GARD_EINVAL;
    }
    if (fw->state == GARD_FW_STATE_RUNNING && fw->motion.source == GARD_FW_MOTION_CORE) {
        return GARD_ESTATE;
    }
    st = gard_fw_motion_attach(&fw->motion, ctrl);
    if (st != GARD_OK) {
        return st;
    }
    s = &fw->store;
    s->ctrl = ctrl;
    s->map = (ctrl != NULL) ? map : NULL;
    s->field = (ctrl != NULL) ? field : NULL;
    s->scratch = (ctrl != NULL) ? scratch : NULL;
    s->scratch_bytes = (ctrl != NULL) ? scratch_bytes : 0u;
    s->map_index_cap = (s->map != NULL) ? (size_t)map->grid.tiles_x * map->grid.tiles_y : 0u;
    s->field_index_cap =
        (s->field != NULL) ? (size_t)field->grid.tiles_x * field->grid.tiles_y : 0u;
    if (ctrl != NULL) {
        s->params = ctrl->params;
        s->limits.max_speed_mm_s = minf(ctrl->params.v_max_mm_s, gard_fw_device_speed_mm_s(fw));
        for (uint8_t i = 0u; i < GARD_FW_AXES; i++) {
            s->limits.ws_min_mm[i] = maxf(ctrl->params.workspace_min_mm[i], fw->cfg.safety.soft_min_mm[i]);
            s->limits.ws_max_mm[i] = minf(ctrl->params.workspace_max_mm[i], fw->cfg.safety.soft_max_mm[i]);
        }
        s->upload.width_cells = map->grid.width;
        s->upload.height_cells = map->grid.height;
        s->upload.res_mm = map->res_mm;
        s->upload.origin_mm[0] = map->origin_mm[0];
        s->upload.origin_mm[1] = map->origin_mm[1];
    }
    return GARD_OK;
}

gard_status_t gard_fw_set_upload_buffer(gard_fw_t *fw, void *buf, size_t bytes)
{
    if (fw == NULL || (buf == NULL && bytes != 0u) || bytes > (size_t)UINT32_MAX) {
        return GARD_EINVAL;
    }
    fw->store.upload.buf = (uint8_t *)buf;
    fw->store.upload.cap_bytes = (buf == NULL) ? 0u : (uint32_t)bytes;
    fw->store.upload.len_bytes = 0u;
    fw->store.upload.open = false;
    return GARD_OK;
}

/* Range check of a float: VALUE (non-finite), TOO_LOW, TOO_HIGH. lo_open:
 * the low bound itself is not allowed. */
uint32_t gard_fw_check_f(float f, float lo, bool lo_open, float hi)
{
    if (!gard_finite(f)) {
        return GARD_SDO_ABORT_VALUE;
    }
    if (f < lo || (lo_open && f <= lo)) {
        return GARD_SDO_ABORT_TOO_LOW;
    }
    if (f > hi) {
        return GARD_SDO_ABORT_TOO_HIGH;
    }
    return A_OK;
}

uint32_t gard_fw_store_set_params(gard_fw_t *fw, const gard_ctrl_params_t *p)
{
    if (gard_ctrl_params_check(p) != GARD_OK) {
        return GARD_SDO_ABORT_VALUE;
    }
    if (fw->store.ctrl != NULL && gard_ctrl_set_params(fw->store.ctrl, p) != GARD_OK) {
        return GARD_SDO_ABORT_VALUE;
    }
    fw->store.params = *p;
    return A_OK;
}

uint32_t gard_fw_store_set_zone(gard_fw_t *fw, float zone_mm, uint32_t method)
{
    gard_fw_store_t *s = &fw->store;
    gard_spring_field_t *f = s->field;
    float fres;
    if (f == NULL || s->map == NULL) {
        return GARD_SDO_ABORT_STATE;
    }
    fres = s->map->res_mm * (float)(1u << f->shift);
    if (zone_mm / fres > 250.0f) {
        return GARD_SDO_ABORT_TOO_HIGH;
    }
    if (gard_spring_init(f, s->map, f->shift, zone_mm, method, f->grid.index, s->field_index_cap,
                         f->grid.pool, (size_t)f->grid.slots * f->grid.tile_bytes) != GARD_OK) {
        return GARD_SDO_ABORT_VALUE;
    }
    if (fw->cfg.spring_staged != 0u) {
        /* queued for the main loop (gard_fw_background_step); AAN_SOFT waits
         * for the valid field */
        f->valid = 0;
        s->spring_pending_rebuild = true;
        return A_OK;
    }
    if (gard_spring_build(f, s->map, s->scratch, s->scratch_bytes) != GARD_OK) {
        return GARD_SDO_ABORT_NO_MEMORY;
    }
    return A_OK;
}

uint32_t gard_fw_store_set_limit(gard_fw_t *fw, uint8_t sub, float f)
{
    gard_fw_store_t *s = &fw->store;
    gard_ctrl_params_t p = s->params;
    const uint32_t ax = (sub - 1u) & 1u; /* 3, 5: x; 4, 6: y */
    uint32_t c;
    if (sub == 2u) { /* the supervisor's force limit, not a controller parameter */
        s->limits.max_force_n = f;
        fw->safety.cfg.force_limit_n[0] = f;
        fw->safety.cfg.force_limit_n[1] = f;
        return A_OK;
    }
    if (sub == 1u) {
        p.v_max_mm_s = f;
        p.path_speed_mm_s = minf(p.path_speed_mm_s, f);
        p.ievc.recovery_speed_mm_s = minf(p.ievc.recovery_speed_mm_s, f);
    } else if (sub <= 4u) {
        p.workspace_min_mm[ax] = f;
    } else {
        p.workspace_max_mm[ax] = f;
    }
    c = gard_fw_store_set_params(fw, &p);
    if (c != A_OK) {
        return c;
    }
    if (sub == 1u) {
        s->limits.max_speed_mm_s = f;
        s->move_speed_mm_s = minf(s->move_speed_mm_s, f);
    } else if (sub <= 4u) {
        s->limits.ws_min_mm[ax] = f;
    } else {
        s->limits.ws_max_mm[ax] = f;
    }
    return A_OK;
}

/* The upload's geometry against the buffers: cheap, so a staged commit is
 * refused at once when it could never fit. */
static bool upload_crc_ok(const gard_fw_store_t *s)
{
    return gard_crc32(0u, s->upload.buf, s->upload.len_bytes) == s->upload.crc;
}

/* with_crc: the CRC too (0.3 M instructions on the M4F for the circle, so a
 * staged commit leaves it to the main loop). */
static uint32_t map_commit_check(const gard_fw_t *fw, bool with_crc)
{
    const gard_fw_store_t *s = &fw->store;
    const gard_spring_field_t *f = s->field;
    if (!gard_fw_configuration_state(fw) || s->map == NULL) {
        return GARD_SDO_ABORT_STATE;
    }
    if (s->upload.len_bytes == 0u || s->upload.open || (with_crc && !upload_crc_ok(s))) {
        return GARD_SDO_ABORT_CRC;
    }
    if (s->upload.width_cells == 0u || s->upload.height_cells == 0u || s->upload.width_cells > GARD_GRID_MAX_SIDE ||
        s->upload.height_cells > GARD_GRID_MAX_SIDE || gard_fw_check_f(s->upload.res_mm, 0.0f, true, 100.0f) != A_OK ||
        !gard_finite(s->upload.origin_mm[0]) || !gard_finite(s->upload.origin_mm[1])) {
        return GARD_SDO_ABORT_VALUE;
    }
    if (gard_grid_index_len(s->upload.width_cells, s->upload.height_cells) > s->map_index_cap) {
        return GARD_SDO_ABORT_NO_MEMORY;
    }
    if (f != NULL) {
        uint32_t fw_w = gard_spring_field_side(s->upload.width_cells, f->shift);
        uint32_t fw_h = gard_spring_field_side(s->upload.height_cells, f->shift);
        float fres = s->upload.res_mm * (float)(1u << f->shift);
        if (gard_grid_index_len(fw_w, fw_h) > s->field_index_cap) {
            return GARD_SDO_ABORT_NO_MEMORY;
        }
        if (f->zone_mm / fres > 250.0f) {
            return GARD_SDO_ABORT_VALUE;
        }
    }
    return A_OK;
}

/* The stream's mixed map tiles (exact, a counting pass): 0 or the abort code. */
static uint32_t map_commit_stream(const gard_fw_store_t *s, uint32_t *mixed)
{
    const gard_status_t st = gard_map_codec_check(s->upload.buf, s->upload.len_bytes, s->upload.width_cells, s->upload.height_cells,
                                                     mixed);
    if (st == GARD_ENOMEM) {
        return GARD_SDO_ABORT_NO_MEMORY;
    }
    if (st != GARD_OK) {
        return GARD_SDO_ABORT_STORE;
    }
    return *mixed > s->map->grid.slots ? GARD_SDO_ABORT_NO_MEMORY : A_OK;
}

static size_t align8(size_t n)
{
    return (n + 7u) & ~(size_t)7u;
}

/* true when the field's pool holds every tile of the new map's field: it
 * cannot run out, no trial needed (the host's default pools). */
static bool field_fits_anyway(const gard_fw_store_t *s)
{
    const gard_spring_field_t *f = s->field;
    return f == NULL ||
           (size_t)f->grid.slots >= gard_grid_index_len(gard_spring_field_side(s->upload.width_cells, f->shift),
                                                        gard_spring_field_side(s->upload.height_cells, f->shift));
}

/* Start the trial of a commit: the new map (`mixed` tiles) decoded into the
 * field's pool, a one-slot trial field over it, its rebuild job. The live
 * field is lost from here on (invalid until rebuilt: from the new map after
 * a good trial, from the old one after a failed one); the live map is not
 * touched. 0 or NO_MEMORY (the pool is too small to hold the trial). */
static uint32_t trial_begin(gard_fw_t *fw, uint32_t mixed)
{
    gard_fw_store_t *s = &fw->store;
    gard_spring_field_t *f = s->field;
    uint8_t *mem = f->grid.pool;
    const size_t mem_bytes = (size_t)f->grid.slots * f->grid.tile_bytes;
    const size_t map_idx = gard_grid_index_len(s->upload.width_cells, s->upload.height_cells);
    const size_t fld_idx = gard_grid_index_len(gard_spring_field_side(s->upload.width_cells, f->shift),
                                               gard_spring_field_side(s->upload.height_cells, f->shift));
    const size_t map_pool = (size_t)mixed * gard_grid_tile_bytes(1u);
    const size_t o_pool = align8(map_idx * 2u);
    const size_t o_fidx = align8(o_pool + map_pool);
    const size_t o_fpool = align8(o_fidx + fld_idx * 2u);
    const size_t tile8 = gard_grid_tile_bytes(8u);
    f->valid = 0;
    s->spring_job.active = 0;
    s->spring_pending_edit = false;
    s->spring_pending_rebuild = false;
    if (mem == NULL || o_fpool + tile8 > mem_bytes) {
        return GARD_SDO_ABORT_NO_MEMORY;
    }
    if (gard_map_init(&s->upload.trial_map, s->upload.width_cells, s->upload.height_cells, s->upload.res_mm, s->upload.origin_mm[0],
                      s->upload.origin_mm[1], (uint16_t *)(void *)mem, map_idx, mem + o_pool,
                      map_pool) != GARD_OK ||
        gard_map_codec_apply(&s->upload.trial_map, s->upload.buf, s->upload.len_bytes) != GARD_OK ||
        gard_spring_init(&s->upload.trial_field, &s->upload.trial_map, f->shift, f->zone_mm, f->method,
                         (uint16_t *)(void *)(mem + o_fidx), fld_idx, mem + o_fpool,
                         tile8) != GARD_OK ||
        gard_spring_job_rebuild(&s->spring_job, &s->upload.trial_field) != GARD_OK) {
        return GARD_SDO_ABORT_NO_MEMORY;
    }
    s->upload.trial_tiles = 0u;
    s->upload.trial_running = true;
    return A_OK;
}

/* Count up to max_tiles more field tiles of the trial: each is computed
 * into the trial field's single slot (the build reads only the map) and
 * given back. 1 while tiles are left, 0 when the count is done, or the
 * abort code (> 1) when it ended: NO_MEMORY if the field's pool is too
 * small for the new map's field. */
static uint32_t trial_step(gard_fw_t *fw, uint32_t max_tiles)
{
    gard_fw_store_t *s = &fw->store;
    gard_spring_field_t *t = &s->upload.trial_field;
    for (uint32_t k = 0u; k < max_tiles && s->spring_job.active; k++) {
        const uint32_t tx = s->spring_job.next[0];
        const uint32_t ty = s->spring_job.next[1];
        if (gard_spring_job_step(&s->spring_job, t, &s->upload.trial_map, s->scratch, s->scratch_bytes,
                                 1u) < 0) {
            s->upload.trial_running = false;
            return GARD_SDO_ABORT_NO_MEMORY;
        }
        if (t->grid.used != 0u) {
            s->upload.trial_tiles++;
            (void)gard_grid_fill_tile(&t->grid, tx, ty, 255u); /* (tx, ty) is the job's own tile: in range */
        }
        if (s->upload.trial_tiles > s->field->grid.slots) {
            s->spring_job.active = 0;
        }
    }
    if (s->spring_job.active) {
        return 1u;
    }
    s->upload.trial_running = false;
    return s->upload.trial_tiles > s->field->grid.slots ? GARD_SDO_ABORT_NO_MEMORY : A_OK;
}

/* After a failed trial: the old map is untouched, its field is rebuilt
 * from it (queued when staged) with the same zone and method. */
static void trial_restore(gard_fw_t *fw)
{
    const gard_spring_field_t *f = fw->store.field;
    /* the zone and method the field already had: neither abort of
     * set_zone (no field, zone too wide) can happen */
    (void)gard_fw_store_set_zone(fw, f->zone_mm, f->method);
}

/* The new map replaces the old one and the spring field is rebuilt (queued
 * when staged). The stream has been checked (map_commit_stream) and, unless
 * the field's pool holds every tile, its field counted (trial_*). ~8 M
 * Cortex-M4F instructions for the 5.6 KB circle: never inside an MCU tick. */
static uint32_t map_commit_install(gard_fw_t *fw)
{
    gard_fw_store_t *s = &fw->store;
    gard_map_t *m = s->map;
    gard_spring_field_t *f = s->field;
    if (gard_map_init(m, s->upload.width_cells, s->upload.height_cells, s->upload.res_mm, s->upload.origin_mm[0], s->upload.origin_mm[1],
                      m->grid.index, s->map_index_cap, m->grid.pool,
                      (size_t)m->grid.slots * m->grid.tile_bytes) != GARD_OK ||
        gard_map_codec_apply(m, s->upload.buf, s->upload.len_bytes) != GARD_OK) {
        return GARD_SDO_ABORT_GENERAL; /* cannot happen after the checks above */
    }
    s->map_crc = s->upload.crc;
    s->map_gen++;
    s->upload.committed = true;
    if (s->ctrl != NULL) {
        gard_ctrl_reset(s->ctrl);
    }
    if (f != NULL) {
        return gard_fw_store_set_zone(fw, f->zone_mm, f->method);
    }
    return A_OK;
}

/* The whole commit in one call (the host, spring_staged = 0): nothing is
 * installed unless the map and its spring field both fit. */
static uint32_t map_commit_apply(gard_fw_t *fw)
{
    uint32_t mixed = 0u;
    uint32_t code = map_commit_stream(&fw->store, &mixed);
    if (code != A_OK) {
        return code;
    }
    if (!field_fits_anyway(&fw->store)) {
        code = trial_begin(fw, mixed);
        while (code == A_OK && (code = trial_step(fw, 0xFFFFu)) == 1u) {
        }
        if (code != A_OK) {
            trial_restore(fw);
            return code;
        }
    }
    return map_commit_install(fw);
}

/* 0x2310:7. With cfg.spring_staged (the MCU) the commit is checked for its
 * geometry and queued; gard_fw_background_step runs it and 0x2310:10 holds
 * its outcome (the abort code the request would have answered, 0 = done,
 * 1 = queued). Meanwhile the upload objects, edits and modes answer
 * "device state". */
uint32_t gard_fw_store_commit(gard_fw_t *fw)
{
    gard_fw_store_t *s = &fw->store;
    const uint32_t c = map_commit_check(fw, fw->cfg.spring_staged == 0u);
    if (c != A_OK) {
        return c;
    }
    if (fw->cfg.spring_staged != 0u) {
        s->upload.commit_status = GARD_FW_WORK_QUEUED;
        s->upload.commit_pending = true;
        return A_OK;
    }
    return map_commit_apply(fw);
}

/* The edit's parameters, checked before anything is painted or queued. */
static uint32_t map_edit_check(const gard_fw_t *fw)
{
    const gard_fw_store_t *s = &fw->store;
    const float *p = s->edit.p_mm;
    uint32_t k;
    if (s->map == NULL) {
        return GARD_SDO_ABORT_STATE;
    }
    for (k = 0u; k < 4u; k++) {
        if (!gard_finite(p[k])) {
            return GARD_SDO_ABORT_VALUE;
        }
    }
    if (s->edit.shape != 2u && p[2] <= 0.0f) { /* disc radius, polyline width */
        return GARD_SDO_ABORT_VALUE;
    }
    if (s->edit.shape == 3u && s->edit.poly_bytes < 8u) {
        return GARD_SDO_ABORT_NO_DATA;
    }
    return A_OK;
}

/* Paint the checked edit (atomic: ENOMEM leaves the map as it was), then
 * bring the spring field along: queued for the main loop (staged) or in
 * place. The painter publishes each tile's index entry before it frees a
 * slot (gard_grid.c), so a tick that preempts a staged paint reads the old
 * or the new value of each cell. */
static uint32_t map_edit_apply(gard_fw_t *fw)
{
    gard_fw_store_t *s = &fw->store;
    const float *p = s->edit.p_mm;
    gard_rect_t r;
    gard_status_t st;
    memset(&r, 0, sizeof(r));
    switch (s->edit.shape) {
    case 1u: st = gard_map_disc(s->map, p[0], p[1], p[2], s->edit.value, &r); break;
    case 2u: st = gard_map_rect(s->map, p[0], p[1], p[2], p[3], s->edit.value, &r); break;
    default:
        st = gard_map_polyline(s->map, s->edit.poly_mm, s->edit.poly_bytes / 8u, p[2], s->edit.value, &r);
        break;
    }
    if (st == GARD_ENOMEM) {
        return GARD_SDO_ABORT_NO_MEMORY;
    }
    if (st != GARD_OK) {
        return GARD_SDO_ABORT_VALUE;
    }
    s->map_gen++;
    if (s->field != NULL && fw->cfg.spring_staged != 0u) {
        /* masked: a tick's rebuild request may set the pending flags too */
        const uint32_t saved = fw->hal->critical_enter(fw->hal->ctx);
        if (r.x0 < r.x1 && r.y0 < r.y1) {
            if (!s->spring_pending_edit) {
                s->spring_pending = r;
            } else {
                gard_rect_t *q = &s->spring_pending;
                q->x0 = r.x0 < q->x0 ? r.x0 : q->x0;
                q->y0 = r.y0 < q->y0 ? r.y0 : q->y0;
                q->x1 = r.x1 > q->x1 ? r.x1 : q->x1;
                q->y1 = r.y1 > q->y1 ? r.y1 : q->y1;
            }
            s->spring_pending_edit = true;
        }
        fw->hal->critical_exit(fw->hal->ctx, saved);
        return A_OK;
    }
    if (s->field != NULL && s->field->valid != 0 && r.x0 < r.x1 && r.y0 < r.y1 &&
        gard_spring_update(s->field, s->map, &r, s->scratch, s->scratch_bytes) != GARD_OK) {
        return GARD_SDO_ABORT_NO_MEMORY;
    }
    return A_OK;
}

/* 0x2320:7. With cfg.spring_staged (the MCU) an edit is only checked and
 * queued: painting a 50 x 50 mm rectangle takes ~0.18 M instructions, more
 * than a 1 ms tick at 168 MHz, so gard_fw_background_step paints it and
 * 0x2320:8 tells when. One edit at a time: while one is queued, the edit
 * objects, 0x2321 and a map commit answer "device state". */
uint32_t gard_fw_store_edit(gard_fw_t *fw)
{
    gard_fw_store_t *s = &fw->store;
    const uint32_t c = map_edit_check(fw);
    if (c != A_OK) {
        return c;
    }
    if (fw->cfg.spring_staged != 0u) {
        s->edit.status = GARD_FW_WORK_QUEUED;
        s->edit.pending = true;
        return A_OK;
    }
    return map_edit_apply(fw);
}

/* 0x2311: the upload's bytes into the staging buffer. The engine has
 * refused it while a queued commit reads the buffer (lock "commit"). */
uint32_t gard_fw_store_upload_data(gard_fw_t *fw, uint32_t offset, const uint8_t *data,
                                   uint32_t len, uint32_t total, bool last)
{
    gard_fw_upload_t *u = &fw->store.upload;
    if (data == NULL && !last) { /* open */
        if (u->buf == NULL || total > u->cap_bytes) {
            u->len_bytes = 0u;
            return GARD_SDO_ABORT_NO_MEMORY;
        }
        u->len_bytes = 0u;
        u->open = true;
        u->committed = false;
        return A_OK;
    }
    if (data == NULL) { /* the transfer died */
        u->len_bytes = 0u;
        u->open = false;
        return A_OK;
    }
    if (!u->open || offset > u->cap_bytes || len > u->cap_bytes - offset) {
        u->len_bytes = 0u;
        u->open = false;
        return GARD_SDO_ABORT_NO_MEMORY;
    }
    memcpy(u->buf + offset, data, len);
    if (last) {
        u->len_bytes = offset + len; /* the SDO server has checked it against total */
        u->open = false;
    }
    return A_OK;
}

/* 0x2321: the polyline's points, finite floats, 1..GARD_FW_POLY_MAX of them.
 * The engine has refused it while a queued edit reads them (lock "edit"). */
uint32_t gard_fw_store_polyline(gard_fw_t *fw, uint32_t offset, const uint8_t *data,
                                uint32_t len, uint32_t total, bool last)
{
    gard_fw_store_t *s = &fw->store;
    if (data == NULL && !last) {
        if (total < 8u || total > sizeof(s->edit.poly_mm) || (total % 8u) != 0u) {
            return GARD_SDO_ABORT_LENGTH;
        }
        s->edit.poly_bytes = 0u;
        return A_OK;
    }
    if (data == NULL) {
        s->edit.poly_bytes = 0u;
        return A_OK;
    }
    if (offset > sizeof(s->edit.poly_mm) || len > sizeof(s->edit.poly_mm) - offset) {
        s->edit.poly_bytes = 0u;
        return GARD_SDO_ABORT_LENGTH;
    }
    memcpy((uint8_t *)s->edit.poly_mm + offset, data, len);
    if (last) {
        uint32_t k;
        for (k = 0u; k < (offset + len) / 4u; k++) {
            if (!gard_finite(s->edit.poly_mm[k])) {
                s->edit.poly_bytes = 0u;
                return GARD_SDO_ABORT_VALUE;
            }
        }
        s->edit.poly_bytes = offset + len;
    }
    return A_OK;
}

int32_t gard_fw_background_step(gard_fw_t *fw, uint32_t max_tiles)
{
    if (fw == NULL || max_tiles == 0u) {
        return GARD_EINVAL;
    }
    gard_fw_store_t *s = &fw->store;
    if (s->map == NULL) {
        return 0;
    }
    if (s->upload.commit_pending) {
        /* A queued upload commit (~8 M instructions for the circle): CRC,
         * stream check, then, when the field's pool could run out, the new
         * map's field counted max_tiles tiles a call, then the install.
         * Modes, edits and zone changes are refused meanwhile, so no tick
         * reads the map or the field. */
        uint32_t code;
        if (s->upload.trial_running) {
            code = trial_step(fw, max_tiles);
            if (code == 1u) {
                return 1;
            }
            if (code == A_OK) {
                code = map_commit_install(fw);
            } else {
                trial_restore(fw);
            }
        } else {
            uint32_t mixed = 0u;
            code = upload_crc_ok(s) ? map_commit_stream(s, &mixed) : GARD_SDO_ABORT_CRC;
            if (code == A_OK && !field_fits_anyway(s)) {
                code = trial_begin(fw, mixed);
                if (code == A_OK) {
                    return 1; /* counted in the next calls */
                }
                trial_restore(fw);
            } else if (code == A_OK) {
                code = map_commit_install(fw);
            }
        }
        s->upload.commit_status = code;
        s->upload.commit_pending = false;
        return 1 + (s->spring_pending_rebuild || s->spring_job.active ? 1 : 0);
    }
    if (s->edit.pending) {
        /* A queued map edit, unmasked: the tick reads the map meanwhile.
         * edit_pending is cleared last (after the call's stores), so the
         * tick refuses new edits until this one is in. */
        s->edit.status = map_edit_apply(fw); /* 0 or the abort code the request would give */
        s->edit.pending = false;
        return 1 + (s->spring_job.active || s->spring_pending_edit ? 1 : 0);
    }
    if (s->field == NULL) {
        return 0;
    }
    /* Take what the tick queued, with the tick masked for these few stores
     * (clearing the field for a rebuild is O(tiles) index writes). */
    const uint32_t saved = fw->hal->critical_enter(fw->hal->ctx);
    if (s->spring_pending_rebuild) {
        (void)gard_spring_job_rebuild(&s->spring_job, s->field); /* EINVAL only on NULL: field checked above */
        s->spring_pending_rebuild = false;
        s->spring_pending_edit = false;
    } else if (s->spring_pending_edit) {
        (void)gard_spring_job_add(&s->spring_job, s->field, &s->spring_pending); /* EINVAL only on NULL */
        s->spring_pending_edit = false;
    }
    fw->hal->critical_exit(fw->hal->ctx, saved);
    if (!s->spring_job.active) {
        return 0;
    }
    /* Unmasked: only this context writes the field's tiles; the tick reads
     * them (a tile being copied reads part old, part new values, both valid
     * extensions) and may edit the map meanwhile, which queues that region
     * again. */
    return gard_spring_job_step(&s->spring_job, s->field, s->map, s->scratch, s->scratch_bytes,
                                max_tiles);
}
