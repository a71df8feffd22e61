/*
 * gard_spring.h — the Spring Force Map and the Impedance Controller (paper
 * §5.3, Eq. 4-5, Algorithm 3): a spring-damper zone of width zone_mm just
 * outside the permitted area of a Motion Restriction Map.
 *
 * The field stores, per field cell, the spring extension as a fraction of
 * the zone width, 0..255 (0 = inside the permitted area, 255 = at or beyond
 * the zone's outer edge). Force = k * zone_mm * frac along the negative
 * gradient. Two ways to build it (selectable, docs/algorithms.md compares
 * them):
 *  - GARD_SPRING_PAPER_CONV: the paper's. Expand the permitted area by a
 *    filled disc of radius zone/2 (convolve, threshold > 0), convolve with
 *    the same disc, normalise and flip (1 - conv). The zone sits between the
 *    original boundary and zone_mm outside it. Not exactly linear in 2D.
 *  - GARD_SPRING_DISTANCE (default): frac = min(d / zone, 1) with d the
 *    Euclidean distance to the nearest permitted cell: Hooke's law exactly,
 *    up to the 1/255 quantisation and the cell size.
 *
 * Ridges: where the zones of two walls meet inside a wall thinner than two
 * zones, the cells along the ridge (and their neighbours: three cells thick)
 * get 255, so the soft mode's keep set (field < 255) ends there and a handle
 * is not pulled through the wall by the other side's spring
 * (docs/algorithms.md, "Impedance controller").
 *
 * Resolution: a field cell is 2^shift map cells (the MCU uses a coarser
 * field than its map; the value is sampled with bilinear interpolation, so
 * force and direction are continuous). Storage: an 8-bit tiled grid
 * (gard_grid.h) in caller memory; mixed tiles only near boundaries.
 *
 * Updates: gard_spring_update() recomputes only the tiles within reach of
 * an edited map rectangle, so a map edit takes effect with its spring field
 * in the same call sequence. Scratch memory: gard_spring_scratch_bytes().
 * If the tile pool runs out during a build or update the field is marked
 * invalid (valid = 0) and GARD_ENOMEM returned; the soft-boundary mode then
 * refuses to run until a build succeeds.
 */
#ifndef GARD_SPRING_H
#define GARD_SPRING_H

#include <stddef.h>
#include <stdint.h>

#include "gard_grid.h"
#include "gard_ievc.h"
#include "gard_map.h"

typedef enum { GARD_SPRING_DISTANCE = 0, GARD_SPRING_PAPER_CONV = 1 } gard_spring_method_t;

typedef struct {
    gard_grid_t grid;    /* 8-bit cells: spring extension, 255 = full */
    uint32_t shift;      /* field cell = 2^shift map cells */
    uint32_t method;     /* gard_spring_method_t */
    float zone_mm;       /* impedance zone width L_max */
    float res_mm;        /* derived: map res * 2^shift */
    float inv_res;       /* derived */
    float origin_mm[2];  /* = the map's origin */
    int32_t zone_cells;  /* derived: ceil(zone / res) */
    int32_t valid;       /* 1 after a successful build */
    const gard_map_t *map; /* the map it was initialised for: the only one it serves */
} gard_spring_field_t;

/* Field cells along x and y for a map and shift (ceil). */
uint32_t gard_spring_field_side(uint32_t map_cells, uint32_t shift);

/* Scratch bytes a build/update needs at least (one tile at a time). */
size_t gard_spring_scratch_bytes(const gard_spring_field_t *f);

/* Scratch bytes to process runs of `tiles` neighbouring tiles at once: the
 * map window is shared, so builds get faster with more scratch (the host
 * gives a row of tiles; an MCU gives the minimum). */
size_t gard_spring_scratch_bytes_run(const gard_spring_field_t *f, uint32_t tiles);

/*
 * Initialise an empty (invalid) field for `map` (kept by pointer: building,
 * updating and attaching the field to a controller with any other map is
 * refused with GARD_EINVAL): shift in [0, 4], zone_mm
 * in (0, 500] and at most 250 field cells. Memory as gard_grid_init with
 * bits = 8 (1024 bytes per mixed tile) for a
 * gard_spring_field_side(w) x gard_spring_field_side(h) grid.
 */
gard_status_t gard_spring_init(gard_spring_field_t *f, const gard_map_t *map, uint32_t shift,
                               float zone_mm, uint32_t method, uint16_t *index,
                               size_t index_len, void *pool, size_t pool_bytes);

/* Build the whole field from the map. Time O(boundary tiles x window). */
gard_status_t gard_spring_build(gard_spring_field_t *f, const gard_map_t *map, void *scratch,
                                size_t scratch_bytes);

/*
 * Recompute the field around an edited rectangle of MAP cells (as reported
 * by the gard_map_* edit functions). Only valid fields can be updated
 * (ESTATE otherwise). Time O(tiles within zone of the rectangle x window).
 */
gard_status_t gard_spring_update(gard_spring_field_t *f, const gard_map_t *map,
                                 const gard_rect_t *touched, void *scratch,
                                 size_t scratch_bytes);

/*
 * Staged updates, for an MCU whose tick cannot absorb a whole update (a
 * 50 x 50 mm edit is ~3.4 M instructions on a Cortex-M4F, a full rebuild
 * ~26 M): a job records the field tiles to recompute and gard_spring_job_step
 * recomputes at most max_tiles of them per call (e.g. per control tick).
 * Until the job is done the tiles not yet recomputed keep their old values
 * (an edit's spring takes effect over a few ticks); after
 * gard_spring_job_rebuild (a new map) the field is invalid (valid = 0) until
 * the job completes, so the soft-boundary mode waits for it.
 * Memory: the job struct; scratch as for gard_spring_update.
 */
typedef struct {
    uint32_t t0[2], t1[2]; /* tile range [t0, t1) */
    uint32_t next[2];      /* next tile to recompute (x, y) */
    int32_t active;        /* 1 while tiles are left */
    int32_t full;          /* 1: a full rebuild (the field becomes valid at the end) */
} gard_spring_job_t;

/* Add the tiles an edit of map rectangle `touched` affects (the union's
 * bounding box with a pending job, restarted). O(1). */
gard_status_t gard_spring_job_add(gard_spring_job_t *job, const gard_spring_field_t *f,
                                  const gard_rect_t *touched);

/* Start a full rebuild: the field is cleared and invalid until the job ends. */
gard_status_t gard_spring_job_rebuild(gard_spring_job_t *job, gard_spring_field_t *f);

/* Recompute up to max_tiles (>= 1) tiles of the job. Returns the tiles left
 * (0: done or no job) or a negative error (the job is dropped; ENOMEM from
 * the pool marks the field invalid as gard_spring_update does). */
int32_t gard_spring_job_step(gard_spring_job_t *job, gard_spring_field_t *f,
                             const gard_map_t *map, void *scratch, size_t scratch_bytes,
                             uint32_t max_tiles);

/*
 * Bilinear sample at a workspace point: *frac in [0, 1] and its gradient
 * (per mm). Cells outside the field count as 255. O(1).
 */
void gard_spring_sample(const gard_spring_field_t *f, const float p_mm[2], float *frac,
                        float grad_per_mm[2]);

/* The field as an IEVC view: permitted = not beyond the zone's outer edge. */
gard_view_t gard_view_of_spring(const gard_spring_field_t *f);

typedef struct {
    float k_n_per_mm;        /* spring stiffness K_sp, [0, 100] */
    float c_n_s_per_mm;      /* damper along the spring direction, [0, 10] */
} gard_impedance_params_t;

gard_status_t gard_impedance_params_check(const gard_impedance_params_t *p);

/*
 * Impedance Controller (Algorithm 3): f_out = f_in + spring + damper.
 * spring = k * zone * frac * dir, dir = -grad / |grad|; damper =
 * -c (v_last . dir) dir (the paper's zeta_i with the sign that damps).
 * No force where frac = 0 or the gradient vanishes (plateau beyond the
 * zone). Sets GARD_FLAG_IN_ZONE when frac > 0. O(1).
 */
gard_status_t gard_impedance_step(const gard_impedance_params_t *p,
                                  const gard_spring_field_t *f, const float p_mm[2],
                                  const float v_last_mm_s[2], const float f_in_n[2],
                                  float f_out_n[2], float spring_n[2], uint32_t *flags);

#endif /* GARD_SPRING_H */
