/* gard_spring.c — Spring Force Map and Impedance Controller; see gard_spring.h. */
#include "gard/gard_spring.h"

#include <math.h>
#include <string.h>

#include "gard_util.h"

#define MAX_ZONE_CELLS 250

uint32_t gard_spring_field_side(uint32_t map_cells, uint32_t shift)
{
    if (shift > 4u) {
        return 0u;
    }
    return (map_cells + (1u << shift) - 1u) >> shift;
}

/* Margin of field cells around a tile that its values depend on. */
static int32_t kernel_radius(const gard_spring_field_t *f)
{
    return (f->zone_cells + 1) / 2;
}

static int32_t margin(const gard_spring_field_t *f)
{
    return f->method == (uint32_t)GARD_SPRING_PAPER_CONV ? 2 * kernel_radius(f) : f->zone_cells;
}

/* Scratch layout, all in one caller buffer (sizes for window side w). */
typedef struct {
    uint8_t *mask;   /* w*w: sampled permitted cells of the window */
    uint16_t *g;     /* w*w: horizontal distance to a permitted cell, capped */
    int32_t *d2;     /* w*w: squared distance, capped */
    uint8_t *e;      /* w*w: expanded map (paper method) */
    uint16_t *pre;   /* w*(w+1): row prefix sums of e */
    uint8_t *out;    /* 1024: the tile being built */
} scratch_t;

static size_t window_side(const gard_spring_field_t *f)
{
    return (size_t)(GARD_TILE + 2 * margin(f));
}

size_t gard_spring_scratch_bytes(const gard_spring_field_t *f)
{
    if (f == NULL) {
        return 0u;
    }
    const size_t w = window_side(f);
    /* d2 first for alignment, then the 16-bit arrays, then bytes. */
    return 4u * w * w + 2u * w * w + 2u * w * (w + 1u) + 2u * w * w + 1024u + 8u;
}

static int scratch_split(const gard_spring_field_t *f, void *mem, size_t bytes, scratch_t *s)
{
    if (mem == NULL || bytes < gard_spring_scratch_bytes(f) || ((uintptr_t)mem & 3u) != 0u) {
        return 0;
    }
    const size_t w = window_side(f);
    uint8_t *p = (uint8_t *)mem;
    s->d2 = (int32_t *)(void *)p;
    p += 4u * w * w;
    s->g = (uint16_t *)(void *)p;
    p += 2u * w * w;
    s->pre = (uint16_t *)(void *)p;
    p += 2u * w * (w + 1u);
    s->mask = p;
    p += w * w;
    s->e = p;
    p += w * w;
    s->out = p;
    return 1;
}

gard_status_t gard_spring_init(gard_spring_field_t *f, const gard_map_t *map, uint32_t shift,
                               float zone_mm, uint32_t method, uint16_t *index,
                               size_t index_len, void *pool, size_t pool_bytes)
{
    if (f == NULL || map == NULL || !gard_finite(zone_mm)) {
        return GARD_EINVAL;
    }
    if (shift > 4u || method > (uint32_t)GARD_SPRING_PAPER_CONV || !(zone_mm > 0.0f) ||
        zone_mm > 500.0f) {
        return GARD_ERANGE;
    }
    const float res = map->res_mm * (float)(1u << shift);
    const float cells = ceilf(zone_mm / res);
    if (cells > (float)MAX_ZONE_CELLS) {
        return GARD_ERANGE;
    }
    gard_grid_t g;
    const gard_status_t st = gard_grid_init(
        &g, gard_spring_field_side(map->grid.width, shift),
        gard_spring_field_side(map->grid.height, shift), 8u, index, index_len, pool, pool_bytes,
        255u);
    if (st != GARD_OK) {
        return st;
    }
    f->grid = g;
    f->shift = shift;
    f->method = method;
    f->zone_mm = zone_mm;
    f->res_mm = res;
    f->inv_res = 1.0f / res;
    f->origin_mm[0] = map->origin_mm[0];
    f->origin_mm[1] = map->origin_mm[1];
    f->zone_cells = cells < 1.0f ? 1 : (int32_t)cells;
    f->valid = 0;
    return GARD_OK;
}

/* The map sampled at field-cell centres, one window row. For shift 0 the row
 * is copied a 32-bit tile word at a time. */
static void sample_row(const gard_map_t *map, uint32_t shift, int32_t fx0, int32_t fy,
                       int32_t w, uint8_t *row)
{
    const gard_grid_t *g = &map->grid;
    const int32_t half = (int32_t)(1u << shift) / 2;
    const int32_t my = fy * (int32_t)(1u << shift) + half;
    if (shift != 0u || my < 0 || my >= (int32_t)g->height) {
        for (int32_t i = 0; i < w; i++) {
            const int32_t mx = (fx0 + i) * (int32_t)(1u << shift) + half;
            row[i] = (my < 0 || mx < 0) ? 0u : gard_grid_get(g, mx, my, 0u);
        }
        return;
    }
    int32_t i = 0;
    while (i < w) {
        const int32_t x = fx0 + i;
        if (x < 0 || x >= (int32_t)g->width) {
            row[i++] = 0u;
            continue;
        }
        const uint16_t e =
            g->index[(uint32_t)(my >> GARD_TILE_SHIFT) * g->tiles_x + (uint32_t)(x >> GARD_TILE_SHIFT)];
        int32_t run = GARD_TILE - (x & (GARD_TILE - 1));
        if (run > w - i) {
            run = w - i;
        }
        if (run > (int32_t)g->width - x) {
            run = (int32_t)g->width - x;
        }
        if (e >= GARD_GRID_UNIFORM) {
            memset(row + i, e & 1u, (size_t)run);
        } else {
            const uint32_t *rows = (const uint32_t *)(const void *)(g->pool + (size_t)e * g->tile_bytes);
            const uint32_t word = rows[my & (GARD_TILE - 1)] >> (x & (GARD_TILE - 1));
            for (int32_t k = 0; k < run; k++) {
                row[i + k] = (uint8_t)((word >> k) & 1u);
            }
        }
        i += run;
    }
}

/* Horizontal distance (cells) of each window cell to a permitted cell of its
 * row, capped at cap + 1. Two sweeps per row. */
static void row_distance(const uint8_t *mask, uint16_t *g, int32_t w, int32_t cap)
{
    const int32_t far = cap + 1;
    for (int32_t y = 0; y < w; y++) {
        const uint8_t *m = mask + (size_t)y * (size_t)w;
        uint16_t *gr = g + (size_t)y * (size_t)w;
        int32_t d = far;
        for (int32_t x = 0; x < w; x++) {
            d = m[x] ? 0 : (d < far ? d + 1 : far);
            gr[x] = (uint16_t)d;
        }
        d = far;
        for (int32_t x = w; x-- > 0;) {
            d = m[x] ? 0 : (d < far ? d + 1 : far);
            if (d < gr[x]) {
                gr[x] = (uint16_t)d;
            }
        }
    }
}

/* Squared Euclidean distance to the nearest permitted cell, capped at
 * (cap + 1)^2, for the sub-window [ox, ox + n) x [oy, oy + n); needs cap
 * rows above and below in g. Searching dy outward stops once dy^2 alone
 * beats the best, so cells near a boundary are cheap. */
static void column_distance(const uint16_t *g, int32_t w, int32_t ox, int32_t oy, int32_t n,
                            int32_t cap, int32_t *d2)
{
    const int32_t far2 = (cap + 1) * (cap + 1);
    for (int32_t y = 0; y < n; y++) {
        for (int32_t x = 0; x < n; x++) {
            const uint16_t *col = g + (size_t)(oy + y) * (size_t)w + (size_t)(ox + x);
            int32_t best = (int32_t)col[0] * (int32_t)col[0];
            best = best < far2 ? best : far2;
            for (int32_t dy = 1; dy <= cap && dy * dy < best; dy++) {
                const int32_t a = (int32_t)col[(ptrdiff_t)dy * w];
                const int32_t b = (int32_t)col[-(ptrdiff_t)dy * w];
                const int32_t m = a < b ? a : b;
                const int32_t c = dy * dy + m * m;
                best = c < best ? c : best;
            }
            d2[y * n + x] = best;
        }
    }
}

static uint8_t quantise(float frac)
{
    return (uint8_t)(gard_clampf(frac, 0.0f, 1.0f) * 255.0f + 0.5f);
}

/* Values of tile (tx, ty) into s->out (1024 cells, row-major). */
static void build_tile(const gard_spring_field_t *f, const gard_map_t *map, uint32_t tx,
                       uint32_t ty, const scratch_t *s)
{
    const int32_t mg = margin(f);
    const int32_t w = GARD_TILE + 2 * mg;
    const int32_t wx0 = (int32_t)(tx << GARD_TILE_SHIFT) - mg;
    const int32_t wy0 = (int32_t)(ty << GARD_TILE_SHIFT) - mg;
    for (int32_t y = 0; y < w; y++) {
        sample_row(map, f->shift, wx0, wy0 + y, w, s->mask + (size_t)y * (size_t)w);
    }
    if (f->method == (uint32_t)GARD_SPRING_DISTANCE) {
        const int32_t cap = f->zone_cells;
        row_distance(s->mask, s->g, w, cap);
        column_distance(s->g, w, mg, mg, GARD_TILE, cap, s->d2);
        const float inv = 1.0f / (float)f->zone_cells;
        for (int32_t i = 0; i < GARD_TILE * GARD_TILE; i++) {
            s->out[i] = quantise(sqrtf((float)s->d2[i]) * inv);
        }
        return;
    }
    /* Paper: expanded map E = (distance <= rk), then 1 - (E conv disc) / |disc|. */
    const int32_t rk = kernel_radius(f);
    const int32_t n = GARD_TILE + 2 * rk;
    row_distance(s->mask, s->g, w, rk);
    column_distance(s->g, w, rk, rk, n, rk, s->d2);
    for (int32_t i = 0; i < n * n; i++) {
        s->e[i] = s->d2[i] <= rk * rk ? 1u : 0u;
    }
    for (int32_t y = 0; y < n; y++) {
        uint16_t *pr = s->pre + (size_t)y * (size_t)(n + 1);
        pr[0] = 0;
        for (int32_t x = 0; x < n; x++) {
            pr[x + 1] = (uint16_t)(pr[x] + s->e[y * n + x]);
        }
    }
    int32_t area = 0;
    for (int32_t dy = -rk; dy <= rk; dy++) {
        const int32_t h = (int32_t)floorf(sqrtf((float)(rk * rk - dy * dy)));
        area += 2 * h + 1;
    }
    const float inv_area = 1.0f / (float)area;
    for (int32_t y = 0; y < GARD_TILE; y++) {
        for (int32_t x = 0; x < GARD_TILE; x++) {
            int32_t count = 0;
            for (int32_t dy = -rk; dy <= rk; dy++) {
                const int32_t h = (int32_t)floorf(sqrtf((float)(rk * rk - dy * dy)));
                const uint16_t *pr = s->pre + (size_t)(y + rk + dy) * (size_t)(n + 1);
                count += (int32_t)pr[x + rk + h + 1] - (int32_t)pr[x + rk - h];
            }
            s->out[y * GARD_TILE + x] = quantise(1.0f - (float)count * inv_area);
        }
    }
}

/* Tile of known uniform value without computing it, or -1. */
static int32_t tile_shortcut(const gard_spring_field_t *f, const gard_map_t *map, uint32_t tx,
                             uint32_t ty)
{
    const int32_t mg = margin(f);
    const int32_t k = (int32_t)(1u << f->shift);
    const int32_t x0 = (int32_t)(tx << GARD_TILE_SHIFT);
    const int32_t y0 = (int32_t)(ty << GARD_TILE_SHIFT);
    uint8_t v;
    /* Everything within reach prohibited: full extension. */
    if (gard_grid_region_uniform(&map->grid, (x0 - mg) * k, (y0 - mg) * k,
                                 (x0 + GARD_TILE + mg) * k, (y0 + GARD_TILE + mg) * k, 0u, &v) &&
        v == 0u) {
        return 255;
    }
    /* The tile itself all permitted: no extension (both methods give 0 on
     * the permitted area, the paper's after its expansion step). */
    if (gard_grid_region_uniform(&map->grid, x0 * k, y0 * k, (x0 + GARD_TILE) * k,
                                 (y0 + GARD_TILE) * k, 0u, &v) &&
        v == 1u) {
        return 0;
    }
    return -1;
}

static gard_status_t rebuild_tiles(gard_spring_field_t *f, const gard_map_t *map, uint32_t tx0,
                                   uint32_t ty0, uint32_t tx1, uint32_t ty1, const scratch_t *s)
{
    for (uint32_t ty = ty0; ty < ty1; ty++) {
        for (uint32_t tx = tx0; tx < tx1; tx++) {
            const int32_t u = tile_shortcut(f, map, tx, ty);
            if (u >= 0) {
                memset(s->out, u, 1024u);
            } else {
                build_tile(f, map, tx, ty, s);
            }
            if (gard_grid_write_tile8(&f->grid, tx, ty, s->out) != GARD_OK) {
                f->valid = 0;
                return GARD_ENOMEM;
            }
        }
    }
    return GARD_OK;
}

static gard_status_t check_pair(const gard_spring_field_t *f, const gard_map_t *map)
{
    if (f == NULL || map == NULL || f->grid.index == NULL) {
        return GARD_EINVAL;
    }
    if (f->grid.width != gard_spring_field_side(map->grid.width, f->shift) ||
        f->grid.height != gard_spring_field_side(map->grid.height, f->shift)) {
        return GARD_EINVAL;
    }
    return GARD_OK;
}

gard_status_t gard_spring_build(gard_spring_field_t *f, const gard_map_t *map, void *scratch,
                                size_t scratch_bytes)
{
    gard_status_t st = check_pair(f, map);
    if (st != GARD_OK) {
        return st;
    }
    scratch_t s;
    if (!scratch_split(f, scratch, scratch_bytes, &s)) {
        return GARD_ENOMEM;
    }
    (void)gard_grid_clear(&f->grid, 255u);
    st = rebuild_tiles(f, map, 0u, 0u, f->grid.tiles_x, f->grid.tiles_y, &s);
    f->valid = st == GARD_OK ? 1 : 0;
    return st;
}

gard_status_t gard_spring_update(gard_spring_field_t *f, const gard_map_t *map,
                                 const gard_rect_t *touched, void *scratch,
                                 size_t scratch_bytes)
{
    gard_status_t st = check_pair(f, map);
    if (st != GARD_OK || touched == NULL) {
        return GARD_EINVAL;
    }
    if (!f->valid) {
        return GARD_ESTATE;
    }
    if (touched->x1 <= touched->x0 || touched->y1 <= touched->y0) {
        return GARD_OK;
    }
    scratch_t s;
    if (!scratch_split(f, scratch, scratch_bytes, &s)) {
        return GARD_ENOMEM;
    }
    const int32_t mg = margin(f);
    const int32_t k = (int32_t)(1u << f->shift);
    int32_t fx0 = touched->x0 / k - mg - 1;
    int32_t fy0 = touched->y0 / k - mg - 1;
    int32_t fx1 = touched->x1 / k + mg + 2;
    int32_t fy1 = touched->y1 / k + mg + 2;
    fx0 = fx0 < 0 ? 0 : fx0;
    fy0 = fy0 < 0 ? 0 : fy0;
    fx1 = fx1 > (int32_t)f->grid.width ? (int32_t)f->grid.width : fx1;
    fy1 = fy1 > (int32_t)f->grid.height ? (int32_t)f->grid.height : fy1;
    if (fx1 <= fx0 || fy1 <= fy0) {
        return GARD_OK;
    }
    return rebuild_tiles(f, map, (uint32_t)fx0 >> GARD_TILE_SHIFT,
                         (uint32_t)fy0 >> GARD_TILE_SHIFT,
                         ((uint32_t)(fx1 - 1) >> GARD_TILE_SHIFT) + 1u,
                         ((uint32_t)(fy1 - 1) >> GARD_TILE_SHIFT) + 1u, &s);
}

void gard_spring_sample(const gard_spring_field_t *f, const float p_mm[2], float *frac,
                        float grad_per_mm[2])
{
    /* Field values live at cell centres; u, v are continuous centre coords. */
    const float u = gard_clampf((p_mm[0] - f->origin_mm[0]) * f->inv_res - 0.5f, -1.0e6f, 1.0e6f);
    const float v = gard_clampf((p_mm[1] - f->origin_mm[1]) * f->inv_res - 0.5f, -1.0e6f, 1.0e6f);
    const int32_t i = gard_floor_i32(u);
    const int32_t j = gard_floor_i32(v);
    const float a = u - (float)i;
    const float b = v - (float)j;
    const float s = 1.0f / 255.0f;
    const float v00 = (float)gard_grid_get(&f->grid, i, j, 255u) * s;
    const float v10 = (float)gard_grid_get(&f->grid, i + 1, j, 255u) * s;
    const float v01 = (float)gard_grid_get(&f->grid, i, j + 1, 255u) * s;
    const float v11 = (float)gard_grid_get(&f->grid, i + 1, j + 1, 255u) * s;
    const float top = v00 + a * (v10 - v00);
    const float bot = v01 + a * (v11 - v01);
    *frac = top + b * (bot - top);
    grad_per_mm[0] = ((1.0f - b) * (v10 - v00) + b * (v11 - v01)) * f->inv_res;
    grad_per_mm[1] = ((1.0f - a) * (v01 - v00) + a * (v11 - v10)) * f->inv_res;
}

gard_view_t gard_view_of_spring(const gard_spring_field_t *f)
{
    const gard_view_t v = {&f->grid, (uint8_t)f->shift, 0u, 255u, 255u};
    return v;
}

gard_status_t gard_impedance_params_check(const gard_impedance_params_t *p)
{
    if (p == NULL || !gard_finite(p->k_n_per_mm) || !gard_finite(p->c_n_s_per_mm)) {
        return GARD_EINVAL;
    }
    if (!(p->k_n_per_mm >= 0.0f && p->k_n_per_mm <= 100.0f) ||
        !(p->c_n_s_per_mm >= 0.0f && p->c_n_s_per_mm <= 10.0f)) {
        return GARD_ERANGE;
    }
    return GARD_OK;
}

gard_status_t gard_impedance_step(const gard_impedance_params_t *p,
                                  const gard_spring_field_t *f, const float p_mm[2],
                                  const float v_last_mm_s[2], const float f_in_n[2],
                                  float f_out_n[2], float spring_n[2], uint32_t *flags)
{
    if (f == NULL || p_mm == NULL || v_last_mm_s == NULL || f_in_n == NULL || f_out_n == NULL ||
        spring_n == NULL || flags == NULL) {
        return GARD_EINVAL;
    }
    gard_status_t st = gard_impedance_params_check(p);
    if (st != GARD_OK) {
        return st;
    }
    if (!f->valid) {
        return GARD_ESTATE;
    }
    for (int i = 0; i < 2; i++) {
        if (!gard_finite(p_mm[i]) || !gard_finite(v_last_mm_s[i]) || !gard_finite(f_in_n[i])) {
            return GARD_EINVAL;
        }
    }
    float frac;
    float grad[2];
    gard_spring_sample(f, p_mm, &frac, grad);
    float sx = 0.0f;
    float sy = 0.0f;
    const float gn = gard_norm2(grad[0], grad[1]);
    if (frac > 0.0f) {
        *flags |= GARD_FLAG_IN_ZONE;
    }
    if (frac > 0.0f && gn > 0.0f && gard_finite(gn)) {
        const float dx = -grad[0] / gn;
        const float dy = -grad[1] / gn;
        const float spring = p->k_n_per_mm * f->zone_mm * frac;
        const float damper = -p->c_n_s_per_mm * (v_last_mm_s[0] * dx + v_last_mm_s[1] * dy);
        sx = (spring + damper) * dx;
        sy = (spring + damper) * dy;
    }
    spring_n[0] = sx;
    spring_n[1] = sy;
    f_out_n[0] = f_in_n[0] + sx;
    f_out_n[1] = f_in_n[1] + sy;
    return GARD_OK;
}
