/*
 * gard_ievc.h — Implicit Euler Velocity Control (paper §5.1.2, Algorithms 1
 * and 4): the Motion Restriction Controller used by every mode.
 *
 * Given position P and desired velocity V, draw a circle of radius
 * r = |V| * lookahead around P, take the permitted cells on it as candidate
 * next positions, pick the one whose direction D is best aligned with V and
 * output max(V.D, 0) * D. IEVC steers; the stopping guard (gard_guard.h),
 * applied by the controller to its final command, makes the wall a wall.
 *
 * Decisions where the paper is silent (docs/algorithms.md has the why):
 *  - Radius: r = round(max(|V| * lookahead_s, |V|^2 / (2 brake_mm_s2)) / res)
 *    clamped to the ring cache's [r_min, r_max] (r_min >= 1, default 2), so
 *    a slow but moving end-effector still has a circle and nothing divides
 *    by zero. The braking term makes the circle reach at least the stopping
 *    distance at the drives' acceleration limit (brake_mm_s2 = a_max). The
 *    circle steers, so it must stay short on curves: a pursuit point R ahead
 *    on a circle of radius r cuts inside by about R^2 / (2 r).
 *    |V| below GARD_IEVC_SPEED_EPS_MM_S means "no motion requested".
 *  - Look-ahead: the paper's G_v is lookahead_s here (seconds); it must be
 *    several control periods (default 20 ms at 1 kHz) and sets the time
 *    constant with which an off-path error decays.
 *  - Search: candidates are visited in order of decreasing alignment, from
 *    V's direction outward, and the first permitted one is the paper's
 *    argmax (D is normalised, so V.D = |V| cos(angle)). Cost is the angular
 *    distance to the best candidate, not the ring size.
 *  - Open space (the candidate nearest V's direction is permitted, the
 *    permitted arc around it is an area's, and the handle is inside): V
 *    passes unchanged (FREE). Aiming at a discrete candidate there bent free
 *    motion by 25 degrees (the virtual mass carries each small bend on).
 *  - Candidates exist but none ahead (a wall head-on), the handle inside:
 *    output 0, BLOCKED, exactly the paper's max(maxProj, 0).
 *  - Outside, with a permitted neighbour (a breach, at most a cell or so):
 *    the output also moves back toward the permitted neighbour V re-enters
 *    (the one best aligned with V among those at most half a cell farther
 *    than the nearest: past a staircase corner, the way on) at
 *    recovery_speed_mm_s, whatever |V| (the handle returns without the
 *    user's help, never BLOCKED); nothing of the output leads farther out,
 *    and deeper than a quarter cell only its inward part counts.
 *  - Outside, no permitted neighbour (after an edit, a fault, power-up): the
 *    ring's candidates would be shortcuts through prohibited cells, so only
 *    the recovery search counts: the cached rings from the smallest up for
 *    the nearest permitted cell, toward it at recovery_speed_mm_s
 *    (RECOVERING); nothing within r_max: 0 and LOST (O(tiles) when the tile
 *    index shows nothing permitted within r_max). gard_ievc_step visits at
 *    most every cached ring point once (6568 points, ~0.4 M Cortex-M4F
 *    instructions for r_max 32: too much for one MCU tick);
 *    gard_ievc_step_search (the controller's) spreads the search over steps,
 *    GARD_IEVC_RECOVERY_POINTS points each, and once a whole search found
 *    nothing it stays LOST at O(1) a step while the query point stays within
 *    2 cells of where it searched and the view's grid is unchanged.
 *  - Variant GARD_IEVC_PAPER aims at the integer candidate offset from the
 *    current cell, as Algorithm 1; GARD_IEVC_SUBCELL (default) aims from
 *    the exact position at the candidate cell's centre.
 *  - centerline = GARD_IEVC_CENTERLINE_ON aims at the middle of the run of
 *    permitted ring points around the best candidate, where the circle
 *    crosses the band's centre line, instead of the band's edge; it keeps
 *    the best candidate when the aim at the middle is more than 60 degrees
 *    off V, when the run is longer than 16 ring points on a side (an area)
 *    and when it covers more than a quarter of the circle (the band is as
 *    wide as the circle: the middle lies sideways; pushes along 1 mm bands
 *    stalled there).
 *  - centerline = GARD_IEVC_CENTERLINE_PATH (Powered, the guided point): as
 *    ON, with the circle chosen for following a path (a floor of
 *    GARD_IEVC_PATH_MIN_*, grown until it crosses the band, shrunk until its
 *    chord is clear, the smallest one for the last of the way to a band's
 *    end, crossings gone straight through; see path_choice in gard_ievc.c),
 *    and `ahead` in the search state: where the band goes on.
 *
 * Memory: the ring cache (circleMap of Algorithm 4 for every radius) lives
 * in caller memory, gard_ring_cache_points() entries. No allocation.
 */
#ifndef GARD_IEVC_H
#define GARD_IEVC_H

#include <stddef.h>
#include <stdint.h>

#include "gard_grid.h"
#include "gard_map.h"

#define GARD_IEVC_SPEED_EPS_MM_S 1.0e-3f

/* Status flags reported by IEVC and the mode step (bit mask): one list, the
 * enum below and gard_flag_name() are made from it (pygard reads the names
 * through the binding). X(name, bit). */
#define GARD_FLAG_LIST(X)                                                         \
    X(OUTSIDE, 0)      /* current cell is not permitted */                       \
    X(BLOCKED, 1)      /* no permitted candidate ahead */                        \
    X(RECOVERING, 2)   /* moving back toward the permitted area */               \
    X(LOST, 3)         /* nothing permitted within reach */                      \
    X(SPEED_LIMIT, 4)  /* output scaled to the speed limit */                    \
    X(ACCEL_LIMIT, 5)  /* output change limited by acceleration */               \
    X(WORKSPACE, 6)    /* a workspace limit cut the output */                    \
    X(IN_ZONE, 7)      /* inside the spring (impedance) zone */                  \
    X(BAD_INPUT, 8)    /* inputs rejected, safe output given */                  \
    X(REVERSED, 9)     /* powered/guided path reversed at an end */              \
    X(VLP_WAITING, 10) /* virtual leading point waits for the user */            \
    X(FREE, 11)        /* open space: IEVC passed V unchanged */                 \
    X(SEARCHING, 12)   /* recovery search goes on next step */                   \
    X(GUARD, 13)       /* the stopping guard cut the speed (gard_guard.h) */

#define GARD_FLAG_ENUM_(name, bit) GARD_FLAG_##name = 1u << (bit),
enum { GARD_FLAG_LIST(GARD_FLAG_ENUM_) };
#undef GARD_FLAG_ENUM_

/* Name of flag bit `bit` (0..31) without the prefix ("OUTSIDE", ...); "?"
 * for a bit no flag uses. Never NULL. O(1). */
const char *gard_flag_name(uint32_t bit);

typedef enum { GARD_IEVC_SUBCELL = 0, GARD_IEVC_PAPER = 1 } gard_ievc_variant_t;

/* gard_ievc_params_t.centerline: off, on, or on for following a path (the
 * circle also grows until it crosses the band: Powered, the guided point). */
enum { GARD_IEVC_CENTERLINE_OFF = 0, GARD_IEVC_CENTERLINE_ON = 1, GARD_IEVC_CENTERLINE_PATH = 2 };

/* Following a path the circle is at least this big (or the cache's
 * largest): a smaller one inside a band sees the band's edges at angles that
 * swing with the handle's place in its cell, and the direction of travel
 * took those swings (a U-turn on a 1 mm band at 20 mm/s, measured); one that
 * reaches past a band's end cap sees nothing ahead there: a dead end. 6 cells,
 * not 4: on 1 mm cells the arcs of two bands crossing at 15-45 degrees stay
 * merged on a 4-cell circle until the handle is past the crossing
 * (docs/algorithms.md, "Following a path"). */
#define GARD_IEVC_PATH_MIN_CELLS 6u
#define GARD_IEVC_PATH_MIN_MM 2.0f

/* Following a path, "straight on" is the way the handle came: a point towed
 * this far behind it (mm; or the smallest path circle's radius if larger)
 * gives that direction, steady where the aim at a band of one or two cells
 * swings by up to 13 degrees per ring point (1 mm cells, measured), so the
 * side of a crossing at 15 degrees is told apart; short enough to lag a
 * 10 mm turn by under 24 degrees. */
#define GARD_IEVC_HEADING_MM 8.0f

typedef struct {
    int8_t dx, dy;   /* candidate offset, cells */
    uint16_t pa;     /* pseudo-angle of the offset, [0, 4) scaled to 16 bits: sort key */
} gard_ring_point_t; /* 4 bytes: radii 2..32 take 26 KB, 2..40 take 41 KB */

typedef struct {
    gard_ring_point_t *points; /* caller memory, sorted by pa within a ring */
    uint32_t *start;           /* ring r spans points[start[r-r_min] .. start[r-r_min+1]) */
    uint16_t r_min, r_max;
} gard_ring_cache_t;

/* Points needed for radii r_min..r_max (0 if out of range). O(r_max^2). */
size_t gard_ring_cache_points(uint32_t r_min, uint32_t r_max);

/*
 * Fill the ring cache. 1 <= r_min <= r_max <= GARD_RING_MAX_RADIUS;
 * capacity >= gard_ring_cache_points(); start_len >= r_max - r_min + 2.
 * O(r_max^2 log r_max), meant for start-up.
 */
gard_status_t gard_ring_cache_init(gard_ring_cache_t *c, uint32_t r_min, uint32_t r_max,
                                   gard_ring_point_t *points, size_t capacity,
                                   uint32_t *start, size_t start_len);

/*
 * What the IEVC treats as permitted: cell value v of `grid` at map cell
 * (x >> shift, y >> shift) is permitted when (uint8_t)(v - lo) < span.
 * The Motion Restriction Map itself is {grid, 0, lo 1, span 1}; the Spring
 * Force Map seen as a hard outer wall is {field, shift, 0, 255}.
 */
typedef struct {
    const gard_grid_t *grid;
    uint8_t shift, lo, span, outside;
} gard_view_t;

/* The view of a map: its permitted cells. */
gard_view_t gard_view_of_map(const gard_map_t *m);

static inline int gard_view_permitted(const gard_view_t *v, int32_t x, int32_t y)
{
    if (x < 0 || y < 0) {
        return (uint8_t)(v->outside - v->lo) < v->span;
    }
    const uint8_t c = gard_grid_get(v->grid, x >> v->shift, y >> v->shift, v->outside);
    return (uint8_t)(c - v->lo) < v->span;
}

typedef struct {
    float lookahead_s;          /* (0, 1]; circle radius = |V| * lookahead */
    float recovery_speed_mm_s;  /* [0, 1000]; speed cap while RECOVERING */
    float brake_mm_s2;          /* [0, 1e5]; deceleration for the braking radius, 0 = off */
    float wall_decel_mm_s2;     /* [0, 1e5]; the stopping guard's deceleration, 0 = off */
    uint32_t variant;           /* gard_ievc_variant_t */
    uint32_t centerline;        /* GARD_IEVC_CENTERLINE_*: aim at the middle of the permitted arc */
    float lag_s;                /* [0, 0.1]; the drives' lag the stopping guard allows for */
} gard_ievc_params_t;

/* Checks a parameter set: GARD_OK, EINVAL (NaN/NULL) or ERANGE. */
gard_status_t gard_ievc_params_check(const gard_ievc_params_t *p);

/*
 * One IEVC evaluation: p_mm position, v_mm_s desired velocity, geometry from
 * `map` (resolution, origin), permitted cells from `view`. Writes v_out_mm_s
 * and ORs GARD_FLAG_* into *flags. Pure: no state. Finite inputs required
 * (EINVAL otherwise, outputs untouched). Time: O(angle to the best
 * candidate) typical, O(ring) when blocked, O(all rings) when recovering.
 */
gard_status_t gard_ievc_step(const gard_ievc_params_t *params, const gard_ring_cache_t *rings,
                             const gard_map_t *map, const gard_view_t *view,
                             const float p_mm[2], const float v_mm_s[2], float v_out_mm_s[2],
                             uint32_t *flags);

/* What IEVC carries between steps for one query point (the handle, or the
 * guided leading point): the recovery search, and the last step's best
 * candidate. Zero it to start. */
typedef struct {
    int32_t cx, cy;   /* origin cell of an unfinished search */
    uint32_t next_r;  /* ring it resumes at (0: none) */
    uint32_t next_i;  /* ... and the point in that ring */
    int32_t best;     /* best point so far on that ring (-1: none) */
    float best_dot;
    uint32_t found_r; /* ring of the last find (0: none) */
    uint32_t gen;     /* the view grid's generation at that find */
    uint32_t has_dir; /* dir holds a find's direction */
    float dir[2];     /* unit direction to the last find */
    int32_t found_cell[2]; /* the last find (valid while found_r != 0) */
    uint32_t latch_len; /* in a crossing of a path: the band's run before it (0: not) */
    uint32_t has_ahead; /* ahead holds the last step's aim */
    float ahead[2];     /* unit direction of it: where the band goes on (a path's
                         * direction of travel; through a crossing, straight on) */
    float ahead_mm;     /* the radius of the circle it lies on, mm */
    uint32_t started;   /* a path's direction was taken (gard_ievc_path_start) */
    uint32_t has_lost;  /* a whole search around lost_cell found nothing ... */
    uint32_t lost_gen;  /* ... in this generation of the view's grid */
    int32_t lost_cell[2];
    uint32_t has_trail; /* trail holds the towed point (GARD_IEVC_HEADING_MM) */
    float trail[2];     /* ... in map cells: the handle came from there */
} gard_ievc_search_t;

/*
 * Where a path starts from p_mm when asked to go along dir (unit): the
 * direction to the permitted point of the smallest path circle (see
 * GARD_IEVC_PATH_MIN_*) nearest in angle to dir, at any angle — a path
 * asked to go across its band goes the nearer way along it, without first
 * finding nothing ahead and reversing. 1 and *out (unit) set; 0 and *out
 * unchanged when p_mm's cell is not permitted or that circle holds no
 * permitted point (the handle is off the path: recovery first; the walk
 * from off the band would look at the whole circle for nothing). Walks the
 * circle outward from dir: at most one lookup per ring point, none after
 * the first permitted one.
 */
int gard_ievc_path_start(const gard_ring_cache_t *rings, const gard_map_t *map,
                         const gard_view_t *view, const float p_mm[2], const float dir[2],
                         float out[2]);

/* Where a handle just outside, at (fx, fy) in map cells, goes back in: the
 * permitted cell among the 8 neighbours of its cell nearest to the point
 * (point to square) or, when it moves (v != 0), the one best aligned with
 * v among those at most half a cell farther (past a staircase corner the
 * way on, not the way back). 1 and *cell set, or 0 when no neighbour is
 * permitted. 8 lookups. */
int gard_ievc_reentry(const gard_view_t *view, float fx, float fy, float vx, float vy,
                      int32_t cell[2]);

/* Ring points one recovery step may visit: ~60 Cortex-M4F instructions
 * each, so 64 keep a recovering step near a normal one (docs/performance.md,
 * "Cortex-M4F"); all 6568 points of r 2..32 take 103 steps. */
#ifndef GARD_IEVC_RECOVERY_POINTS
#define GARD_IEVC_RECOVERY_POINTS 64u
#endif

/*
 * gard_ievc_step with a bounded recovery: a search that needs more than
 * GARD_IEVC_RECOVERY_POINTS ring points goes on at the next call and flags
 * SEARCHING; it keeps its origin cell while the handle stays within 2
 * cells of it (a held handle jitters), and the output aims from the
 * current position at the absolute cell found. Meanwhile the output keeps
 * to the last find's direction (RECOVERING) or, before any find, is 0
 * (BLOCKED). Once found, the next calls start one ring inside the find,
 * from r_min again when the view's grid changed (an edit may have put a
 * permitted cell nearer).
 * search == NULL: gard_ievc_step. Same errors.
 */
gard_status_t gard_ievc_step_search(const gard_ievc_params_t *params,
                                    const gard_ring_cache_t *rings, const gard_map_t *map,
                                    const gard_view_t *view, const float p_mm[2],
                                    const float v_mm_s[2], float v_out_mm_s[2],
                                    uint32_t *flags, gard_ievc_search_t *search);

#endif /* GARD_IEVC_H */
