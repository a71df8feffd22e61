/* gard_grid.c — tiled 1/8-bit grid; see gard_grid.h for the contract. */
#include "gard/gard_grid.h"

#include <string.h>

#define SLOT_NONE 0xFFFFu
/* Marks a uniform tile already counted as needing a slot during a paint's
 * counting pass; only ever set and cleared inside gard_grid_paint(). */
#define MARK_COUNTED 0x0010u

static uint32_t tiles_of(uint32_t cells)
{
    return (cells + GARD_TILE - 1u) >> GARD_TILE_SHIFT;
}

size_t gard_grid_index_len(uint32_t width, uint32_t height)
{
    if (width == 0u || height == 0u || width > GARD_GRID_MAX_SIDE ||
        height > GARD_GRID_MAX_SIDE) {
        return 0u;
    }
    return (size_t)tiles_of(width) * tiles_of(height);
}

size_t gard_grid_tile_bytes(uint32_t bits)
{
    if (bits == 1u) {
        return (size_t)GARD_TILE * GARD_TILE / 8u;
    }
    if (bits == 8u) {
        return (size_t)GARD_TILE * GARD_TILE;
    }
    return 0u;
}

static uint8_t *slot_ptr(const gard_grid_t *g, uint16_t slot)
{
    return g->pool + (size_t)slot * g->tile_bytes;
}

/* The free list is threaded through the first two bytes of each free slot. */
static void slot_release(gard_grid_t *g, uint16_t slot)
{
    uint8_t *p = slot_ptr(g, slot);
    memcpy(p, &g->free_head, sizeof g->free_head);
    g->free_head = slot;
    g->used--;
}

static uint16_t slot_take(gard_grid_t *g)
{
    const uint16_t slot = g->free_head;
    GARD_ASSERT(slot != SLOT_NONE);
    memcpy(&g->free_head, slot_ptr(g, slot), sizeof g->free_head);
    g->used++;
    return slot;
}

static void rebuild_free_list(gard_grid_t *g)
{
    g->free_head = SLOT_NONE;
    g->used = g->slots;
    for (uint32_t s = g->slots; s-- > 0u;) {
        slot_release(g, (uint16_t)s);
    }
}

/* Point index entry *e at `entry`, then free the slot it held (if any and
 * not kept): a reader that preempts this sees the old tile or the new one,
 * never a freed slot, whose first bytes become the free-list link. */
static void replace_entry(gard_grid_t *g, uint16_t *e, uint16_t entry)
{
    const uint16_t old = *e;
    *e = entry;
    if (old < GARD_GRID_UNIFORM && old != entry) {
        slot_release(g, old);
    }
}

static void fill_tile(const gard_grid_t *g, uint8_t *t, uint32_t value)
{
    if (g->bits == 1u) {
        memset(t, value ? 0xFF : 0x00, g->tile_bytes);
    } else {
        memset(t, (int)value, g->tile_bytes);
    }
}

static uint32_t value_max(uint32_t bits)
{
    return bits == 1u ? 1u : 255u;
}

gard_status_t gard_grid_init(gard_grid_t *g, uint32_t width, uint32_t height,
                             uint32_t bits, uint16_t *index, size_t index_len,
                             void *pool, size_t pool_bytes, uint32_t fill)
{
    if (g == NULL || index == NULL || (pool == NULL && pool_bytes != 0u)) {
        return GARD_EINVAL;
    }
    const size_t tb = gard_grid_tile_bytes(bits);
    if (tb == 0u || fill > value_max(bits) || ((uintptr_t)pool & 3u) != 0u) {
        return GARD_EINVAL;
    }
    const size_t need = gard_grid_index_len(width, height);
    if (need == 0u) {
        return GARD_ERANGE;
    }
    if (index_len < need) {
        return GARD_ENOMEM;
    }
    size_t slots = pool_bytes / tb;
    if (slots > GARD_GRID_MAX_SLOTS) {
        slots = GARD_GRID_MAX_SLOTS;
    }
    g->width = (uint16_t)width;
    g->height = (uint16_t)height;
    g->tiles_x = (uint16_t)tiles_of(width);
    g->tiles_y = (uint16_t)tiles_of(height);
    g->bits = (uint8_t)bits;
    g->tile_bytes = (uint16_t)tb;
    g->index = index;
    g->pool = (uint8_t *)pool;
    g->slots = (uint16_t)slots;
    for (size_t i = 0; i < need; i++) {
        index[i] = (uint16_t)(GARD_GRID_UNIFORM | fill);
    }
    rebuild_free_list(g);
    return GARD_OK;
}

gard_status_t gard_grid_clear(gard_grid_t *g, uint32_t fill)
{
    if (g == NULL || g->index == NULL || fill > value_max(g->bits)) {
        return GARD_EINVAL;
    }
    const size_t n = (size_t)g->tiles_x * g->tiles_y;
    for (size_t i = 0; i < n; i++) {
        g->index[i] = (uint16_t)(GARD_GRID_UNIFORM | fill);
    }
    rebuild_free_list(g);
    g->gen++;
    return GARD_OK;
}

/* ---- painting ------------------------------------------------------------ */

/* Spans of the 32 rows of one tile row ("band"), clipped to the grid. */
typedef struct {
    int32_t x0[GARD_TILE];
    int32_t x1[GARD_TILE]; /* x0 >= x1: row not covered */
    int32_t rows;          /* rows of the band inside the grid */
} band_t;

static int band_collect(const gard_grid_t *g, const gard_grid_shape_t *s,
                        uint32_t ty, band_t *b)
{
    const int32_t y_base = (int32_t)(ty << GARD_TILE_SHIFT);
    int any = 0;
    b->rows = (int32_t)g->height - y_base;
    if (b->rows > GARD_TILE) {
        b->rows = GARD_TILE;
    }
    for (int32_t r = 0; r < GARD_TILE; r++) {
        const int32_t y = y_base + r;
        int32_t x0 = 0;
        int32_t x1 = 0;
        if (r < b->rows && y >= s->y0 && y < s->y1 && s->span(s, y, &x0, &x1)) {
            if (x0 < 0) {
                x0 = 0;
            }
            if (x1 > (int32_t)g->width) {
                x1 = (int32_t)g->width;
            }
        }
        if (x1 <= x0) {
            x0 = 0;
            x1 = 0;
        } else {
            any = 1;
        }
        b->x0[r] = x0;
        b->x1[r] = x1;
    }
    return any;
}

typedef enum { COVER_NONE, COVER_PART, COVER_FULL } cover_t;

static cover_t band_cover(const gard_grid_t *g, const band_t *b, uint32_t tx)
{
    const int32_t cx0 = (int32_t)(tx << GARD_TILE_SHIFT);
    int32_t cx1 = cx0 + GARD_TILE;
    if (cx1 > (int32_t)g->width) {
        cx1 = (int32_t)g->width;
    }
    int touched = 0;
    int full = 1;
    for (int32_t r = 0; r < b->rows; r++) {
        const int32_t a = b->x0[r] > cx0 ? b->x0[r] : cx0;
        const int32_t e = b->x1[r] < cx1 ? b->x1[r] : cx1;
        if (e > a) {
            touched = 1;
        }
        if (a != cx0 || e != cx1) {
            full = 0;
        }
    }
    if (!touched) {
        return COVER_NONE;
    }
    return full ? COVER_FULL : COVER_PART;
}

/* Range of tile columns a band's spans touch. */
static void band_tile_range(const band_t *b, uint32_t *t0, uint32_t *t1)
{
    int32_t lo = INT32_MAX;
    int32_t hi = INT32_MIN;
    for (int32_t r = 0; r < b->rows; r++) {
        if (b->x1[r] > b->x0[r]) {
            lo = b->x0[r] < lo ? b->x0[r] : lo;
            hi = b->x1[r] > hi ? b->x1[r] : hi;
        }
    }
    if (hi <= lo) {
        *t0 = *t1 = 0u;
        return;
    }
    *t0 = (uint32_t)lo >> GARD_TILE_SHIFT;
    *t1 = ((uint32_t)(hi - 1) >> GARD_TILE_SHIFT) + 1u;
}

static void paint_tile_rows(gard_grid_t *g, uint8_t *t, const band_t *b,
                            uint32_t tx, uint32_t value)
{
    const int32_t cx0 = (int32_t)(tx << GARD_TILE_SHIFT);
    for (int32_t r = 0; r < b->rows; r++) {
        int32_t a = b->x0[r] - cx0;
        int32_t e = b->x1[r] - cx0;
        a = a < 0 ? 0 : a;
        e = e > GARD_TILE ? GARD_TILE : e;
        /* cppcheck 2.10 misjudges the clamps above as making this always true. */
        // cppcheck-suppress knownConditionTrueFalse
        if (e <= a) {
            continue;
        }
        if (g->bits == 1u) {
            uint32_t *rows = (uint32_t *)(void *)t;
            const uint32_t width = (uint32_t)(e - a);
            const uint32_t mask = (width == 32u ? 0xFFFFFFFFu : ((1u << width) - 1u))
                                  << (uint32_t)a;
            rows[r] = value ? (rows[r] | mask) : (rows[r] & ~mask);
        } else {
            memset(t + ((uint32_t)r << GARD_TILE_SHIFT) + (uint32_t)a, (int)value,
                   (size_t)(e - a));
        }
    }
}

/* 1 if the slot's cells are all one value (written to *v). */
static int tile_uniform(const gard_grid_t *g, const uint8_t *t, uint32_t *v)
{
    if (g->bits == 1u) {
        const uint32_t *rows = (const uint32_t *)(const void *)t;
        const uint32_t w0 = rows[0];
        if (w0 != 0u && w0 != 0xFFFFFFFFu) {
            return 0;
        }
        for (uint32_t r = 1; r < GARD_TILE; r++) {
            if (rows[r] != w0) {
                return 0;
            }
        }
        *v = w0 ? 1u : 0u;
        return 1;
    }
    for (uint32_t i = 1; i < g->tile_bytes; i++) {
        if (t[i] != t[0]) {
            return 0;
        }
    }
    *v = t[0];
    return 1;
}

/* Tile rows [ty0, ty1) a shape's row range touches inside the grid; 0 if none. */
static int shape_tile_rows(const gard_grid_t *g, const gard_grid_shape_t *s, uint32_t *ty0,
                           uint32_t *ty1)
{
    const int32_t y0 = s->y0 < 0 ? 0 : s->y0;
    const int32_t y1 = s->y1 > (int32_t)g->height ? (int32_t)g->height : s->y1;
    if (y1 <= y0) {
        return 0;
    }
    *ty0 = (uint32_t)y0 >> GARD_TILE_SHIFT;
    *ty1 = ((uint32_t)(y1 - 1) >> GARD_TILE_SHIFT) + 1u;
    return 1;
}

/* Counting pass: slots one shape needs, marking the uniform tiles it counted. */
static uint32_t paint_count(gard_grid_t *g, const gard_grid_shape_t *s, uint32_t value)
{
    uint32_t need = 0;
    band_t b;
    uint32_t ty0;
    uint32_t ty1;
    if (!shape_tile_rows(g, s, &ty0, &ty1)) {
        return 0;
    }
    for (uint32_t ty = ty0; ty < ty1; ty++) {
        if (!band_collect(g, s, ty, &b)) {
            continue;
        }
        uint32_t t0;
        uint32_t t1;
        band_tile_range(&b, &t0, &t1);
        for (uint32_t tx = t0; tx < t1; tx++) {
            uint16_t *e = &g->index[ty * g->tiles_x + tx];
            if (*e < GARD_GRID_UNIFORM || (*e & MARK_COUNTED)) {
                continue;
            }
            if ((uint32_t)(*e & 0xFFu) == value) {
                continue;
            }
            if (band_cover(g, &b, tx) == COVER_PART) {
                *e = (uint16_t)(*e | MARK_COUNTED);
                need++;
            }
        }
    }
    return need;
}

static void paint_apply(gard_grid_t *g, const gard_grid_shape_t *s, uint32_t value,
                        int32_t bbox[4])
{
    band_t b;
    uint32_t ty0;
    uint32_t ty1;
    if (!shape_tile_rows(g, s, &ty0, &ty1)) {
        return;
    }
    for (uint32_t ty = ty0; ty < ty1; ty++) {
        if (!band_collect(g, s, ty, &b)) {
            continue;
        }
        for (int32_t r = 0; r < b.rows; r++) {
            if (b.x1[r] > b.x0[r]) {
                const int32_t y = (int32_t)(ty << GARD_TILE_SHIFT) + r;
                bbox[0] = b.x0[r] < bbox[0] ? b.x0[r] : bbox[0];
                bbox[2] = b.x1[r] > bbox[2] ? b.x1[r] : bbox[2];
                bbox[1] = y < bbox[1] ? y : bbox[1];
                bbox[3] = y + 1 > bbox[3] ? y + 1 : bbox[3];
            }
        }
        uint32_t t0;
        uint32_t t1;
        band_tile_range(&b, &t0, &t1);
        for (uint32_t tx = t0; tx < t1; tx++) {
            uint16_t *e = &g->index[ty * g->tiles_x + tx];
            const cover_t c = band_cover(g, &b, tx);
            if (c == COVER_NONE) {
                continue;
            }
            if (c == COVER_FULL) {
                replace_entry(g, e, (uint16_t)(GARD_GRID_UNIFORM | value));
                continue;
            }
            if (*e >= GARD_GRID_UNIFORM) {
                const uint32_t old = *e & 0xFFu;
                if (old == value) {
                    continue;
                }
                const uint16_t slot = slot_take(g);
                fill_tile(g, slot_ptr(g, slot), old);
                *e = slot;
            }
            uint8_t *t = slot_ptr(g, *e);
            paint_tile_rows(g, t, &b, tx, value);
            uint32_t uv;
            if (tile_uniform(g, t, &uv)) {
                replace_entry(g, e, (uint16_t)(GARD_GRID_UNIFORM | uv));
            }
        }
    }
}

static void clear_marks(gard_grid_t *g)
{
    const size_t n = (size_t)g->tiles_x * g->tiles_y;
    for (size_t i = 0; i < n; i++) {
        if (g->index[i] >= GARD_GRID_UNIFORM) {
            g->index[i] = (uint16_t)(g->index[i] & ~MARK_COUNTED);
        }
    }
}

gard_status_t gard_grid_paint(gard_grid_t *g, gard_grid_shape_at_fn shape_at,
                              const void *ctx, size_t n, uint32_t value, int32_t bbox[4])
{
    if (g == NULL || g->index == NULL || shape_at == NULL || value > value_max(g->bits)) {
        return GARD_EINVAL;
    }
    if (g->bits != 1u) {
        /* 8-bit values would collide with the counting mark; 8-bit grids are
         * written tile by tile (gard_grid_write_tile8). */
        return GARD_EINVAL;
    }
    gard_grid_shape_t s;
    uint32_t need = 0;
    for (size_t i = 0; i < n; i++) {
        if (shape_at(ctx, i, &s) && s.span != NULL) {
            need += paint_count(g, &s, value);
        }
    }
    clear_marks(g);
    if (need > (uint32_t)(g->slots - g->used)) {
        return GARD_ENOMEM;
    }
    int32_t box[4] = {INT32_MAX, INT32_MAX, INT32_MIN, INT32_MIN};
    for (size_t i = 0; i < n; i++) {
        if (shape_at(ctx, i, &s) && s.span != NULL) {
            paint_apply(g, &s, value, box);
        }
    }
    g->gen++;
    if (bbox != NULL) {
        if (box[0] > box[2]) {
            box[0] = box[1] = box[2] = box[3] = 0;
        }
        memcpy(bbox, box, sizeof box);
    }
    return GARD_OK;
}

/* ---- bulk load / store ----------------------------------------------------- */

static uint32_t packed_bit(const uint8_t *rows, size_t stride, uint32_t x, uint32_t y)
{
    return ((uint32_t)rows[(size_t)y * stride + (x >> 3)] >> (x & 7u)) & 1u;
}

/* The 32 bits of one tile row from packed input, zero beyond the grid edge. */
static uint32_t packed_word(const gard_grid_t *g, const uint8_t *rows, size_t stride,
                            uint32_t tx, uint32_t y)
{
    uint32_t w = 0;
    const uint32_t x0 = tx << GARD_TILE_SHIFT;
    for (uint32_t i = 0; i < GARD_TILE && x0 + i < g->width; i++) {
        w |= packed_bit(rows, stride, x0 + i, y) << i;
    }
    return w;
}

/* Uniform value of one tile of packed input (in-grid cells only), or -1. */
static int packed_tile_uniform(const gard_grid_t *g, const uint8_t *rows, size_t stride,
                               uint32_t tx, uint32_t ty)
{
    const uint32_t x0 = tx << GARD_TILE_SHIFT;
    const uint32_t y0 = ty << GARD_TILE_SHIFT;
    const uint32_t wbits = g->width - x0 < GARD_TILE ? g->width - x0 : GARD_TILE;
    /* cppcheck 2.10 misjudges wbits as < 1 here (it is 1..32). */
    // cppcheck-suppress knownConditionTrueFalse
    const uint32_t full = wbits == 32u ? 0xFFFFFFFFu : (1u << wbits) - 1u;
    int v = -1;
    for (uint32_t y = y0; y < y0 + GARD_TILE && y < g->height; y++) {
        const uint32_t w = packed_word(g, rows, stride, tx, y);
        const int rv = w == 0u ? 0 : (w == full ? 1 : -2);
        if (rv == -2 || (v >= 0 && rv != v)) {
            return -1;
        }
        v = rv;
    }
    return v;
}

gard_status_t gard_grid_load_bits(gard_grid_t *g, const uint8_t *rows, size_t stride)
{
    if (g == NULL || rows == NULL || g->bits != 1u || stride < ((size_t)g->width + 7u) / 8u) {
        return GARD_EINVAL;
    }
    uint32_t mixed = 0;
    for (uint32_t ty = 0; ty < g->tiles_y; ty++) {
        for (uint32_t tx = 0; tx < g->tiles_x; tx++) {
            mixed += packed_tile_uniform(g, rows, stride, tx, ty) < 0 ? 1u : 0u;
        }
    }
    if (mixed > g->slots) {
        return GARD_ENOMEM;
    }
    rebuild_free_list(g);
    for (uint32_t ty = 0; ty < g->tiles_y; ty++) {
        for (uint32_t tx = 0; tx < g->tiles_x; tx++) {
            uint16_t *e = &g->index[ty * g->tiles_x + tx];
            const int v = packed_tile_uniform(g, rows, stride, tx, ty);
            if (v >= 0) {
                *e = (uint16_t)(GARD_GRID_UNIFORM | (uint32_t)v);
                continue;
            }
            *e = slot_take(g);
            uint32_t *t = (uint32_t *)(void *)slot_ptr(g, *e);
            for (uint32_t r = 0; r < GARD_TILE; r++) {
                const uint32_t y = (ty << GARD_TILE_SHIFT) + r;
                t[r] = y < g->height ? packed_word(g, rows, stride, tx, y) : 0u;
            }
        }
    }
    g->gen++;
    return GARD_OK;
}

gard_status_t gard_grid_store_bits(const gard_grid_t *g, uint8_t *rows, size_t stride)
{
    if (g == NULL || rows == NULL || g->bits != 1u || stride < ((size_t)g->width + 7u) / 8u) {
        return GARD_EINVAL;
    }
    for (uint32_t y = 0; y < g->height; y++) {
        uint8_t *out = rows + (size_t)y * stride;
        memset(out, 0, stride);
        for (uint32_t x = 0; x < g->width; x++) {
            out[x >> 3] = (uint8_t)(out[x >> 3] |
                                    (gard_grid_get(g, (int32_t)x, (int32_t)y, 0) << (x & 7u)));
        }
    }
    return GARD_OK;
}

gard_status_t gard_grid_store_bytes(const gard_grid_t *g, uint8_t *out, size_t stride)
{
    if (g == NULL || out == NULL || g->bits != 8u || stride < g->width) {
        return GARD_EINVAL;
    }
    for (uint32_t y = 0; y < g->height; y++) {
        for (uint32_t x = 0; x < g->width; x++) {
            out[(size_t)y * stride + x] = gard_grid_get(g, (int32_t)x, (int32_t)y, 0u);
        }
    }
    return GARD_OK;
}

gard_status_t gard_grid_write_tile8(gard_grid_t *g, uint32_t tx, uint32_t ty,
                                    const uint8_t *cells, size_t stride)
{
    if (g == NULL || cells == NULL || g->bits != 8u || stride < GARD_TILE) {
        return GARD_EINVAL;
    }
    if (tx >= g->tiles_x || ty >= g->tiles_y) {
        return GARD_ERANGE;
    }
    uint16_t *e = &g->index[ty * g->tiles_x + tx];
    const uint32_t w = g->width - (tx << GARD_TILE_SHIFT);
    const uint32_t h = g->height - (ty << GARD_TILE_SHIFT);
    const uint32_t cw = w < GARD_TILE ? w : GARD_TILE;
    const uint32_t ch = h < GARD_TILE ? h : GARD_TILE;
    int uniform = 1;
    /* cppcheck 2.10 misjudges ch and cw as < 1 here (they are 1..32). */
    // cppcheck-suppress knownConditionTrueFalse
    for (uint32_t r = 0; r < ch && uniform; r++) {
        const uint8_t *row = cells + (size_t)r * stride;
        // cppcheck-suppress knownConditionTrueFalse
        for (uint32_t c = 0; c < cw; c++) {
            if (row[c] != cells[0]) {
                uniform = 0;
                break;
            }
        }
    }
    /* Readers may preempt this (the tick reads the spring field while the
     * main loop writes it): a new slot is filled before its index entry is
     * published (replace_entry). A slot rewritten in place shows each cell
     * old or new. */
    if (uniform) {
        replace_entry(g, e, (uint16_t)(GARD_GRID_UNIFORM | cells[0]));
        g->gen++;
        return GARD_OK;
    }
    uint16_t slot = *e;
    if (slot >= GARD_GRID_UNIFORM) {
        if (g->used >= g->slots) {
            return GARD_ENOMEM;
        }
        slot = slot_take(g);
    }
    uint8_t *t = slot_ptr(g, slot);
    for (uint32_t r = 0; r < GARD_TILE; r++) {
        memcpy(t + (r << GARD_TILE_SHIFT), cells + (size_t)r * stride, GARD_TILE);
    }
    replace_entry(g, e, slot);
    g->gen++;
    return GARD_OK;
}

gard_status_t gard_grid_fill_tile(gard_grid_t *g, uint32_t tx, uint32_t ty, uint32_t value)
{
    if (g == NULL || g->index == NULL || value > value_max(g->bits)) {
        return GARD_EINVAL;
    }
    if (tx >= g->tiles_x || ty >= g->tiles_y) {
        return GARD_ERANGE;
    }
    replace_entry(g, &g->index[ty * g->tiles_x + tx], (uint16_t)(GARD_GRID_UNIFORM | value));
    g->gen++;
    return GARD_OK;
}

int gard_grid_region_uniform(const gard_grid_t *g, int32_t x0, int32_t y0,
                             int32_t x1, int32_t y1, uint8_t outside, uint8_t *value)
{
    if (g == NULL || value == NULL || x1 <= x0 || y1 <= y0) {
        return 0;
    }
    int have = 0;
    uint8_t v = 0;
    if (x0 < 0 || y0 < 0 || x1 > (int32_t)g->width || y1 > (int32_t)g->height) {
        v = outside;
        have = 1;
    }
    const int32_t cx0 = x0 < 0 ? 0 : x0;
    const int32_t cy0 = y0 < 0 ? 0 : y0;
    const int32_t cx1 = x1 > (int32_t)g->width ? (int32_t)g->width : x1;
    const int32_t cy1 = y1 > (int32_t)g->height ? (int32_t)g->height : y1;
    if (cx1 > cx0 && cy1 > cy0) {
        for (uint32_t ty = (uint32_t)cy0 >> GARD_TILE_SHIFT;
             ty <= (uint32_t)(cy1 - 1) >> GARD_TILE_SHIFT; ty++) {
            for (uint32_t tx = (uint32_t)cx0 >> GARD_TILE_SHIFT;
                 tx <= (uint32_t)(cx1 - 1) >> GARD_TILE_SHIFT; tx++) {
                const uint16_t e = g->index[ty * g->tiles_x + tx];
                if (e < GARD_GRID_UNIFORM) {
                    return 0;
                }
                const uint8_t ev = gard_grid_uniform_value(g, e);
                if (have && ev != v) {
                    return 0;
                }
                v = ev;
                have = 1;
            }
        }
    }
    *value = v;
    return have;
}
