/* gard_spring.c — Spring Force Map and Impedance Controller; see gard_spring.h. */
#include "gard/gard_spring.h"

#include <math.h>
#include <string.h>

#include "gard/gard_num.h"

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

/* Scratch for a run of k tiles along x, all in one caller buffer: the map
 * window (w = 32k + 2M columns, h = 32 + 2M rows), its squared horizontal
 * distances, one row of column minima, the run's output rows and, for the
 * paper's method, the expanded map with its row prefix sums. */
typedef struct {
    int32_t *best;  /* w */
    uint16_t *g2;   /* w * h: squared horizontal distance, capped */
    uint16_t *pre;  /* (w + 1) * h: row prefix sums of e (paper) */
    uint8_t *mask;  /* w * h: the map sampled at field-cell centres */
    uint8_t *vn;    /* w * h: rows to the nearest row with a finite g2, capped */
    uint8_t *e;     /* w * h: expanded map (paper) */
    uint8_t *out;   /* 32j rows of 32k: the run's field values */
    int32_t k;      /* tiles per run along x that fit */
    int32_t j;      /* tile rows per run that fit */
} scratch_t;

/* A run is k x j tiles; taller runs share each map row among more output
 * rows (the window has 2M rows of margin whatever j is). */
static size_t scratch_for(const gard_spring_field_t *f, size_t k, size_t j)
{
    const size_t m = (size_t)margin(f);
    const size_t w = GARD_TILE * k + 2u * m;
    const size_t h = GARD_TILE * j + 2u * m;
    size_t n = 4u * w + 2u * w * h + 2u * w * h + (size_t)GARD_TILE * GARD_TILE * k * j;
    if (f->method == (uint32_t)GARD_SPRING_PAPER_CONV) {
        n += 2u * (w + 1u) * h + w * h;
    }
    return n;
}

size_t gard_spring_scratch_bytes(const gard_spring_field_t *f)
{
    return f == NULL ? 0u : scratch_for(f, 1u, 1u);
}

size_t gard_spring_scratch_bytes_run(const gard_spring_field_t *f, uint32_t tiles)
{
    return f == NULL || tiles == 0u ? 0u : scratch_for(f, tiles, 4u);
}

static int scratch_split(const gard_spring_field_t *f, void *mem, size_t bytes, scratch_t *s)
{
    if (mem == NULL || ((uintptr_t)mem & 3u) != 0u || bytes < scratch_for(f, 1u, 1u)) {
        return 0;
    }
    size_t k = 1u;
    while (k < f->grid.tiles_x && scratch_for(f, k + 1u, 1u) <= bytes) {
        k++;
    }
    size_t j = 1u;
    while (j < 4u && j < f->grid.tiles_y && scratch_for(f, k, j + 1u) <= bytes) {
        j++;
    }
    const size_t m = (size_t)margin(f);
    const size_t w = GARD_TILE * k + 2u * m;
    const size_t h = GARD_TILE * j + 2u * m;
    uint8_t *p = (uint8_t *)mem;
    s->best = (int32_t *)(void *)p;
    p += 4u * w;
    s->g2 = (uint16_t *)(void *)p;
    p += 2u * w * h;
    if (f->method == (uint32_t)GARD_SPRING_PAPER_CONV) {
        s->pre = (uint16_t *)(void *)p;
        p += 2u * (w + 1u) * h;
        s->e = p;
        p += w * h;
    } else {
        s->pre = NULL;
        s->e = NULL;
    }
    s->mask = p;
    p += w * h;
    s->vn = p;
    p += w * h;
    s->out = p;
    s->k = (int32_t)k;
    s->j = (int32_t)j;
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
    f->map = map;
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
            memset(row + i, (int)(e & 1u), (size_t)run);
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

/* Squared horizontal distance (cells) of each window cell to a permitted
 * cell of its row, capped at (cap + 1)^2. Rows are cut into runs with memchr
 * (permitted runs are 0, a prohibited run between permitted cells at p and q
 * is min(x - p, q - x, cap + 1)^2), so each inner loop is branch-free and
 * uniform stretches cost little. */
static void row_distance2(const uint8_t *mask, uint16_t *g2, int32_t w, int32_t h, int32_t cap)
{
    const int32_t far = cap + 1;
    const int32_t far_pos = INT32_MAX / 4; /* "no permitted cell on this side" */
    for (int32_t y = 0; y < h; y++) {
        const uint8_t *m = mask + (size_t)y * (size_t)w;
        uint16_t *gr = g2 + (size_t)y * (size_t)w;
        int32_t x = 0;
        int32_t left = -far_pos; /* last permitted cell before x */
        while (x < w) {
            if (m[x]) {
                const uint8_t *z = memchr(m + x, 0, (size_t)(w - x));
                const int32_t e = z == NULL ? w : (int32_t)(z - m);
                memset(gr + x, 0, sizeof(uint16_t) * (size_t)(e - x));
                left = e - 1;
                x = e;
                continue;
            }
            const uint8_t *o = memchr(m + x, 1, (size_t)(w - x));
            const int32_t e = o == NULL ? w : (int32_t)(o - m);
            const int32_t right = o == NULL ? far_pos : e;
            for (int32_t i = x; i < e; i++) {
                int32_t d = i - left;
                const int32_t dr = right - i;
                d = dr < d ? dr : d;
                d = d < far ? d : far;
                gr[i] = (uint16_t)(d * d);
            }
            x = e;
        }
    }
}

/* For each window cell, the vertical distance (rows, capped at cap + 1) to
 * the nearest row of its column with a finite horizontal distance. Cells
 * with vn > cap are beyond the zone whatever the column search finds. Two
 * sweeps over rows, each a contiguous loop over x. */
static void vertical_near(const uint16_t *g2, uint8_t *vn, int32_t w, int32_t h, int32_t cap)
{
    const int32_t far2 = (cap + 1) * (cap + 1);
    const uint8_t far = (uint8_t)(cap + 1);
    for (int32_t y = 0; y < h; y++) {
        const uint16_t *g = g2 + (size_t)y * (size_t)w;
        uint8_t *v = vn + (size_t)y * (size_t)w;
        const uint8_t *above = y > 0 ? v - w : NULL;
        for (int32_t x = 0; x < w; x++) {
            const uint8_t up = above != NULL ? (uint8_t)(above[x] < far ? above[x] + 1 : far) : far;
            v[x] = (int32_t)g[x] < far2 ? 0u : up;
        }
    }
    for (int32_t y = h - 1; y-- > 0;) {
        uint8_t *v = vn + (size_t)y * (size_t)w;
        const uint8_t *below = v + w;
        for (int32_t x = 0; x < w; x++) {
            const uint8_t dn = (uint8_t)(below[x] < far ? below[x] + 1 : far);
            v[x] = dn < v[x] ? dn : v[x];
        }
    }
}

/* Squared Euclidean distance to the nearest permitted cell within cap rows,
 * for n cells of window row y from column x0: best[i] = min over |dy| <= cap
 * of dy^2 + g2[y + dy][x0 + i]. Works in 32-cell segments, each stopping once
 * dy^2 exceeds the best of every cell that can still improve (cells whose
 * column has nothing finite within cap rows cannot). The inner loops are
 * branch-free over contiguous cells (they vectorise). */
static void column_min(const uint16_t *g2, const uint8_t *vn, int32_t w, int32_t y, int32_t x0,
                       int32_t n, int32_t cap, int32_t *best)
{
    for (int32_t s0 = 0; s0 < n; s0 += GARD_TILE) {
        const int32_t sn = n - s0 < GARD_TILE ? n - s0 : GARD_TILE;
        const size_t at = (size_t)y * (size_t)w + (size_t)(x0 + s0);
        const uint16_t *c = g2 + at;
        const uint8_t *v = vn + at;
        int32_t *b = best + s0;
        int32_t worst = 0;
        for (int32_t i = 0; i < sn; i++) {
            b[i] = (int32_t)c[i];
            const int32_t live = v[i] <= cap ? b[i] : 0;
            worst = live > worst ? live : worst;
        }
        for (int32_t dy = 1; dy <= cap && dy * dy < worst; dy++) {
            const uint16_t *pa = c + (ptrdiff_t)dy * w;
            const uint16_t *pb = c - (ptrdiff_t)dy * w;
            const int32_t dy2 = dy * dy;
            worst = 0;
            for (int32_t i = 0; i < sn; i++) {
                const int32_t m = (int32_t)(pa[i] < pb[i] ? pa[i] : pb[i]) + dy2;
                b[i] = m < b[i] ? m : b[i];
                const int32_t live = v[i] <= cap ? b[i] : 0;
                worst = live > worst ? live : worst;
            }
        }
    }
}

/*
 * Ridges: where the zones of two walls meet inside a thin prohibited region
 * (a wall thinner than two zones, an acute notch), the nearest permitted cell
 * jumps from one side to the other, and with it the spring's direction: a
 * handle pushed over the ridge was pulled through the wall (206 crossings in
 * 18 runs of a maze with 5 mm walls and a 12 mm zone). A field cell higher
 * than both cells RIDGE_REACH away along x or along y is on a ridge; it and
 * its 8 neighbours get the outer edge's value (255): the ridge is a wall of
 * the soft zone, three cells thick, like its outer edge (gard_view_of_spring)
 * — one cell thick, a handle within a cell of the zone crossed it. On a slope the values never exceed both
 * (the distance is monotone along a line away from one wall, quantised or
 * not); a plain 90-degree corner of prohibited space has no ridge. Ridges
 * lower than RIDGE_MIN_CELLS stay (no ridge is nearer the permitted set). The
 * cells two away are in the window (its margin is the zone) but their values
 * are exact only below the zone less RIDGE_REACH + 1: a ridge whose sides are
 * higher is not marked (a wall almost two zones thick), whatever the run.
 */
#define RIDGE_REACH 2
#define RIDGE_MIN_CELLS 1.0f

static uint8_t quantise(float frac)
{
    return (uint8_t)(gard_clampf(frac, 0.0f, 1.0f) * 255.0f + 0.5f);
}

/* Field values of k x j tiles (from tile tx0, ty) into s->out. */
static void build_run(const gard_spring_field_t *f, const gard_map_t *map, uint32_t tx0,
                      int32_t k, uint32_t ty, int32_t j, const scratch_t *s)
{
    const int32_t mg = margin(f);
    const int32_t w = GARD_TILE * k + 2 * mg;
    const int32_t h = GARD_TILE * j + 2 * mg;
    const int32_t oh = GARD_TILE * j;
    const int32_t ow = GARD_TILE * k;
    const int32_t wx0 = (int32_t)(tx0 << GARD_TILE_SHIFT) - mg;
    const int32_t wy0 = (int32_t)(ty << GARD_TILE_SHIFT) - mg;
    for (int32_t y = 0; y < h; y++) {
        sample_row(map, f->shift, wx0, wy0 + y, w, s->mask + (size_t)y * (size_t)w);
    }
    row_distance2(s->mask, s->g2, w, h, mg);
    vertical_near(s->g2, s->vn, w, h, mg);
    if (f->method == (uint32_t)GARD_SPRING_DISTANCE) {
        const float inv = 1.0f / (float)f->zone_cells;
        /* The values over the run and RIDGE_REACH + 1 cells around it, into
         * the map window's buffer (free once row_distance2 has read it). */
        const int32_t ext = mg >= RIDGE_REACH + 1 ? RIDGE_REACH + 1 : 0;
        const int32_t ew = ow + 2 * ext;
        const int32_t eh = oh + 2 * ext;
        uint8_t *q = s->mask;
        for (int32_t r = 0; r < eh; r++) {
            /* rows around the run look no farther than the window holds:
             * their values are exact below mg - ext (see `exact`) */
            const int32_t cap = r >= ext && r < ext + oh ? f->zone_cells : f->zone_cells - ext;
            column_min(s->g2, s->vn, w, mg - ext + r, mg - ext, ew, cap, s->best);
            for (int32_t i = 0; i < ew; i++) {
                q[(size_t)r * (size_t)ew + (size_t)i] = quantise(sqrtf((float)s->best[i]) * inv);
            }
        }
        if (ext == 0) {
            for (int32_t r = 0; r < oh; r++) {
                memcpy(s->out + (size_t)r * (size_t)ow, q + (size_t)r * (size_t)ew, (size_t)ow);
            }
            return;
        }
        /* ridge cells over the run and one cell around it, into vn (free
         * now that the distances are taken) */
        const uint8_t ridge_min = quantise(RIDGE_MIN_CELLS * inv);
        /* below this a value around the run is exact (its nearest permitted
         * cell lies in the window), so the ridges do not depend on how the
         * field is cut into runs: staged and whole builds agree */
        const uint8_t exact = quantise((float)(mg - RIDGE_REACH - 1) * inv);
        const ptrdiff_t dx = RIDGE_REACH, dy = (ptrdiff_t)RIDGE_REACH * ew;
        const int32_t rw = ow + 2, rh = oh + 2;
        uint8_t *ridge = s->vn;
        for (int32_t r = 0; r < rh; r++) {
            const uint8_t *c = q + (size_t)(r + ext - 1) * (size_t)ew + (size_t)(ext - 1);
            uint8_t *rr = ridge + (size_t)r * (size_t)rw;
            for (int32_t i = 0; i < rw; i++) {
                const uint8_t v = c[i];
                rr[i] = (uint8_t)(v >= ridge_min && v < 255u &&
                                  ((v > c[i - dx] && v > c[i + dx] && c[i - dx] < exact &&
                                    c[i + dx] < exact) ||
                                   (v > c[i - dy] && v > c[i + dy] && c[i - dy] < exact &&
                                    c[i + dy] < exact)));
            }
        }
        /* a ridge three cells thick: a handle held within a cell of the
         * zone (the guard's promise) cannot cross it */
        for (int32_t r = 0; r < oh; r++) {
            uint8_t *o = s->out + (size_t)r * (size_t)ow;
            const uint8_t *c = q + (size_t)(r + ext) * (size_t)ew + (size_t)ext;
            const uint8_t *r0 = ridge + (size_t)r * (size_t)rw;
            const uint8_t *r1 = r0 + rw, *r2 = r1 + rw;
            for (int32_t i = 0; i < ow; i++) {
                const int near = r0[i] | r0[i + 1] | r0[i + 2] | r1[i] | r1[i + 1] | r1[i + 2] |
                                 r2[i] | r2[i + 1] | r2[i + 2];
                o[i] = near && c[i] != 0u ? 255u : c[i];
            }
        }
        return;
    }
    /* Paper: expanded map E = (distance <= rk) over the run +- rk, then
     * 1 - (E conv disc) / |disc| from row prefix sums of E. */
    if (s->pre == NULL) {
        return; /* scratch was split for the other method: not reachable */
    }
    const int32_t rk = kernel_radius(f);
    const int32_t ew = ow + 2 * rk;
    const int32_t eh = oh + 2 * rk;
    for (int32_t r = 0; r < eh; r++) {
        column_min(s->g2, s->vn, w, mg - rk + r, mg - rk, ew, rk, s->best);
        uint16_t *pr = s->pre + (size_t)r * (size_t)(ew + 1);
        pr[0] = 0;
        for (int32_t i = 0; i < ew; i++) {
            pr[i + 1] = (uint16_t)(pr[i] + (s->best[i] <= rk * rk ? 1u : 0u));
        }
    }
    int32_t area = 0;
    int32_t half[MAX_ZONE_CELLS + 1];
    for (int32_t dy = 0; dy <= rk; dy++) {
        half[dy] = (int32_t)floorf(sqrtf((float)(rk * rk - dy * dy)));
        area += (dy == 0 ? 1 : 2) * (2 * half[dy] + 1);
    }
    const float inv_area = 1.0f / (float)area;
    for (int32_t r = 0; r < oh; r++) {
        uint8_t *o = s->out + (size_t)r * (size_t)ow;
        for (int32_t i = 0; i < ow; i++) {
            int32_t count = 0;
            for (int32_t dy = -rk; dy <= rk; dy++) {
                const int32_t hw = half[dy < 0 ? -dy : dy];
                const uint16_t *pr = s->pre + (size_t)(r + rk + dy) * (size_t)(ew + 1);
                count += (int32_t)pr[i + rk + hw + 1] - (int32_t)pr[i + rk - hw];
            }
            o[i] = quantise(1.0f - (float)count * inv_area);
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

static gard_status_t write_run(gard_spring_field_t *f, uint32_t tx0, int32_t k, uint32_t ty0,
                               int32_t j, const uint8_t *out)
{
    const size_t stride = (size_t)(GARD_TILE * k);
    for (int32_t r = 0; r < j; r++) {
        for (int32_t i = 0; i < k; i++) {
            const uint8_t *t = out + (size_t)(r * GARD_TILE) * stride + (size_t)(GARD_TILE * i);
            if (gard_grid_write_tile8(&f->grid, tx0 + (uint32_t)i, ty0 + (uint32_t)r, t, stride) !=
                GARD_OK) {
                f->valid = 0;
                return GARD_ENOMEM;
            }
        }
    }
    return GARD_OK;
}

/* Recompute tiles [tx0, tx1) x [ty0, ty1) in bands of s->j tile rows: a
 * column of the band whose tiles are all uniform is written directly, the
 * others in runs of up to s->k columns that share one map window. */
static gard_status_t rebuild_tiles(gard_spring_field_t *f, const gard_map_t *map, uint32_t tx0,
                                   uint32_t ty0, uint32_t tx1, uint32_t ty1, const scratch_t *s)
{
    for (uint32_t ty = ty0; ty < ty1; ty += (uint32_t)s->j) {
        const int32_t jj = (int32_t)(ty1 - ty) < s->j ? (int32_t)(ty1 - ty) : s->j;
        uint32_t run0 = tx0;
        int32_t run = 0;
        for (uint32_t tx = tx0; tx <= tx1; tx++) {
            int needs = 0;
            for (int32_t r = 0; tx < tx1 && r < jj && !needs; r++) {
                needs = tile_shortcut(f, map, tx, ty + (uint32_t)r) < 0;
            }
            if (needs) {
                if (run == 0) {
                    run0 = tx;
                }
                run++;
                if (run < s->k) {
                    continue;
                }
            }
            if (run > 0) {
                build_run(f, map, run0, run, ty, jj, s);
                if (write_run(f, run0, run, ty, jj, s->out) != GARD_OK) {
                    return GARD_ENOMEM;
                }
                run = 0;
            }
            for (int32_t r = 0; tx < tx1 && !needs && r < jj; r++) {
                const int32_t u = tile_shortcut(f, map, tx, ty + (uint32_t)r);
                (void)gard_grid_fill_tile(&f->grid, tx, ty + (uint32_t)r, (uint32_t)u);
            }
        }
    }
    return GARD_OK;
}

static gard_status_t check_pair(const gard_spring_field_t *f, const gard_map_t *map)
{
    if (f == NULL || map == NULL || f->grid.index == NULL || f->map != map) {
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

/* Field tiles [t0, t1) whose values depend on the touched map rectangle;
 * 0 when nothing does. */
static int touched_tiles(const gard_spring_field_t *f, const gard_rect_t *touched, uint32_t t0[2],
                         uint32_t t1[2])
{
    if (touched->x1 <= touched->x0 || touched->y1 <= touched->y0) {
        return 0;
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
        return 0;
    }
    t0[0] = (uint32_t)fx0 >> GARD_TILE_SHIFT;
    t0[1] = (uint32_t)fy0 >> GARD_TILE_SHIFT;
    t1[0] = ((uint32_t)(fx1 - 1) >> GARD_TILE_SHIFT) + 1u;
    t1[1] = ((uint32_t)(fy1 - 1) >> GARD_TILE_SHIFT) + 1u;
    return 1;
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
    uint32_t t0[2];
    uint32_t t1[2];
    if (!touched_tiles(f, touched, t0, t1)) {
        return GARD_OK;
    }
    scratch_t s;
    if (!scratch_split(f, scratch, scratch_bytes, &s)) {
        return GARD_ENOMEM;
    }
    return rebuild_tiles(f, map, t0[0], t0[1], t1[0], t1[1], &s);
}

/* ---- staged updates --------------------------------------------------------- */

gard_status_t gard_spring_job_add(gard_spring_job_t *job, const gard_spring_field_t *f,
                                  const gard_rect_t *touched)
{
    if (job == NULL || f == NULL || touched == NULL) {
        return GARD_EINVAL;
    }
    uint32_t t0[2];
    uint32_t t1[2];
    if (!touched_tiles(f, touched, t0, t1)) {
        return GARD_OK;
    }
    if (job->active) {
        /* The union's bounding box, restarted: a tile done before this edit
         * may depend on it. */
        t0[0] = job->t0[0] < t0[0] ? job->t0[0] : t0[0];
        t0[1] = job->t0[1] < t0[1] ? job->t0[1] : t0[1];
        t1[0] = job->t1[0] > t1[0] ? job->t1[0] : t1[0];
        t1[1] = job->t1[1] > t1[1] ? job->t1[1] : t1[1];
    }
    job->t0[0] = t0[0];
    job->t0[1] = t0[1];
    job->t1[0] = t1[0];
    job->t1[1] = t1[1];
    job->next[0] = t0[0];
    job->next[1] = t0[1];
    job->active = 1;
    job->full = 0;
    return GARD_OK;
}

gard_status_t gard_spring_job_rebuild(gard_spring_job_t *job, gard_spring_field_t *f)
{
    if (job == NULL || f == NULL || f->grid.index == NULL) {
        return GARD_EINVAL;
    }
    (void)gard_grid_clear(&f->grid, 255u);
    f->valid = 0;
    job->t0[0] = job->t0[1] = 0u;
    job->t1[0] = f->grid.tiles_x;
    job->t1[1] = f->grid.tiles_y;
    job->next[0] = job->next[1] = 0u;
    job->active = 1;
    job->full = 1;
    return GARD_OK;
}

int32_t gard_spring_job_step(gard_spring_job_t *job, gard_spring_field_t *f,
                             const gard_map_t *map, void *scratch, size_t scratch_bytes,
                             uint32_t max_tiles)
{
    if (job == NULL || max_tiles == 0u) {
        return GARD_EINVAL;
    }
    gard_status_t st = check_pair(f, map);
    if (st != GARD_OK) {
        return st;
    }
    if (!job->active) {
        return 0;
    }
    scratch_t s;
    if (!scratch_split(f, scratch, scratch_bytes, &s)) {
        return GARD_ENOMEM;
    }
    uint32_t budget = max_tiles;
    while (budget > 0u && job->next[1] < job->t1[1]) {
        const uint32_t ty = job->next[1];
        const uint32_t tx = job->next[0];
        uint32_t tx_end = job->t1[0] - tx > budget ? tx + budget : job->t1[0];
        /* one tile row at a time (runs share their window within it) */
        st = rebuild_tiles(f, map, tx, ty, tx_end, ty + 1u, &s);
        if (st != GARD_OK) {
            job->active = 0;
            return st;
        }
        budget -= tx_end - tx;
        if (tx_end >= job->t1[0]) {
            job->next[0] = job->t0[0];
            job->next[1] = ty + 1u;
        } else {
            job->next[0] = tx_end;
        }
    }
    if (job->next[1] >= job->t1[1]) {
        job->active = 0;
        if (job->full) {
            f->valid = 1;
        }
        return 0;
    }
    /* tiles left */
    return (int32_t)((job->t1[1] - job->next[1]) * (job->t1[0] - job->t0[0]) -
                     (job->next[0] - job->t0[0]));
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
