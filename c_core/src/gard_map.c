/* gard_map.c — Motion Restriction Map geometry and edits; see gard_map.h. */
#include "gard/gard_map.h"

#include <math.h>

#include "gard_util.h"

#define MAX_POLYLINE 4096u
#define MAX_ROM 65535u
/* Shapes are clipped to this many cells around the grid, so float to int
 * conversions stay defined for any finite input. */
#define CLIP_CELLS 1.0e6f

gard_status_t gard_map_init(gard_map_t *m, uint32_t width, uint32_t height, float res_mm,
                            float origin_x_mm, float origin_y_mm, uint16_t *index,
                            size_t index_len, void *pool, size_t pool_bytes)
{
    if (m == NULL || !gard_finite(res_mm) || !gard_finite(origin_x_mm) ||
        !gard_finite(origin_y_mm)) {
        return GARD_EINVAL;
    }
    if (!(res_mm > 0.0f && res_mm <= 100.0f) || fabsf(origin_x_mm) > 1.0e6f ||
        fabsf(origin_y_mm) > 1.0e6f) {
        return GARD_ERANGE;
    }
    gard_grid_t g;
    const gard_status_t st =
        gard_grid_init(&g, width, height, 1u, index, index_len, pool, pool_bytes, 0u);
    if (st != GARD_OK) {
        return st;
    }
    m->grid = g;
    m->res_mm = res_mm;
    m->inv_res = 1.0f / res_mm;
    m->origin_mm[0] = origin_x_mm;
    m->origin_mm[1] = origin_y_mm;
    return GARD_OK;
}

void gard_map_cell_of(const gard_map_t *m, float x_mm, float y_mm, int32_t cell[2])
{
    cell[0] = gard_floor_i32((x_mm - m->origin_mm[0]) * m->inv_res);
    cell[1] = gard_floor_i32((y_mm - m->origin_mm[1]) * m->inv_res);
}

int gard_map_permitted_at(const gard_map_t *m, float x_mm, float y_mm)
{
    if (m == NULL || !gard_finite(x_mm) || !gard_finite(y_mm)) {
        return 0;
    }
    int32_t c[2];
    gard_map_cell_of(m, x_mm, y_mm, c);
    return gard_grid_get(&m->grid, c[0], c[1], 0);
}

size_t gard_map_bytes_used(const gard_map_t *m)
{
    if (m == NULL) {
        return 0u;
    }
    return (size_t)m->grid.tiles_x * m->grid.tiles_y * sizeof(uint16_t) +
           (size_t)m->grid.used * m->grid.tile_bytes;
}

/* ---- row spans of convex shapes, in cell units ----------------------------
 * A cell x is covered when its centre x + 0.5 lies inside the shape, so a
 * real interval [a, b] of centre positions maps to cells ceil(a - 0.5) ..
 * floor(b - 0.5). */

static int cells_of_interval(float a, float b, int32_t *x0, int32_t *x1)
{
    a = gard_clampf(a, -CLIP_CELLS, CLIP_CELLS);
    b = gard_clampf(b, -CLIP_CELLS, CLIP_CELLS);
    if (!(b >= a)) {
        return 0;
    }
    *x0 = (int32_t)ceilf(a - 0.5f);
    *x1 = (int32_t)floorf(b - 0.5f) + 1;
    return *x1 > *x0;
}

/* Disc p = {cx, cy, r}: centre-line interval of row y, or 0. */
static int disc_interval(float cx, float cy, float r, int32_t y, float *a, float *b)
{
    const float dy = ((float)y + 0.5f) - cy;
    const float h2 = r * r - dy * dy;
    if (h2 < 0.0f) {
        return 0;
    }
    const float h = sqrtf(h2);
    *a = cx - h;
    *b = cx + h;
    return 1;
}

static int span_disc(const gard_grid_shape_t *s, int32_t y, int32_t *x0, int32_t *x1)
{
    float a;
    float b;
    return disc_interval(s->p[0], s->p[1], s->p[2], y, &a, &b) &&
           cells_of_interval(a, b, x0, x1);
}

/* Convex polygon given by k vertices: interval of the row's centre line. */
static int poly_interval(const float *vx, const float *vy, int k, int32_t y, float *a,
                         float *b)
{
    const float yc = (float)y + 0.5f;
    float lo = INFINITY;
    float hi = -INFINITY;
    for (int i = 0; i < k; i++) {
        const int j = (i + 1) % k;
        const float y0 = vy[i];
        const float y1 = vy[j];
        if ((yc < y0 && yc < y1) || (yc > y0 && yc > y1)) {
            continue;
        }
        float x;
        if (y1 == y0) {
            lo = fminf(lo, fminf(vx[i], vx[j]));
            hi = fmaxf(hi, fmaxf(vx[i], vx[j]));
            continue;
        }
        x = vx[i] + (yc - y0) * (vx[j] - vx[i]) / (y1 - y0);
        lo = fminf(lo, x);
        hi = fmaxf(hi, x);
    }
    if (!(hi >= lo)) {
        return 0;
    }
    *a = lo;
    *b = hi;
    return 1;
}

static int span_triangle(const gard_grid_shape_t *s, int32_t y, int32_t *x0, int32_t *x1)
{
    const float vx[3] = {s->p[0], s->p[2], s->p[4]};
    const float vy[3] = {s->p[1], s->p[3], s->p[5]};
    float a;
    float b;
    return poly_interval(vx, vy, 3, y, &a, &b) && cells_of_interval(a, b, x0, x1);
}

static int span_rect(const gard_grid_shape_t *s, int32_t y, int32_t *x0, int32_t *x1)
{
    const float yc = (float)y + 0.5f;
    if (yc < s->p[1] || yc > s->p[3]) {
        return 0;
    }
    return cells_of_interval(s->p[0], s->p[2], x0, x1);
}

/* Capsule p = {ax, ay, bx, by, r}: the segment's Minkowski sum with a disc,
 * convex, so its row interval is the hull of the end discs' intervals and
 * the body rectangle's. */
static int span_capsule(const gard_grid_shape_t *s, int32_t y, int32_t *x0, int32_t *x1)
{
    const float ax = s->p[0];
    const float ay = s->p[1];
    const float bx = s->p[2];
    const float by = s->p[3];
    const float r = s->p[4];
    float lo = INFINITY;
    float hi = -INFINITY;
    float a;
    float b;
    if (disc_interval(ax, ay, r, y, &a, &b)) {
        lo = fminf(lo, a);
        hi = fmaxf(hi, b);
    }
    if (disc_interval(bx, by, r, y, &a, &b)) {
        lo = fminf(lo, a);
        hi = fmaxf(hi, b);
    }
    const float dx = bx - ax;
    const float dy = by - ay;
    const float len = sqrtf(dx * dx + dy * dy);
    if (len > 0.0f) {
        const float nx = -dy / len * r;
        const float ny = dx / len * r;
        const float vx[4] = {ax + nx, bx + nx, bx - nx, ax - nx};
        const float vy[4] = {ay + ny, by + ny, by - ny, ay - ny};
        if (poly_interval(vx, vy, 4, y, &a, &b)) {
            lo = fminf(lo, a);
            hi = fmaxf(hi, b);
        }
    }
    return hi >= lo && cells_of_interval(lo, hi, x0, x1);
}

static void rows_of(float lo, float hi, gard_grid_shape_t *s)
{
    s->y0 = (int32_t)floorf(gard_clampf(lo, -CLIP_CELLS, CLIP_CELLS)) - 1;
    s->y1 = (int32_t)ceilf(gard_clampf(hi, -CLIP_CELLS, CLIP_CELLS)) + 1;
}

/* Workspace mm → cell units (continuous). */
static float to_cx(const gard_map_t *m, float x_mm)
{
    return (x_mm - m->origin_mm[0]) * m->inv_res;
}

static float to_cy(const gard_map_t *m, float y_mm)
{
    return (y_mm - m->origin_mm[1]) * m->inv_res;
}

static gard_status_t paint(gard_map_t *m, gard_grid_shape_at_fn at, const void *ctx,
                           size_t n, uint32_t value, gard_rect_t *touched)
{
    int32_t box[4];
    const gard_status_t st = gard_grid_paint(&m->grid, at, ctx, n, value, box);
    if (st == GARD_OK && touched != NULL) {
        touched->x0 = box[0];
        touched->y0 = box[1];
        touched->x1 = box[2];
        touched->y1 = box[3];
    }
    return st;
}

static int one_shape(const void *ctx, size_t i, gard_grid_shape_t *out)
{
    (void)i;
    *out = *(const gard_grid_shape_t *)ctx;
    return 1;
}

static gard_status_t check_edit(const gard_map_t *m, uint32_t value)
{
    if (m == NULL) {
        return GARD_EINVAL;
    }
    return value > 1u ? GARD_EINVAL : GARD_OK;
}

gard_status_t gard_map_disc(gard_map_t *m, float cx_mm, float cy_mm, float radius_mm,
                            uint32_t value, gard_rect_t *touched)
{
    gard_status_t st = check_edit(m, value);
    if (st != GARD_OK) {
        return st;
    }
    if (!gard_finite(cx_mm) || !gard_finite(cy_mm) || !gard_finite(radius_mm)) {
        return GARD_EINVAL;
    }
    if (radius_mm < 0.0f || radius_mm > 1.0e5f) {
        return GARD_ERANGE;
    }
    gard_grid_shape_t s = {span_disc, {0}, 0, 0};
    s.p[0] = to_cx(m, cx_mm);
    s.p[1] = to_cy(m, cy_mm);
    s.p[2] = radius_mm * m->inv_res;
    rows_of(s.p[1] - s.p[2], s.p[1] + s.p[2], &s);
    return paint(m, one_shape, &s, 1u, value, touched);
}

gard_status_t gard_map_rect(gard_map_t *m, float x0_mm, float y0_mm, float x1_mm,
                            float y1_mm, uint32_t value, gard_rect_t *touched)
{
    gard_status_t st = check_edit(m, value);
    if (st != GARD_OK) {
        return st;
    }
    if (!gard_finite(x0_mm) || !gard_finite(y0_mm) || !gard_finite(x1_mm) ||
        !gard_finite(y1_mm)) {
        return GARD_EINVAL;
    }
    gard_grid_shape_t s = {span_rect, {0}, 0, 0};
    s.p[0] = to_cx(m, fminf(x0_mm, x1_mm));
    s.p[1] = to_cy(m, fminf(y0_mm, y1_mm));
    s.p[2] = to_cx(m, fmaxf(x0_mm, x1_mm));
    s.p[3] = to_cy(m, fmaxf(y0_mm, y1_mm));
    rows_of(s.p[1], s.p[3], &s);
    return paint(m, one_shape, &s, 1u, value, touched);
}

typedef struct {
    const gard_map_t *m;
    const float *xy;
    size_t n;
    float r_cells;
} path_ctx_t;

static int polyline_shape(const void *ctx, size_t i, gard_grid_shape_t *out)
{
    const path_ctx_t *c = (const path_ctx_t *)ctx;
    const size_t j = c->n == 1u ? 0u : i + 1u;
    out->span = span_capsule;
    out->p[0] = to_cx(c->m, c->xy[2 * i]);
    out->p[1] = to_cy(c->m, c->xy[2 * i + 1]);
    out->p[2] = to_cx(c->m, c->xy[2 * j]);
    out->p[3] = to_cy(c->m, c->xy[2 * j + 1]);
    out->p[4] = c->r_cells;
    out->p[5] = 0.0f;
    rows_of(fminf(out->p[1], out->p[3]) - c->r_cells, fmaxf(out->p[1], out->p[3]) + c->r_cells,
            out);
    return 1;
}

static int all_finite(const float *v, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        if (!gard_finite(v[i])) {
            return 0;
        }
    }
    return 1;
}

gard_status_t gard_map_polyline(gard_map_t *m, const float *xy_mm, size_t n,
                                float width_mm, uint32_t value, gard_rect_t *touched)
{
    gard_status_t st = check_edit(m, value);
    if (st != GARD_OK) {
        return st;
    }
    if (xy_mm == NULL || !gard_finite(width_mm)) {
        return GARD_EINVAL;
    }
    if (n == 0u || n > MAX_POLYLINE || width_mm <= 0.0f || width_mm > 1.0e5f) {
        return GARD_ERANGE;
    }
    if (!all_finite(xy_mm, 2u * n)) {
        return GARD_EINVAL;
    }
    const path_ctx_t c = {m, xy_mm, n, 0.5f * width_mm * m->inv_res};
    return paint(m, polyline_shape, &c, n == 1u ? 1u : n - 1u, value, touched);
}

static int fan_shape(const void *ctx, size_t i, gard_grid_shape_t *out)
{
    const path_ctx_t *c = (const path_ctx_t *)ctx;
    const size_t a = i + 1u;
    const size_t b = (i + 2u) % c->n;
    out->span = span_triangle;
    out->p[0] = to_cx(c->m, c->xy[0]);
    out->p[1] = to_cy(c->m, c->xy[1]);
    out->p[2] = to_cx(c->m, c->xy[2 * a]);
    out->p[3] = to_cy(c->m, c->xy[2 * a + 1]);
    out->p[4] = to_cx(c->m, c->xy[2 * b]);
    out->p[5] = to_cy(c->m, c->xy[2 * b + 1]);
    rows_of(fminf(out->p[1], fminf(out->p[3], out->p[5])),
            fmaxf(out->p[1], fmaxf(out->p[3], out->p[5])), out);
    return 1;
}

gard_status_t gard_map_rom_fan(gard_map_t *m, const float *xy_mm, size_t n, uint32_t value,
                               gard_rect_t *touched)
{
    gard_status_t st = check_edit(m, value);
    if (st != GARD_OK) {
        return st;
    }
    if (xy_mm == NULL) {
        return GARD_EINVAL;
    }
    if (n < 3u || n > MAX_ROM) {
        return GARD_ERANGE;
    }
    if (!all_finite(xy_mm, 2u * n)) {
        return GARD_EINVAL;
    }
    const path_ctx_t c = {m, xy_mm, n, 0.0f};
    /* Triangles (P0, P1, P2) ... (P0, Pn-1, P0): the last is degenerate and
     * closes the path; n - 2 real triangles. */
    return paint(m, fan_shape, &c, n - 2u, value, touched);
}
