/* gard_ievc.c — Implicit Euler Velocity Control; see gard_ievc.h. */
#include "gard/gard_ievc.h"

#include <math.h>

#include "gard/gard_num.h"

/* Monotone in the angle of (x, y), in [0, 4), without atan2: the "diamond
 * angle". Exact ordering is all the search needs. */
const char *gard_flag_name(uint32_t bit)
{
#define NAME_(name, b) case (b): return #name;
    switch (bit) {
    GARD_FLAG_LIST(NAME_)
    default: return "?";
    }
#undef NAME_
}

static float pseudo_angle(float x, float y)
{
    const float s = fabsf(x) + fabsf(y);
    if (s == 0.0f) {
        return 0.0f;
    }
    const float p = y / s; /* [-1, 1] */
    if (x >= 0.0f) {
        return p >= 0.0f ? p : 4.0f + p;
    }
    return 2.0f - p;
}

/* Pseudo-angle in [0, 4) quantised to 16 bits: the sort and search key. */
static uint16_t pa_key(float x, float y)
{
    const float q = pseudo_angle(x, y) * 16383.75f + 0.5f;
    return (uint16_t)(q >= 65535.0f ? 65535.0f : q);
}

/* Unit direction of a ring offset. The cache stores only the offset (4 bytes
 * a point, so radii up to 32 cells fit an MCU); the length is recomputed,
 * identically on every platform (sqrtf is exact). */
static void unit_of(const gard_ring_point_t *p, float *ux, float *uy)
{
    const float fx = (float)p->dx;
    const float fy = (float)p->dy;
    const float inv = 1.0f / gard_norm2(fx, fy);
    *ux = fx * inv;
    *uy = fy * inv;
}

static float align(const gard_ring_point_t *p, float vx, float vy)
{
    float ux;
    float uy;
    unit_of(p, &ux, &uy);
    return vx * ux + vy * uy;
}

/* Algorithm 4's inCircle on integers: |dx^2 + dy^2 - R^2| < 2R. */
static int on_ring(int32_t dx, int32_t dy, int32_t r)
{
    const int32_t d = dx * dx + dy * dy - r * r;
    return (dx != 0 || dy != 0) && d < 2 * r && -d < 2 * r;
}

static uint32_t ring_count(int32_t r)
{
    uint32_t n = 0;
    for (int32_t dy = -r - 1; dy <= r + 1; dy++) {
        for (int32_t dx = -r - 1; dx <= r + 1; dx++) {
            n += on_ring(dx, dy, r) ? 1u : 0u;
        }
    }
    return n;
}

size_t gard_ring_cache_points(uint32_t r_min, uint32_t r_max)
{
    if (r_min < 1u || r_max < r_min || r_max > GARD_RING_MAX_RADIUS) {
        return 0u;
    }
    size_t n = 0;
    for (uint32_t r = r_min; r <= r_max; r++) {
        n += ring_count((int32_t)r);
    }
    return n;
}

static int point_before(const gard_ring_point_t *a, const gard_ring_point_t *b)
{
    if (a->pa != b->pa) {
        return a->pa < b->pa;
    }
    return a->dx != b->dx ? a->dx < b->dx : a->dy < b->dy;
}

/* Heap sort: in place, deterministic, no libc dependency. */
static void sift_down(gard_ring_point_t *p, size_t start, size_t n)
{
    size_t root = start;
    for (;;) {
        size_t child = 2u * root + 1u;
        if (child >= n) {
            return;
        }
        if (child + 1u < n && point_before(&p[child], &p[child + 1u])) {
            child++;
        }
        if (!point_before(&p[root], &p[child])) {
            return;
        }
        const gard_ring_point_t t = p[root];
        p[root] = p[child];
        p[child] = t;
        root = child;
    }
}

static void sort_ring(gard_ring_point_t *p, size_t n)
{
    for (size_t i = n / 2u; i-- > 0u;) {
        sift_down(p, i, n);
    }
    for (size_t end = n; end-- > 1u;) {
        const gard_ring_point_t t = p[0];
        p[0] = p[end];
        p[end] = t;
        sift_down(p, 0u, end);
    }
}

gard_status_t gard_ring_cache_init(gard_ring_cache_t *c, uint32_t r_min, uint32_t r_max,
                                   gard_ring_point_t *points, size_t capacity,
                                   uint32_t *start, size_t start_len)
{
    if (c == NULL || points == NULL || start == NULL) {
        return GARD_EINVAL;
    }
    const size_t need = gard_ring_cache_points(r_min, r_max);
    if (need == 0u) {
        return GARD_ERANGE;
    }
    if (capacity < need || start_len < (size_t)(r_max - r_min) + 2u) {
        return GARD_ENOMEM;
    }
    uint32_t k = 0;
    for (uint32_t r = r_min; r <= r_max; r++) {
        start[r - r_min] = k;
        const int32_t ri = (int32_t)r;
        const uint32_t first = k;
        for (int32_t dy = -ri - 1; dy <= ri + 1; dy++) {
            for (int32_t dx = -ri - 1; dx <= ri + 1; dx++) {
                if (!on_ring(dx, dy, ri)) {
                    continue;
                }
                gard_ring_point_t *pt = &points[k++];
                pt->dx = (int8_t)dx;
                pt->dy = (int8_t)dy;
                pt->pa = pa_key((float)dx, (float)dy);
            }
        }
        sort_ring(&points[first], k - first);
    }
    start[r_max - r_min + 1u] = k;
    c->points = points;
    c->start = start;
    c->r_min = (uint16_t)r_min;
    c->r_max = (uint16_t)r_max;
    return GARD_OK;
}

gard_view_t gard_view_of_map(const gard_map_t *m)
{
    const gard_view_t v = {&m->grid, 0u, 1u, 1u, 0u};
    return v;
}

gard_status_t gard_ievc_params_check(const gard_ievc_params_t *p)
{
    if (p == NULL || !gard_finite(p->lookahead_s) || !gard_finite(p->recovery_speed_mm_s) ||
        !gard_finite(p->brake_mm_s2) || !gard_finite(p->wall_decel_mm_s2) ||
        !gard_finite(p->lag_s)) {
        return GARD_EINVAL;
    }
    if (!(p->lookahead_s > 0.0f && p->lookahead_s <= 1.0f) ||
        !(p->recovery_speed_mm_s >= 0.0f && p->recovery_speed_mm_s <= 1000.0f) ||
        !(p->brake_mm_s2 >= 0.0f && p->brake_mm_s2 <= 1.0e5f) ||
        !(p->wall_decel_mm_s2 >= 0.0f && p->wall_decel_mm_s2 <= 1.0e5f) ||
        !(p->lag_s >= 0.0f && p->lag_s <= 0.1f) ||
        p->variant > (uint32_t)GARD_IEVC_PAPER ||
        p->centerline > (uint32_t)GARD_IEVC_CENTERLINE_PATH) {
        return GARD_ERANGE;
    }
    return GARD_OK;
}

/* First index of a ring (n points sorted by pa) with pa >= key, modulo n. */
static uint32_t ring_lower_bound(const gard_ring_point_t *p, uint32_t n, uint16_t key)
{
    uint32_t lo = 0;
    uint32_t hi = n;
    while (lo < hi) {
        const uint32_t mid = (lo + hi) / 2u;
        if (p[mid].pa < key) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return lo == n ? 0u : lo;
}

/* The best-aligned permitted candidate with positive alignment, by walking
 * outward from V's direction; returns its index or -1, and in *steps how
 * many candidates were rejected before it (0: the point nearest V's
 * direction is permitted). */
static int32_t walk_forward(const gard_ring_point_t *p, uint32_t n, const gard_view_t *view,
                            int32_t cx, int32_t cy, float vx, float vy, uint32_t *steps_out)
{
    uint32_t right = ring_lower_bound(p, n, pa_key(vx, vy));
    uint32_t left = right == 0u ? n - 1u : right - 1u;
    float dr = align(&p[right], vx, vy);
    float dl = align(&p[left], vx, vy);
    for (uint32_t steps = 0; steps < n; steps++) {
        const int take_right = dr >= dl;
        const uint32_t i = take_right ? right : left;
        if ((take_right ? dr : dl) <= 0.0f) {
            return -1;
        }
        if (gard_view_permitted(view, cx + p[i].dx, cy + p[i].dy)) {
            *steps_out = steps;
            return (int32_t)i;
        }
        if (take_right) {
            right = right + 1u == n ? 0u : right + 1u;
            dr = align(&p[right], vx, vy);
        } else {
            left = left == 0u ? n - 1u : left - 1u;
            dl = align(&p[left], vx, vy);
        }
    }
    return -1;
}

/* Longest run (per side) that still counts as crossing a trajectory band;
 * a longer one is an area, where there is no centre line to aim at. */
#define CENTERLINE_MAX_RUN 16u

/* Middle of the run of permitted ring points around index i (the arc where
 * the circle crosses a trajectory band): the circle meets the band's centre
 * line there. *band = 0 and i returned when the run is longer than
 * CENTERLINE_MAX_RUN on a side (an area), so the cost is bounded by
 * 2 * CENTERLINE_MAX_RUN lookups. */
static uint32_t run_middle(const gard_ring_point_t *p, uint32_t n, const gard_view_t *view,
                           int32_t cx, int32_t cy, uint32_t i, int *band, int *open,
                           uint32_t *len)
{
    uint32_t side[2] = {0u, 0u};
    int long_side[2] = {0, 0};
    for (uint32_t s = 0; s < 2u; s++) {
        /* k walks away from i, wrapped by a compare: a modulo per lookup (an
         * integer division) cost more than the lookups themselves */
        uint32_t k = i;
        while (side[s] <= CENTERLINE_MAX_RUN && side[s] < n / 2u) {
            if (s == 0u) {
                k = k == 0u ? n - 1u : k - 1u;
            } else {
                k = k + 1u == n ? 0u : k + 1u;
            }
            if (!gard_view_permitted(view, cx + p[k].dx, cy + p[k].dy)) {
                break;
            }
            side[s]++;
        }
        /* A run longer than a band's, or one that never ends (every point up
         * to the opposite side is permitted), belongs to an area. */
        long_side[s] = side[s] > CENTERLINE_MAX_RUN || side[s] >= n / 2u;
    }
    *open = long_side[0] && long_side[1]; /* open space on both sides of V */
    *len = side[0] + side[1] + 1u;
    /* ... and a run over more than a quarter of the circle is no crossing:
     * the band is as wide as the circle, which sits inside it. */
    *band = !long_side[0] && !long_side[1] && 4u * (side[0] + side[1] + 1u) <= n;
    if (!*band) {
        return i;
    }
    /* The middle of [i - lo, i + hi]. */
    const int32_t off = ((int32_t)side[1] - (int32_t)side[0]) / 2;
    return (uint32_t)(((int32_t)i + (int32_t)n + off) % (int32_t)n);
}

/* The permitted point of p[i0..i1) best aligned with V, if better than
 * *best_dot (first one on ties): updates *best / *best_dot. */
static void scan_range(const gard_ring_point_t *p, uint32_t i0, uint32_t i1,
                       const gard_view_t *view, int32_t cx, int32_t cy, float vx, float vy,
                       int32_t *best, float *best_dot)
{
    for (uint32_t i = i0; i < i1; i++) {
        if (!gard_view_permitted(view, cx + p[i].dx, cy + p[i].dy)) {
            continue;
        }
        const float d = align(&p[i], vx, vy);
        if (d > *best_dot) {
            *best_dot = d;
            *best = (int32_t)i;
        }
    }
}

static int32_t scan_ring(const gard_ring_point_t *p, uint32_t n, const gard_view_t *view,
                         int32_t cx, int32_t cy, float vx, float vy)
{
    int32_t best = -1;
    float best_dot = -INFINITY;
    scan_range(p, 0u, n, view, cx, cy, vx, vy, &best, &best_dot);
    return best;
}

/* Unit direction from the continuous cell position (fx, fy) to the chosen
 * candidate, per the variant. */
static void aim(uint32_t variant, const gard_ring_point_t *pt, int32_t cx, int32_t cy,
                float fx, float fy, float *dx, float *dy)
{
    if (variant == (uint32_t)GARD_IEVC_PAPER) {
        unit_of(pt, dx, dy);
        return;
    }
    const float tx = (float)(cx + pt->dx) + 0.5f - fx;
    const float ty = (float)(cy + pt->dy) + 0.5f - fy;
    const float len = gard_norm2(tx, ty);
    *dx = tx / len;
    *dy = ty / len;
}

/* 1 when every view cell within `r` map cells of (cx, cy) is prohibited,
 * judged from the tile index alone (uniform tiles): O(tiles), no cell read. */
static int none_permitted_near(const gard_view_t *view, int32_t cx, int32_t cy, int32_t r)
{
    uint8_t v = 0;
    const int32_t x0 = (cx - r) >> view->shift, y0 = (cy - r) >> view->shift;
    const int32_t x1 = ((cx + r) >> view->shift) + 1, y1 = ((cy + r) >> view->shift) + 1;
    return gard_grid_region_uniform(view->grid, x0, y0, x1, y1, view->outside, &v) &&
           (uint8_t)(v - view->lo) >= view->span;
}

/* Recovery: the nearest ring that holds a permitted cell, smallest first,
 * and on it the point best aligned with V, around origin (*ox, *oy) (in:
 * the handle's cell). With a search state, at most GARD_IEVC_RECOVERY_POINTS
 * ring points per call: a search that runs out (inside a ring or between
 * rings) resumes at the next call around the same origin while the handle
 * stays within 2 cells of it; a find makes the next search start one ring
 * inside it, unless the view's grid changed since. Returns the ring of the
 * find with *k its index in rings->points and *ox, *oy its origin, 0 when
 * searching on, -1 when nothing is permitted within r_max. */
static int32_t recover(const gard_ring_cache_t *rings, const gard_view_t *view, int32_t *ox,
                       int32_t *oy, float vx, float vy, gard_ievc_search_t *search, uint32_t *k)
{
    const int32_t cx = *ox, cy = *oy;
    uint32_t r0 = rings->r_min;
    uint32_t i0 = 0u;
    int32_t best = -1;
    float best_dot = -INFINITY;
    uint32_t budget = search != NULL ? GARD_IEVC_RECOVERY_POINTS : UINT32_MAX;
    if (search != NULL) {
        const int32_t ddx = cx - search->cx, ddy = cy - search->cy;
        const int32_t ldx = cx - search->lost_cell[0], ldy = cy - search->lost_cell[1];
        if (search->has_lost != 0u && search->lost_gen == view->grid->gen && ldx >= -2 &&
            ldx <= 2 && ldy >= -2 && ldy <= 2) {
            /* nothing within reach here, and the map is as it was: searching
             * again, 64 points a step for ever, would find nothing either
             * (a guided point started far off the path cost 10 K
             * instructions every tick on the MCU) */
            return -1;
        }
        search->has_lost = 0u;
        if (search->found_r != 0u && search->gen != view->grid->gen) {
            search->found_r = 0u; /* the map changed: something may be nearer now */
        }
        if (search->next_r != 0u && ddx >= -2 && ddx <= 2 && ddy >= -2 && ddy <= 2) {
            *ox = search->cx;
            *oy = search->cy;
            r0 = search->next_r;
            i0 = search->next_i;
            best = search->best;
            best_dot = search->best_dot;
        } else if (search->found_r != 0u) {
            r0 = search->found_r > rings->r_min ? search->found_r - 1u : rings->r_min;
        }
        search->next_r = 0u;
    }
    if (r0 == rings->r_min && i0 == 0u &&
        none_permitted_near(view, *ox, *oy, (int32_t)rings->r_max)) {
        r0 = rings->r_max + 1u;
    }
    for (uint32_t rr = r0; rr <= rings->r_max; rr++) {
        const uint32_t s0 = rings->start[rr - rings->r_min];
        const uint32_t rn = rings->start[rr - rings->r_min + 1u] - s0;
        const uint32_t i1 = rn - i0 > budget ? i0 + budget : rn;
        budget -= i1 - i0;
        scan_range(rings->points + s0, i0, i1, view, *ox, *oy, vx, vy, &best, &best_dot);
        if (search != NULL && (i1 < rn || (best < 0 && budget == 0u && rr < rings->r_max))) {
            /* out of points: this ring's rest (or the next ring) next call */
            search->cx = *ox;
            search->cy = *oy;
            search->next_r = i1 < rn ? rr : rr + 1u;
            search->next_i = i1 < rn ? i1 : 0u;
            search->best = i1 < rn ? best : -1;
            search->best_dot = i1 < rn ? best_dot : -INFINITY;
            return 0;
        }
        if (best >= 0) {
            *k = s0 + (uint32_t)best;
            if (search != NULL) {
                search->found_r = rr;
                search->gen = view->grid->gen;
                search->found_cell[0] = *ox + rings->points[*k].dx;
                search->found_cell[1] = *oy + rings->points[*k].dy;
            }
            return (int32_t)rr;
        }
        i0 = 0u; /* the next ring from its first point */
        best = -1;
        best_dot = -INFINITY;
    }
    if (search != NULL) {
        search->found_r = 0u;
        search->has_dir = 0u;
        search->has_lost = 1u;
        search->lost_gen = view->grid->gen;
        search->lost_cell[0] = *ox;
        search->lost_cell[1] = *oy;
    }
    return -1;
}

gard_status_t gard_ievc_step(const gard_ievc_params_t *params, const gard_ring_cache_t *rings,
                             const gard_map_t *map, const gard_view_t *view,
                             const float p_mm[2], const float v_mm_s[2], float v_out_mm_s[2],
                             uint32_t *flags)
{
    return gard_ievc_step_search(params, rings, map, view, p_mm, v_mm_s, v_out_mm_s, flags,
                                 NULL);
}

/* Distance (cells) from (fx, fy) to the square of cell (x, y). */
static float to_square(int32_t x, int32_t y, float fx, float fy)
{
    const float ex = fmaxf(0.0f, fmaxf((float)x - fx, fx - (float)(x + 1)));
    const float ey = fmaxf(0.0f, fmaxf((float)y - fy, fy - (float)(y + 1)));
    return gard_norm2(ex, ey);
}

int gard_ievc_reentry(const gard_view_t *view, float fx, float fy, float vx, float vy,
                      int32_t cell[2])
{
    const int32_t cx = gard_floor_i32(fx), cy = gard_floor_i32(fy);
    int32_t ok[8][2];
    float d[8];
    uint32_t k = 0u;
    float d_min = INFINITY;
    for (int32_t dy = -1; dy <= 1; dy++) {
        for (int32_t dx = -1; dx <= 1; dx++) {
            if ((dx == 0 && dy == 0) || !gard_view_permitted(view, cx + dx, cy + dy)) {
                continue;
            }
            ok[k][0] = cx + dx;
            ok[k][1] = cy + dy;
            d[k] = to_square(cx + dx, cy + dy, fx, fy);
            d_min = d[k] < d_min ? d[k] : d_min;
            k++;
        }
    }
    if (k == 0u) {
        return 0;
    }
    const float speed = gard_norm2(vx, vy);
    uint32_t best = 0u;
    float score = INFINITY;
    for (uint32_t i = 0; i < k; i++) {
        float sc = d[i];
        if (speed > 0.0f) {
            if (d[i] > d_min + 0.5f) {
                continue;
            }
            const float tx = (float)ok[i][0] + 0.5f - fx, ty = (float)ok[i][1] + 0.5f - fy;
            sc = -(vx * tx + vy * ty) / (speed * gard_norm2(tx, ty));
        }
        if (sc < score) {
            score = sc;
            best = i;
        }
    }
    cell[0] = ok[best][0];
    cell[1] = ok[best][1];
    return 1;
}

static void forget_search(gard_ievc_search_t *search)
{
    if (search != NULL) {
        search->next_r = 0u; /* candidates again: a later recovery starts afresh */
        search->found_r = 0u;
        search->has_dir = 0u;
        search->has_ahead = 0u;
    }
}

/* Unit direction from the continuous cell position (fx, fy) to the centre of
 * cell (x, y). */
static void toward_cell(int32_t x, int32_t y, float fx, float fy, float d[2])
{
    const float tx = (float)x + 0.5f - fx;
    const float ty = (float)y + 0.5f - fy;
    const float len = gard_norm2(tx, ty);
    d[0] = tx / len;
    d[1] = ty / len;
}

/* One circle's choice: the best candidate ahead and the run around it. */
typedef struct {
    const gard_ring_point_t *ring;
    uint32_t n;     /* points on the ring */
    uint32_t r;     /* its radius, cells */
    int32_t best;   /* best-aligned permitted candidate ahead, -1: none */
    uint32_t steps; /* candidates rejected before it */
    uint32_t mid;   /* middle of the permitted run around it */
    uint32_t len;   /* the run's length */
    int band;       /* the run is a band's crossing */
    int open;       /* the run is long on both sides: open space */
} choice_t;

static uint32_t radius_of(const gard_ring_cache_t *rings, float rf)
{
    return (uint32_t)gard_clampf(rf, (float)rings->r_min, (float)rings->r_max);
}

static int choose_on(const gard_ring_cache_t *rings, const gard_view_t *view, uint32_t r,
                     int32_t cx, int32_t cy, float vx, float vy, choice_t *c)
{
    c->r = r;
    c->ring = rings->points + rings->start[r - rings->r_min];
    c->n = rings->start[r - rings->r_min + 1u] - rings->start[r - rings->r_min];
    c->steps = 0u;
    c->best = walk_forward(c->ring, c->n, view, cx, cy, vx, vy, &c->steps);
    c->band = c->open = 0;
    c->len = 0u;
    c->mid = 0u;
    if (c->best >= 0) {
        c->mid = run_middle(c->ring, c->n, view, cx, cy, (uint32_t)c->best, &c->band, &c->open,
                            &c->len);
    }
    return c->best >= 0;
}

/* 1 when (x, y) (map cells) is in a permitted cell or within a quarter cell
 * of one. */
static int near_permitted(const gard_view_t *view, float x, float y)
{
    const int32_t ix = gard_floor_i32(x), iy = gard_floor_i32(y);
    if (gard_view_permitted(view, ix, iy)) {
        return 1;
    }
    int32_t cell[2];
    return gard_ievc_reentry(view, x, y, 0.0f, 0.0f, cell) &&
           to_square(cell[0], cell[1], x, y) <= 0.25f;
}

/* The chord from (fx, fy) to the centre of ring point i around (cx, cy)
 * stays near the permitted cells at its quarter points (a chord that cuts
 * a curve is deepest at its middle). */
static int chord_visible(const gard_view_t *view, const choice_t *c, uint32_t i, int32_t cx,
                         int32_t cy, float fx, float fy)
{
    const float tx = (float)(cx + c->ring[i].dx) + 0.5f, ty = (float)(cy + c->ring[i].dy) + 0.5f;
    for (int k = 1; k <= 3; k++) {
        const float t = 0.25f * (float)k;
        if (!near_permitted(view, fx + (tx - fx) * t, fy + (ty - fy) * t)) {
            return 0;
        }
    }
    return 1;
}

/*
 * The circle for following a path (GARD_IEVC_CENTERLINE_PATH), from the
 * speed's radius rf (cells):
 *  - at least GARD_IEVC_PATH_MIN_* (see there);
 *  - nothing ahead: the band ends within the circle; the smallest circle
 *    finds the rest of the way to the cap, straight on within 45 degrees (the
 *    cap's sides lie sideways), so the path ends at its very end;
 *  - no band crossing (the circle sits inside a band wider than it): double
 *    it, up to the cache's largest, until it crosses the band;
 *  - the chord to the band's middle cuts through prohibited cells (a curve
 *    tighter than the circle): shrink it by a third until the chord is clear
 *    (160 mm/s into a 10 mm turn cut inside by a cell before);
 *  - where another band joins or crosses, the arcs merge into one longer run
 *    whose middle lies between the two: returns 1 (go straight on: aim at the
 *    best candidate, the one nearest the direction of travel) from where the
 *    run ahead is much longer than the one behind, where the circle crosses
 *    the band the handle came along (a run's length in ring points is the
 *    band's width in cells over the sine of the crossing angle, whatever the
 *    radius: ring points are about a cell apart), until the run ahead is as
 *    long as that again (latched in `search`: inside the crossing the run
 *    behind is merged too) or the way straight on leaves the arc.
 */
static uint32_t slack_of(uint32_t len)
{
    return len / 4u > 2u ? len / 4u : 2u;
}

/* The smallest circle a path is followed on, cells (GARD_IEVC_PATH_MIN_*). */
static float path_min_radius(const gard_map_t *map)
{
    return fmaxf((float)GARD_IEVC_PATH_MIN_CELLS, ceilf(GARD_IEVC_PATH_MIN_MM * map->inv_res));
}

int gard_ievc_path_start(const gard_ring_cache_t *rings, const gard_map_t *map,
                         const gard_view_t *view, const float p_mm[2], const float dir[2],
                         float out[2])
{
    if (rings == NULL || rings->points == NULL || map == NULL || view == NULL ||
        view->grid == NULL || p_mm == NULL || dir == NULL || out == NULL ||
        !gard_finite(p_mm[0]) || !gard_finite(p_mm[1]) || !gard_finite(dir[0]) ||
        !gard_finite(dir[1])) {
        return 0;
    }
    const float fx = gard_clampf((p_mm[0] - map->origin_mm[0]) * map->inv_res, -1.0e9f, 1.0e9f);
    const float fy = gard_clampf((p_mm[1] - map->origin_mm[1]) * map->inv_res, -1.0e9f, 1.0e9f);
    const int32_t cx = gard_floor_i32(fx), cy = gard_floor_i32(fy);
    if (!gard_view_permitted(view, cx, cy)) {
        return 0;
    }
    const uint32_t r = radius_of(rings, path_min_radius(map));
    const gard_ring_point_t *ring = rings->points + rings->start[r - rings->r_min];
    const uint32_t n = rings->start[r - rings->r_min + 1u] - rings->start[r - rings->r_min];
    /* outward from dir by index, alternately on each side (the ring is in
     * angle order, its points about evenly spaced): no alignment to compute
     * per point, the first permitted is the nearest in angle to a point */
    const uint32_t right = ring_lower_bound(ring, n, pa_key(dir[0], dir[1]));
    for (uint32_t k = 0u; k <= n / 2u; k++) {
        const uint32_t cand[2] = {(right + k) % n, (right + n - 1u - k) % n};
        for (int s = 0; s < 2; s++) {
            const gard_ring_point_t *pt = &ring[cand[s]];
            if (gard_view_permitted(view, cx + pt->dx, cy + pt->dy)) {
                aim((uint32_t)GARD_IEVC_SUBCELL, pt, cx, cy, fx, fy, &out[0], &out[1]);
                return 1;
            }
        }
    }
    return 0;
}

#define HEADING_COS 0.866f

/* The direction the path came along, scaled to `speed`, into h (cells): from
 * the point towed GARD_IEVC_HEADING_MM behind the handle; V itself until the
 * handle has come half that far, after a jump of more than the tow's length
 * (a new start, an edit's recovery), or where V turned round against it (a
 * reversal at a dead end: the towed point starts again from here). */
static void heading_of(const gard_map_t *map, gard_ievc_search_t *search, float fx, float fy,
                       float vx, float vy, float speed, float h[2])
{
    h[0] = vx;
    h[1] = vy;
    if (search == NULL) {
        return;
    }
    const float len = fmaxf(GARD_IEVC_HEADING_MM * map->inv_res, path_min_radius(map));
    float dx = fx - search->trail[0];
    float dy = fy - search->trail[1];
    float d = gard_norm2(dx, dy);
    if (search->has_trail == 0u || d > 2.0f * len || (d >= 0.5f * len && dx * vx + dy * vy <= 0.0f)) {
        search->trail[0] = fx;
        search->trail[1] = fy;
        search->has_trail = 1u;
        return;
    }
    if (d > len) {
        const float k = len / d;
        dx *= k;
        dy *= k;
        search->trail[0] = fx - dx;
        search->trail[1] = fy - dy;
        d = len;
    }
    /* farther than 30 degrees from V it is a turn's lag, not a heading */
    if (d >= 0.5f * len && dx * vx + dy * vy >= HEADING_COS * d * speed) {
        h[0] = speed * dx / d;
        h[1] = speed * dy / d;
    }
}

static int path_choice(const gard_ring_cache_t *rings, const gard_map_t *map,
                       const gard_view_t *view, float fx, float fy, float vx, float vy,
                       float speed, float rf, gard_ievc_search_t *search, choice_t *c)
{
    const int32_t cx = gard_floor_i32(fx), cy = gard_floor_i32(fy);
    const float r_path = path_min_radius(map);
    if (!choose_on(rings, view, radius_of(rings, fmaxf(rf, r_path)), cx, cy, vx, vy, c)) {
        choice_t g;
        if (c->r > rings->r_min && choose_on(rings, view, rings->r_min, cx, cy, vx, vy, &g) &&
            align(&g.ring[g.best], vx, vy) >= 0.7f * speed) {
            *c = g;
        }
        return 0;
    }
    for (uint32_t r = c->r; !c->band && !c->open && r < rings->r_max;) {
        r = 2u * r < rings->r_max ? 2u * r : rings->r_max;
        choice_t g;
        if (!choose_on(rings, view, r, cx, cy, vx, vy, &g)) {
            break;
        }
        if (g.band) {
            *c = g;
        }
    }
    while (c->band && c->r > rings->r_min && !chord_visible(view, c, c->mid, cx, cy, fx, fy)) {
        choice_t g;
        const uint32_t r = (2u * c->r) / 3u > rings->r_min ? (2u * c->r) / 3u : rings->r_min;
        if (!choose_on(rings, view, r, cx, cy, vx, vy, &g)) {
            break;
        }
        *c = g;
    }
    if (search == NULL) {
        return 0;
    }
    if (search->latch_len != 0u) {
        /* in a crossing: out once the run ahead is the band's again, or once
         * the way straight on leaves the arc (the band turned: no crossing) */
        const uint32_t band_run = search->latch_len + slack_of(search->latch_len);
        if ((c->band && c->len <= band_run) || c->steps > 0u) {
            search->latch_len = 0u;
            return 0;
        }
        /* a bigger circle reaches past the crossing, where the band straight
         * on is a band's arc of its own again: follow its middle */
        for (uint32_t r = 2u * c->r; r <= 2u * rings->r_max && c->r < rings->r_max; r *= 2u) {
            choice_t g;
            const uint32_t rr = r < rings->r_max ? r : rings->r_max;
            if (choose_on(rings, view, rr, cx, cy, vx, vy, &g) && g.band && g.steps == 0u &&
                g.len <= band_run && chord_visible(view, &g, g.mid, cx, cy, fx, fy)) {
                *c = g;
                return 0;
            }
            if (rr == rings->r_max) {
                break;
            }
        }
        return 1;
    }
    choice_t back;
    if (!c->band || c->len <= 1u || !choose_on(rings, view, c->r, cx, cy, -vx, -vy, &back) ||
        !back.band || c->len < back.len + 2u) {
        return 0;
    }
    /* The run ahead is longer than the band's behind (by 2 points: one is
     * the raster's): another band joins it
     * (or the band widens, or turns across the circle). Its middle lies
     * between the bands: straight on (the point nearest the way the handle
     * came) instead; latched once it is longer by the slack (a run of 3
     * points or fewer is longer than none behind by the slack). */
    if (c->len > 1u + slack_of(1u) && c->len > back.len + slack_of(back.len)) {
        search->latch_len = back.len; /* into a crossing: the band's run as behind */
    }
    return 1;
}

gard_status_t gard_ievc_step_search(const gard_ievc_params_t *params,
                                    const gard_ring_cache_t *rings, const gard_map_t *map,
                                    const gard_view_t *view, const float p_mm[2],
                                    const float v_mm_s[2], float v_out_mm_s[2],
                                    uint32_t *flags, gard_ievc_search_t *search)
{
    if (params == NULL || rings == NULL || rings->points == NULL || map == NULL ||
        view == NULL || view->grid == NULL || p_mm == NULL || v_mm_s == NULL ||
        v_out_mm_s == NULL || flags == NULL) {
        return GARD_EINVAL;
    }
    if (!gard_finite(p_mm[0]) || !gard_finite(p_mm[1]) || !gard_finite(v_mm_s[0]) ||
        !gard_finite(v_mm_s[1])) {
        return GARD_EINVAL;
    }
    const float vx = v_mm_s[0];
    const float vy = v_mm_s[1];
    const float fx = gard_clampf((p_mm[0] - map->origin_mm[0]) * map->inv_res, -1.0e9f, 1.0e9f);
    const float fy = gard_clampf((p_mm[1] - map->origin_mm[1]) * map->inv_res, -1.0e9f, 1.0e9f);
    const int32_t cx = gard_floor_i32(fx);
    const int32_t cy = gard_floor_i32(fy);
    const int here = gard_view_permitted(view, cx, cy);
    uint32_t f = here ? 0u : (uint32_t)GARD_FLAG_OUTSIDE;
    const float rec_speed = params->recovery_speed_mm_s;

    /* Just outside (a permitted neighbour): whatever the user asks, the
     * output also moves back toward the nearest permitted cell at the
     * recovery speed, so the handle returns without the user's help and is
     * never held outside (pressing along the wall included). */
    int32_t near_cell[2] = {0, 0};
    float rec[2] = {0.0f, 0.0f};
    const float speed = gard_norm2(vx, vy);
    const int moving = speed >= GARD_IEVC_SPEED_EPS_MM_S && gard_finite(speed);
    int near_in = 0;
    if (!here) {
        near_in = gard_ievc_reentry(view, fx, fy, moving ? vx : 0.0f, moving ? vy : 0.0f,
                                    near_cell);
    }
    if (near_in) {
        toward_cell(near_cell[0], near_cell[1], fx, fy, rec);
        forget_search(search);
    }

    if (!moving) {
        v_out_mm_s[0] = 0.0f;
        v_out_mm_s[1] = 0.0f;
        if (here) {
            *flags |= f;
            return GARD_OK;
        }
        if (near_in) {
            v_out_mm_s[0] = rec_speed * rec[0];
            v_out_mm_s[1] = rec_speed * rec[1];
            *flags |= f | GARD_FLAG_RECOVERING;
            return GARD_OK;
        }
    }
    choice_t ch = {rings->points, 0u, rings->r_min, -1, 0u, 0u, 0u, 0, 0};
    int merged = 0;
    /* Deeper out than a neighbour's reach, a candidate on the circle would be
     * a shortcut through prohibited cells (toward the other band of a
     * crossing, 2.4 mm out, measured): only the nearest way back counts, by
     * the recovery search below. */
    if (moving && (here || near_in)) {
        float reach = speed * params->lookahead_s;
        if (params->brake_mm_s2 > 0.0f) {
            const float stop = speed * speed / (2.0f * params->brake_mm_s2);
            reach = stop > reach ? stop : reach;
        }
        const float rf = gard_clampf(reach * map->inv_res, 0.0f, 1.0e6f) + 0.5f;
        if (params->centerline == (uint32_t)GARD_IEVC_CENTERLINE_PATH) {
            float h[2];
            heading_of(map, search, fx, fy, vx, vy, speed, h);
            merged = path_choice(rings, map, view, fx, fy, h[0], h[1], speed, rf, search, &ch);
        } else {
            (void)choose_on(rings, view, radius_of(rings, rf), cx, cy, vx, vy, &ch);
        }
    }
    const gard_ring_point_t *ring = ch.ring;
    const uint32_t n = ch.n;
    const int open = ch.open;
    const uint32_t steps = ch.steps;
    float dx;
    float dy;
    if (ch.best >= 0) {
        uint32_t target = (uint32_t)ch.best;
        const uint32_t mid = merged ? target : ch.mid;
        forget_search(search);
        /* Keep the middle only while the aim at it, from the exact position,
         * stays within 60 degrees of V: on a band wider than the circle the
         * run curls round the handle and its middle lies sideways or behind
         * (aiming there stalled pushes along the band). */
        if (params->centerline && mid != target) {
            float mx;
            float my;
            aim(params->variant, &ring[mid], cx, cy, fx, fy, &mx, &my);
            if (vx * mx + vy * my >= 0.5f * speed) {
                target = mid;
            }
        }
        float m;
        if (open && steps == 0u && here) {
            /* Open space: nothing restricts V, so V passes unchanged (aiming at
             * a discrete cell would bend free motion, and the virtual mass's
             * momentum would carry the bend on: 25 degrees measured). The
             * stopping guard (gard_guard.h) still looks along it. */
            dx = vx / speed;
            dy = vy / speed;
            m = speed;
            f |= GARD_FLAG_FREE;
        } else {
            aim(params->variant, &ring[target], cx, cy, fx, fy, &dx, &dy);
            const float proj = vx * dx + vy * dy;
            m = proj > 0.0f ? proj : 0.0f;
        }
        if (search != NULL) {
            /* where the band goes on: the direction of travel of a path;
             * where the circle crosses no band (a crossing, a junction, a cap,
             * an area) the way it came: the aim at a candidate of a long arc
             * from the exact position swings with the handle's place in its
             * cell, and nothing there pulls the direction back to the band's */
            if (merged || !ch.band) {
                /* the ring point nearest the way it came: snapping to the
                 * ring's own directions is idempotent, so the direction holds */
                unit_of(&ring[ch.best], &search->ahead[0], &search->ahead[1]);
            } else {
                search->ahead[0] = dx;
                search->ahead[1] = dy;
            }
            search->ahead_mm = (float)ch.r * map->res_mm;
            search->has_ahead = 1u;
        }
        float ox = m * dx, oy = m * dy;
        if (near_in) {
            /* Nothing of it may lead farther out; and deeper out than a
             * quarter cell (what sliding past a staircase's corners takes)
             * nothing of it but the way back in: sliding on outside a wall
             * carried the handle a cell and more beyond it. */
            const float inward = ox * rec[0] + oy * rec[1];
            if (to_square(near_cell[0], near_cell[1], fx, fy) > 0.25f) {
                const float k = inward > 0.0f ? inward : 0.0f;
                ox = k * rec[0];
                oy = k * rec[1];
            } else if (inward < 0.0f) {
                ox -= inward * rec[0];
                oy -= inward * rec[1];
            }
            ox += rec_speed * rec[0];
            oy += rec_speed * rec[1];
            f |= GARD_FLAG_RECOVERING;
        } else if (m == 0.0f) {
            f |= GARD_FLAG_BLOCKED;
        }
        v_out_mm_s[0] = ox;
        v_out_mm_s[1] = oy;
        *flags |= f;
        return GARD_OK;
    }
    v_out_mm_s[0] = 0.0f;
    v_out_mm_s[1] = 0.0f;
    if (near_in) {
        v_out_mm_s[0] = rec_speed * rec[0];
        v_out_mm_s[1] = rec_speed * rec[1];
        *flags |= f | GARD_FLAG_RECOVERING;
        return GARD_OK;
    }
    if (here || (n > 0u && scan_ring(ring, n, view, cx, cy, vx, vy) >= 0)) {
        forget_search(search);
        *flags |= f | GARD_FLAG_BLOCKED;
        return GARD_OK;
    }
    uint32_t k = 0u;
    int32_t ox = cx;
    int32_t oy = cy;
    const int32_t rr = recover(rings, view, &ox, &oy, vx, vy, search, &k);
    if (rr > 0) {
        /* from the exact position to the absolute cell found (the search's
         * origin may be a neighbour of the current cell) */
        aim(GARD_IEVC_SUBCELL, &rings->points[k], ox, oy, fx, fy, &dx, &dy);
        if (search != NULL) {
            search->dir[0] = dx;
            search->dir[1] = dy;
            search->has_dir = 1u;
        }
    } else if (rr == 0 && search != NULL && search->has_dir != 0u) {
        /* searching on: keep to the last find's direction meanwhile (the
         * handle has moved a fraction of a cell since) */
        dx = search->dir[0];
        dy = search->dir[1];
        f |= GARD_FLAG_SEARCHING;
    } else if (rr == 0) {
        *flags |= f | GARD_FLAG_BLOCKED | GARD_FLAG_SEARCHING;
        return GARD_OK;
    }
    if (rr >= 0) {
        /* back at the recovery speed, whatever the user asks */
        v_out_mm_s[0] = rec_speed * dx;
        v_out_mm_s[1] = rec_speed * dy;
        *flags |= f | GARD_FLAG_RECOVERING;
        return GARD_OK;
    }
    *flags |= f | GARD_FLAG_LOST;
    return GARD_OK;
}
