/*
 * gard_grid.h — a tiled 2D grid of 1-bit or 8-bit cells in caller memory.
 *
 * Why tiles: the paper's 2200 x 1700 task space is 3.7 MB as a byte array and
 * a 0.25 mm map of the 650 x 550 mm workspace is 5.7 Mcells, far beyond the
 * 128 KB of an STM32F405. Real maps (a trajectory band, a range-of-motion
 * area, a maze) are uniform almost everywhere, so the grid is cut into
 * 32 x 32-cell tiles and a tile whose cells all hold one value is stored as
 * that value in its index entry, with no pixels at all. Only mixed tiles take
 * a slot from the caller's pool. One representation serves the host (a big
 * pool) and the MCU (a small one); lookups cost one index read and one
 * pixel read whatever the map looks like.
 *
 * Layout: row-major, row = y, cell (0,0) at the home corner. Index entry
 * e < GARD_GRID_UNIFORM is a pool slot; e >= GARD_GRID_UNIFORM is a uniform
 * tile of value (e & 0xFF). 1-bit tiles are 32 uint32_t rows (bit x of row y,
 * LSB = lowest x), 128 bytes; 8-bit tiles are 1024 bytes, row-major.
 *
 * Memory: index = gard_grid_index_len() uint16_t entries; pool = slots x
 * tile bytes, 4-byte aligned. Both are owned by the caller and must outlive
 * the grid. No function allocates.
 * Concurrency: none. Do not edit a grid while another context reads it.
 */
#ifndef GARD_GRID_H
#define GARD_GRID_H

#include <stddef.h>
#include <stdint.h>

#include "gard_config.h"
#include "gard_status.h"

#define GARD_TILE_SHIFT 5
#define GARD_TILE 32
#define GARD_GRID_UNIFORM 0xFF00u
#define GARD_GRID_MAX_SLOTS 0xFF00u
#define GARD_GRID_MAX_SIDE 65504 /* 2047 tiles */

typedef struct {
    uint16_t width;        /* cells */
    uint16_t height;       /* cells */
    uint16_t tiles_x;      /* derived: ceil(width / 32) */
    uint16_t tiles_y;      /* derived: ceil(height / 32) */
    uint8_t bits;          /* 1 or 8 */
    uint16_t tile_bytes;   /* derived: 128 or 1024 */
    uint16_t *index;       /* tiles_x * tiles_y entries, caller memory */
    uint8_t *pool;         /* slots * tile_bytes, caller memory, 4-aligned */
    uint16_t slots;        /* pool capacity in tiles */
    uint16_t used;         /* slots in use */
    uint16_t free_head;    /* head of the free-slot list, 0xFFFF = empty */
    uint32_t gen;          /* + 1 on every change of cell values (readers cache by it) */
} gard_grid_t;

/* Index entries needed for a width x height grid (0 if out of range). O(1). */
size_t gard_grid_index_len(uint32_t width, uint32_t height);

/* Bytes of one pool tile for a cell size of `bits` (1 or 8), 0 otherwise. */
size_t gard_grid_tile_bytes(uint32_t bits);

/*
 * Initialise a grid with every cell = fill (0/1 for 1-bit grids, 0..255 for
 * 8-bit). index_len must be >= gard_grid_index_len(width, height); pool may
 * be NULL when pool_bytes is 0 (an all-uniform grid that cannot be edited).
 * O(tiles). Errors: EINVAL (NULL, misaligned pool, bits not 1/8, fill out of
 * range), ERANGE (zero or too large size), ENOMEM (index too short).
 */
gard_status_t gard_grid_init(gard_grid_t *g, uint32_t width, uint32_t height,
                             uint32_t bits, uint16_t *index, size_t index_len,
                             void *pool, size_t pool_bytes, uint32_t fill);

/* Set every cell to fill and release every slot. O(tiles). */
gard_status_t gard_grid_clear(gard_grid_t *g, uint32_t fill);

/* Cell value; `outside` for coordinates beyond the grid. O(1), no checks on g. */
/* The value of uniform index entry e. 1-bit grids: bits 1..7 are the
 * painter's counting mark, invisible here so a reader may preempt a paint. */
static inline uint8_t gard_grid_uniform_value(const gard_grid_t *g, uint16_t e)
{
    return (uint8_t)(e & (g->bits == 1u ? 1u : 0xFFu));
}

static inline uint8_t gard_grid_get(const gard_grid_t *g, int32_t x, int32_t y,
                                    uint8_t outside)
{
    if ((uint32_t)x >= g->width || (uint32_t)y >= g->height) {
        return outside;
    }
    const uint16_t e = g->index[(uint32_t)(y >> GARD_TILE_SHIFT) * g->tiles_x +
                                (uint32_t)(x >> GARD_TILE_SHIFT)];
    if (e >= GARD_GRID_UNIFORM) {
        return gard_grid_uniform_value(g, e);
    }
    const uint8_t *t = g->pool + (size_t)e * g->tile_bytes;
    if (g->bits == 1) {
        const uint32_t *rows = (const uint32_t *)(const void *)t;
        return (uint8_t)((rows[y & (GARD_TILE - 1)] >> (x & (GARD_TILE - 1))) & 1u);
    }
    return t[((uint32_t)(y & (GARD_TILE - 1)) << GARD_TILE_SHIFT) +
             (uint32_t)(x & (GARD_TILE - 1))];
}

/*
 * A shape to paint, self-contained (no pointers into caller memory) so shapes
 * can be produced one at a time: span(shape, y, &x0, &x1) sets the half-open
 * cell range [x0, x1) of row y that the shape covers and returns 1, or
 * returns 0 when row y is not covered. Only rows y0..y1-1 are visited.
 * Shapes must be row-convex (one span per row); unions are painted as
 * several shapes.
 */
typedef struct gard_grid_shape gard_grid_shape_t;
typedef int (*gard_grid_span_fn)(const gard_grid_shape_t *shape, int32_t y, int32_t *x0,
                                 int32_t *x1);
struct gard_grid_shape {
    gard_grid_span_fn span;
    float p[6];     /* shape parameters, in cells, meaning set by span */
    int32_t y0, y1; /* rows the shape may touch */
};

/* Produces shape i of a sequence into *out; returns 0 to skip it. */
typedef int (*gard_grid_shape_at_fn)(const void *ctx, size_t i, gard_grid_shape_t *out);

/*
 * Paint `value` over the union of n shapes, atomically: the slots needed are
 * counted first and, if the pool cannot hold them, nothing changes (ENOMEM).
 * Tiles that end up uniform are returned to the pool. The count is exact per
 * tile for one shape and conservative for unions (a tile partially covered
 * by any shape counts as needing a slot, even if a later shape fills it).
 * Writes the touched cell rectangle to bbox (x0, y0, x1, y1; may be NULL).
 * 1-bit grids only. Time O(n x (rows x tiles per row) + cells / 32); shapes
 * are generated twice (count, then apply).
 */
gard_status_t gard_grid_paint(gard_grid_t *g, gard_grid_shape_at_fn shape_at,
                              const void *ctx, size_t n, uint32_t value, int32_t bbox[4]);

/*
 * Replace the whole content of a 1-bit grid from packed rows (bit x of row y
 * is bit (x & 7) of byte rows[y * stride + x / 8]). Atomic: ENOMEM if the
 * mixed tiles would not fit in the pool. O(cells / 8).
 */
gard_status_t gard_grid_load_bits(gard_grid_t *g, const uint8_t *rows, size_t stride);

/* Copy a 1-bit grid out to packed rows (same layout as load). O(cells / 8). */
gard_status_t gard_grid_store_bits(const gard_grid_t *g, uint8_t *rows, size_t stride);

/* Copy an 8-bit grid out to rows of bytes (out[y * stride + x]). O(cells). */
gard_status_t gard_grid_store_bytes(const gard_grid_t *g, uint8_t *out, size_t stride);

/*
 * Write one 32 x 32 tile of an 8-bit grid from cells (row r of the tile at
 * cells + r * stride, stride >= 32; cells beyond the grid edge are ignored).
 * A uniform tile frees its slot. ENOMEM (tile unchanged) if a slot is
 * needed and the pool is full.
 */
gard_status_t gard_grid_write_tile8(gard_grid_t *g, uint32_t tx, uint32_t ty,
                                    const uint8_t *cells, size_t stride);

/* Make tile (tx, ty) uniform = value, releasing its slot. O(1). */
gard_status_t gard_grid_fill_tile(gard_grid_t *g, uint32_t tx, uint32_t ty, uint32_t value);

/* 1 if every cell of the tile covering a cell range is uniform = value. */
int gard_grid_region_uniform(const gard_grid_t *g, int32_t x0, int32_t y0,
                             int32_t x1, int32_t y1, uint8_t outside, uint8_t *value);

#endif /* GARD_GRID_H */
