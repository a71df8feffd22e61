/*
 * test_core.c — C unit tests of c_core (run by ctest). Each test builds its
 * own maps in static buffers (no heap, as on the target).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "gard/gard.h"

static int failures;
static int checks;

#define CHECK(cond)                                                                \
    do {                                                                           \
        checks++;                                                                  \
        if (!(cond)) {                                                             \
            failures++;                                                            \
            printf("FAIL %s:%d: %s\n", __FILE__, __LINE__, #cond);                 \
        }                                                                          \
    } while (0)

#define W 256
#define H 192
#define RES 0.25f

/* The same tests run on the host and, built with GARD_TEST_SMALL_RAM, on a
 * Cortex-M4F with 128 KB of RAM (QEMU): only the buffer sizes differ. */
#ifdef GARD_TEST_SMALL_RAM
#define FIELD_TILES 32
#define SCRATCH_WORDS 12000
#define RING_MAX 14
#define RING_POINTS 1400
#else
#define FIELD_TILES ((W / 32) * (H / 32))
#define SCRATCH_WORDS 200000
#define RING_MAX 24
#define RING_POINTS 20000
#endif

static uint16_t map_index[(W / 32) * (H / 32)];
static uint32_t map_pool[(W / 32) * (H / 32) * 32];
static uint16_t field_index[(W / 32) * (H / 32)];
static uint32_t field_pool[FIELD_TILES * 256];
static uint32_t scratch[SCRATCH_WORDS];
static gard_ring_point_t ring_points[RING_POINTS];
static uint32_t ring_start[RING_MAX + 2];

static void make_map(gard_map_t *m, size_t pool_tiles)
{
    const gard_status_t st = gard_map_init(m, W, H, RES, 0.0f, 0.0f, map_index,
                                           sizeof map_index / sizeof map_index[0], map_pool,
                                           pool_tiles * 128u);
    CHECK(st == GARD_OK);
}

static int count_permitted(const gard_map_t *m)
{
    int n = 0;
    for (int y = 0; y < m->grid.height; y++) {
        for (int x = 0; x < m->grid.width; x++) {
            n += gard_grid_get(&m->grid, x, y, 0);
        }
    }
    return n;
}

static void test_grid_and_map(void)
{
    gard_map_t m;
    make_map(&m, 48);
    CHECK(count_permitted(&m) == 0);
    gard_rect_t r;
    /* A rectangle aligned to whole tiles needs no slot at all. */
    CHECK(gard_map_rect(&m, 0.0f, 0.0f, 16.0f, 8.0f, 1u, &r) == GARD_OK);
    CHECK(count_permitted(&m) == 64 * 32);
    CHECK(m.grid.used == 0);
    CHECK(r.x0 == 0 && r.y0 == 0 && r.x1 == 64 && r.y1 == 32);
    /* A disc: area close to pi r^2 in cells. */
    CHECK(gard_map_rect(&m, 0.0f, 0.0f, 64.0f, 48.0f, 0u, NULL) == GARD_OK);
    CHECK(m.grid.used == 0);
    CHECK(gard_map_disc(&m, 32.0f, 24.0f, 10.0f, 1u, &r) == GARD_OK);
    const double area = 3.14159265 * 40.0 * 40.0;
    CHECK(fabs(count_permitted(&m) - area) < 0.01 * area);
    CHECK(gard_map_permitted_at(&m, 32.0f, 24.0f));
    CHECK(!gard_map_permitted_at(&m, 32.0f, 34.5f));
    /* Bad arguments change nothing. */
    const int before = count_permitted(&m);
    CHECK(gard_map_disc(&m, NAN, 1.0f, 1.0f, 1u, NULL) == GARD_EINVAL);
    CHECK(gard_map_disc(&m, 1.0f, 1.0f, -1.0f, 1u, NULL) == GARD_ERANGE);
    CHECK(gard_map_disc(&m, 1.0f, 1.0f, 1.0f, 2u, NULL) == GARD_EINVAL);
    CHECK(gard_map_disc(NULL, 1.0f, 1.0f, 1.0f, 1u, NULL) == GARD_EINVAL);
    CHECK(count_permitted(&m) == before);

    /* Atomic ENOMEM: a pool of 2 slots cannot hold a disc over 4 tiles. */
    gard_map_t small;
    make_map(&small, 2);
    CHECK(gard_map_disc(&small, 16.0f, 16.0f, 4.0f, 1u, NULL) == GARD_ENOMEM);
    CHECK(count_permitted(&small) == 0);
    CHECK(small.grid.used == 0);
    CHECK(gard_map_disc(&small, 4.0f, 4.0f, 2.0f, 1u, NULL) == GARD_OK);
    CHECK(small.grid.used == 1);
    /* Erasing the disc returns the slot. */
    CHECK(gard_map_disc(&small, 4.0f, 4.0f, 2.5f, 0u, NULL) == GARD_OK);
    CHECK(small.grid.used == 0);

    /* Packed load/store round trip. */
    /* (the two row buffers live in the spring scratch, unused here) */
    uint8_t *rows = (uint8_t *)scratch;
    uint8_t *back = rows + H * (W / 8);
    for (int y = 0; y < H; y++) {
        for (int x = 0; x < W / 8; x++) {
            rows[y * (W / 8) + x] = (uint8_t)((x * 7 + y * 3) & 0xFF);
        }
    }
    make_map(&m, 48);
    CHECK(gard_grid_load_bits(&m.grid, rows, W / 8) == GARD_OK);
    CHECK(gard_grid_store_bits(&m.grid, back, W / 8) == GARD_OK);
    CHECK(memcmp(rows, back, (size_t)(H * (W / 8))) == 0);

    /* ROM fan: a square path fills the square. */
    make_map(&m, 48);
    const float sq[] = {10.0f, 10.0f, 30.0f, 10.0f, 30.0f, 30.0f, 10.0f, 30.0f};
    CHECK(gard_map_rom_fan(&m, sq, 4, 1u, &r) == GARD_OK);
    CHECK(abs(count_permitted(&m) - 80 * 80) <= 2 * 80);
    CHECK(gard_map_permitted_at(&m, 20.0f, 20.0f));
    CHECK(!gard_map_permitted_at(&m, 31.0f, 20.0f));
    CHECK(gard_map_rom_fan(&m, sq, 2, 1u, &r) == GARD_ERANGE);

    /* Polyline: every vertex lies on the painted band. */
    make_map(&m, 48);
    const float pl[] = {5.0f, 5.0f, 40.0f, 20.0f, 10.0f, 40.0f};
    CHECK(gard_map_polyline(&m, pl, 3, 1.0f, 1u, &r) == GARD_OK);
    CHECK(gard_map_permitted_at(&m, 5.0f, 5.0f));
    CHECK(gard_map_permitted_at(&m, 22.5f, 12.5f));
    CHECK(gard_map_permitted_at(&m, 25.0f, 30.0f));
    CHECK(!gard_map_permitted_at(&m, 20.0f, 30.0f));
}

/* Closed polygon fill (gard_map_polygon): non-convex, self-crossing,
 * atomic with an exact slot count, bad arguments change nothing. */
static void test_map_polygon(void)
{
    gard_map_t m;
    gard_rect_t r;
    const size_t sbytes = sizeof scratch;
    /* An L (non-convex): its notch is not granted, unlike the fan from P0. */
    const float ell[] = {10.0f, 10.0f, 50.0f, 10.0f, 50.0f, 20.0f, 20.0f, 20.0f, 20.0f, 40.0f, 10.0f, 40.0f};
    make_map(&m, 48);
    CHECK(gard_map_polygon(&m, ell, 6, 1u, scratch, sbytes, &r) == GARD_OK);
    const int l_cells = count_permitted(&m);
    CHECK(l_cells == 160 * 40 + 40 * 80); /* (40 x 10 + 10 x 20) mm^2 of 0.25 mm cells */
    CHECK(gard_map_permitted_at(&m, 15.0f, 35.0f) && gard_map_permitted_at(&m, 45.0f, 15.0f));
    CHECK(!gard_map_permitted_at(&m, 30.0f, 30.0f)); /* the notch */
    CHECK(r.x0 == 40 && r.y0 == 40 && r.x1 == 200 && r.y1 == 160);
    gard_map_t fan;
    make_map(&fan, 48);
    const float ell_from_tip[] = {50.0f, 20.0f, 20.0f, 20.0f, 20.0f, 40.0f, 10.0f, 40.0f,
                                  10.0f, 10.0f, 50.0f, 10.0f};
    CHECK(gard_map_rom_fan(&fan, ell_from_tip, 6, 1u, NULL) == GARD_OK);
    CHECK(gard_map_permitted_at(&fan, 30.0f, 30.0f)); /* the fan from (50, 20) fills the notch */
    /* Any start, either direction: the same cells. */
    make_map(&m, 48);
    CHECK(gard_map_polygon(&m, ell_from_tip, 6, 1u, scratch, sbytes, NULL) == GARD_OK);
    CHECK(count_permitted(&m) == l_cells && !gard_map_permitted_at(&m, 35.0f, 30.0f));
    /* Nonzero winding: a square traced twice is filled, and a second loop
     * inside the first (same direction) does not punch a hole. */
    const float twice[] = {10.0f, 10.0f, 30.0f, 10.0f, 30.0f, 30.0f, 10.0f, 30.0f,
                           10.0f, 10.0f, 30.0f, 10.0f, 30.0f, 30.0f, 10.0f, 30.0f};
    make_map(&m, 48);
    CHECK(gard_map_polygon(&m, twice, 8, 1u, scratch, sbytes, NULL) == GARD_OK);
    CHECK(count_permitted(&m) == 80 * 80 && gard_map_permitted_at(&m, 20.0f, 20.0f));
    /* Atomic, exact count: from empty the L leaves exactly these tiles mixed. */
    make_map(&m, 48);
    CHECK(gard_map_polygon(&m, ell, 6, 1u, scratch, sbytes, NULL) == GARD_OK);
    const uint16_t need = m.grid.used;
    gard_map_t small;
    make_map(&small, need - 1u);
    CHECK(gard_map_polygon(&small, ell, 6, 1u, scratch, sbytes, NULL) == GARD_ENOMEM);
    CHECK(count_permitted(&small) == 0 && small.grid.used == 0);
    make_map(&small, need);
    CHECK(gard_map_polygon(&small, ell, 6, 1u, scratch, sbytes, NULL) == GARD_OK);
    CHECK(count_permitted(&small) == l_cells && small.grid.used == need);
    /* A square over whole tiles (8 mm = 32 cells) needs no slot at all. */
    const float tiles[] = {8.0f, 8.0f, 40.0f, 8.0f, 40.0f, 32.0f, 8.0f, 32.0f};
    make_map(&small, 0);
    CHECK(gard_map_polygon(&small, tiles, 4, 1u, scratch, sbytes, NULL) == GARD_OK);
    CHECK(count_permitted(&small) == 128 * 96 && small.grid.used == 0);
    /* Erasing gives the slots back. */
    make_map(&m, 48);
    CHECK(gard_map_polygon(&m, ell, 6, 1u, scratch, sbytes, NULL) == GARD_OK);
    CHECK(gard_map_polygon(&m, ell, 6, 0u, scratch, sbytes, NULL) == GARD_OK);
    CHECK(count_permitted(&m) == 0 && m.grid.used == 0);
    /* Bad arguments: status, nothing changed. */
    CHECK(gard_map_polygon(&m, ell, 6, 1u, scratch, sbytes, NULL) == GARD_OK);
    const float nan_pt[] = {10.0f, 10.0f, NAN, 10.0f, 20.0f, 20.0f};
    const float far_pt[] = {10.0f, 10.0f, 3.0e5f, 10.0f, 20.0f, 20.0f}; /* 1.2e6 cells away */
    CHECK(gard_map_polygon(&m, ell, 2, 1u, scratch, sbytes, NULL) == GARD_ERANGE);
    CHECK(gard_map_polygon(&m, ell, 65536, 1u, scratch, sbytes, NULL) == GARD_ERANGE);
    CHECK(gard_map_polygon(&m, nan_pt, 3, 1u, scratch, sbytes, NULL) == GARD_EINVAL);
    CHECK(gard_map_polygon(&m, far_pt, 3, 1u, scratch, sbytes, NULL) == GARD_ERANGE);
    CHECK(gard_map_polygon(&m, ell, 6, 2u, scratch, sbytes, NULL) == GARD_EINVAL);
    CHECK(gard_map_polygon(&m, NULL, 6, 1u, scratch, sbytes, NULL) == GARD_EINVAL);
    CHECK(gard_map_polygon(&m, ell, 6, 1u, NULL, sbytes, NULL) == GARD_EINVAL);
    CHECK(gard_map_polygon(&m, ell, 6, 1u, (uint8_t *)scratch + 1, sbytes - 4u, NULL) == GARD_EINVAL);
    CHECK(gard_map_polygon(&m, ell, 6, 1u, scratch, gard_map_polygon_scratch_bytes(6) - 1u, NULL) ==
          GARD_ENOMEM);
    CHECK(gard_map_polygon(NULL, ell, 6, 1u, scratch, sbytes, NULL) == GARD_EINVAL);
    CHECK(gard_map_polygon_scratch_bytes(2) == 0u);
    CHECK(count_permitted(&m) == l_cells);
    /* Entirely outside the grid: nothing to do, an empty touched rectangle. */
    const float away[] = {-50.0f, -50.0f, -40.0f, -50.0f, -40.0f, -40.0f};
    CHECK(gard_map_polygon(&m, away, 3, 1u, scratch, sbytes, &r) == GARD_OK);
    CHECK(r.x0 == r.x1 && count_permitted(&m) == l_cells);
}

static void make_rings(gard_ring_cache_t *rc, uint32_t r_max)
{
    CHECK(gard_ring_cache_points(2, r_max) <= sizeof ring_points / sizeof ring_points[0]);
    CHECK(gard_ring_cache_init(rc, 2, r_max, ring_points, sizeof ring_points / sizeof ring_points[0],
                               ring_start, sizeof ring_start / sizeof ring_start[0]) == GARD_OK);
}

static void test_ievc(void)
{
    gard_map_t m;
    gard_ring_cache_t rc;
    make_map(&m, 48);
    make_rings(&rc, RING_MAX);
    /* A horizontal band y in [20, 21] mm. */
    CHECK(gard_map_rect(&m, 2.0f, 20.0f, 62.0f, 21.0f, 1u, NULL) == GARD_OK);
    const gard_view_t view = gard_view_of_map(&m);
    const gard_ievc_params_t prm = {0.02f, 10.0f, 0.0f, 0.0f, GARD_IEVC_SUBCELL, 0u, 0.0f};
    float out[2];
    uint32_t flags = 0;
    /* Along the band, slightly diagonal: output bends onto the band, no faster. */
    const float p[2] = {30.0f, 20.5f};
    const float v[2] = {100.0f, 30.0f};
    CHECK(gard_ievc_step(&prm, &rc, &m, &view, p, v, out, &flags) == GARD_OK);
    CHECK(flags == 0u);
    CHECK(out[0] > 90.0f);
    CHECK(fabsf(out[1]) < 0.25f * out[0]);
    CHECK(hypotf(out[0], out[1]) <= hypotf(v[0], v[1]) + 1e-3f);
    /* Head-on into the wall from the band's top row: blocked, zero. */
    const float v2[2] = {0.0f, 50.0f};
    const float top[2] = {30.0f, 20.9f};
    flags = 0;
    CHECK(gard_ievc_step(&prm, &rc, &m, &view, top, v2, out, &flags) == GARD_OK);
    CHECK(out[0] == 0.0f && out[1] == 0.0f);
    CHECK(flags & GARD_FLAG_BLOCKED);
    /* Far outside: recovery toward the band at the recovery speed. */
    const float far[2] = {30.0f, 24.0f};
    const float v3[2] = {40.0f, 0.0f};
    flags = 0;
    CHECK(gard_ievc_step(&prm, &rc, &m, &view, far, v3, out, &flags) == GARD_OK);
    CHECK(flags & GARD_FLAG_RECOVERING);
    CHECK(flags & GARD_FLAG_OUTSIDE);
    CHECK(out[1] < 0.0f);
    CHECK(fabsf(hypotf(out[0], out[1]) - 10.0f) < 1e-3f);
    /* Nothing within reach: lost, zero. */
    const float lost[2] = {30.0f, 45.0f};
    flags = 0;
    CHECK(gard_ievc_step(&prm, &rc, &m, &view, lost, v3, out, &flags) == GARD_OK);
    CHECK(flags & GARD_FLAG_LOST);
    CHECK(out[0] == 0.0f && out[1] == 0.0f);
    /* Bad input: EINVAL, output untouched. */
    const float bad[2] = {NAN, 1.0f};
    out[0] = 123.0f;
    CHECK(gard_ievc_step(&prm, &rc, &m, &view, bad, v3, out, &flags) == GARD_EINVAL);
    CHECK(out[0] == 123.0f);
}

/* The controller's recovery search is spread over steps (at most
 * GARD_IEVC_RECOVERY_POINTS ring points each, so an MCU tick stays short)
 * and ends where the unbounded search does. */
static void test_ievc_bounded_recovery(void)
{
    gard_map_t m;
    gard_ring_cache_t rc;
    make_map(&m, 48);
    make_rings(&rc, RING_MAX);
    CHECK(gard_map_rect(&m, 2.0f, 20.0f, 62.0f, 21.0f, 1u, NULL) == GARD_OK);
    const gard_view_t view = gard_view_of_map(&m);
    const gard_ievc_params_t prm = {0.02f, 10.0f, 0.0f, 0.0f, GARD_IEVC_SUBCELL, 0u, 0.0f};
    const float v[2] = {40.0f, 0.0f};
    float ref[2];
    float out[2];
    uint32_t flags = 0;
    /* 3 mm above the band: ~960 ring points to the find */
    const float far[2] = {30.0f, 24.0f};
    CHECK(gard_ievc_step(&prm, &rc, &m, &view, far, v, ref, &flags) == GARD_OK);
    CHECK(flags & GARD_FLAG_RECOVERING);
    gard_ievc_search_t search = {0};
    int calls = 0;
    do {
        flags = 0;
        CHECK(gard_ievc_step_search(&prm, &rc, &m, &view, far, v, out, &flags, &search) ==
              GARD_OK);
        calls++;
        if (!(flags & GARD_FLAG_RECOVERING)) {
            CHECK(flags & GARD_FLAG_SEARCHING);
            CHECK(flags & GARD_FLAG_BLOCKED);
            CHECK(out[0] == 0.0f && out[1] == 0.0f);
        }
    } while (!(flags & GARD_FLAG_RECOVERING) && calls < 100);
    CHECK(calls >= 3);
    CHECK(!(flags & GARD_FLAG_SEARCHING));
    CHECK(out[0] == ref[0] && out[1] == ref[1]);
    /* tracking: the next steps start one ring inside the find and keep to
     * its direction while a ring pair outgrows the budget */
    for (int k = 0; k < 3; k++) {
        flags = 0;
        CHECK(gard_ievc_step_search(&prm, &rc, &m, &view, far, v, out, &flags, &search) ==
              GARD_OK);
        CHECK(flags & GARD_FLAG_RECOVERING);
        CHECK(out[0] == ref[0] && out[1] == ref[1]);
    }
    /* A held handle jitters between two cells: the search keeps its origin
     * and still ends (before: it restarted at every change of cell). */
    {
        const float p0[2] = {30.0f, 24.0f};
        const float p1[2] = {30.26f, 24.0f}; /* the next cell over */
        search = (gard_ievc_search_t){0};
        calls = 0;
        do {
            flags = 0;
            CHECK(gard_ievc_step_search(&prm, &rc, &m, &view, (calls & 1) ? p1 : p0, v, out,
                                        &flags, &search) == GARD_OK);
            calls++;
        } while (!(flags & GARD_FLAG_RECOVERING) && calls < 200);
        CHECK(calls < 40);
        CHECK(out[1] < 0.0f); /* toward the band below */
    }
    /* After a find, the map gets a permitted spot nearer than the band: the
     * search starts from the smallest ring again and turns to it, as the
     * unbounded search does. */
    {
        float near_ref[2];
        search = (gard_ievc_search_t){0};
        calls = 0;
        do {
            flags = 0;
            (void)gard_ievc_step_search(&prm, &rc, &m, &view, far, v, out, &flags, &search);
            calls++;
        } while (!(flags & GARD_FLAG_RECOVERING) && calls < 100);
        CHECK(out[1] < 0.0f);
        CHECK(gard_map_disc(&m, 30.0f, 25.2f, 0.3f, 1u, NULL) == GARD_OK); /* 1.2 mm above */
        flags = 0;
        CHECK(gard_ievc_step(&prm, &rc, &m, &view, far, v, near_ref, &flags) == GARD_OK);
        CHECK(near_ref[1] > 0.0f);
        for (calls = 0; calls < 100; calls++) {
            flags = 0;
            (void)gard_ievc_step_search(&prm, &rc, &m, &view, far, v, out, &flags, &search);
            if ((flags & GARD_FLAG_RECOVERING) && !(flags & GARD_FLAG_SEARCHING)) {
                break;
            }
        }
        CHECK(out[0] == near_ref[0] && out[1] == near_ref[1]);
        CHECK(gard_map_disc(&m, 30.0f, 25.2f, 0.3f, 0u, NULL) == GARD_OK); /* as before */
    }
    /* Nothing permitted in the tiles around: LOST at once, from the index. */
    const float empty[2] = {30.0f, 45.0f};
    search = (gard_ievc_search_t){0};
    flags = 0;
    CHECK(gard_ievc_step_search(&prm, &rc, &m, &view, empty, v, out, &flags, &search) ==
          GARD_OK);
    CHECK(flags & GARD_FLAG_LOST);
    /* Mixed tiles but nothing within r_max: LOST after a bounded search. */
    const float beyond[2] = {30.0f, (84.0f + (float)RING_MAX + 1.5f) * RES};
    flags = 0;
    CHECK(gard_ievc_step(&prm, &rc, &m, &view, beyond, v, out, &flags) == GARD_OK);
    CHECK(flags & GARD_FLAG_LOST);
    search = (gard_ievc_search_t){0};
    calls = 0;
    do {
        flags = 0;
        CHECK(gard_ievc_step_search(&prm, &rc, &m, &view, beyond, v, out, &flags, &search) ==
              GARD_OK);
        calls++;
        CHECK(out[0] == 0.0f && out[1] == 0.0f);
    } while (!(flags & GARD_FLAG_LOST) && calls < 100);
    CHECK(calls >= 2 && calls < 100);
}

static void test_admittance(void)
{
    gard_admittance_t a;
    gard_admittance_reset(&a);
    const gard_admittance_params_t p = {10.0f, 0.0f, 0.0f};
    const float f[2] = {10.0f, 0.0f};
    float v[2];
    /* F/m = 1 m/s^2 = 1000 mm/s^2: after 1 s of ticks, ~1000 mm/s (Tustin
     * averages the first sample with zero). */
    for (int i = 0; i < 1000; i++) {
        CHECK(gard_admittance_step(&a, &p, f, 0.001f, v) == GARD_OK);
    }
    CHECK(fabsf(v[0] - 999.5f) < 0.5f);
    CHECK(v[1] == 0.0f);
    /* Friction: zero force decays to exactly zero, never reverses. */
    const gard_admittance_params_t pf = {10.0f, 0.0f, 0.1f};
    const float zero[2] = {0.0f, 0.0f};
    float prev = v[0];
    int rest = 0;
    for (int i = 0; i < 2000; i++) {
        CHECK(gard_admittance_step(&a, &pf, zero, 0.001f, v) == GARD_OK);
        CHECK(v[0] >= 0.0f && v[0] <= prev);
        prev = v[0];
        rest |= v[0] == 0.0f;
    }
    CHECK(rest);
    /* Invalid: state unchanged. */
    const gard_admittance_t saved = a;
    const float nanf2[2] = {NAN, 0.0f};
    CHECK(gard_admittance_step(&a, &pf, nanf2, 0.001f, v) == GARD_EINVAL);
    CHECK(gard_admittance_step(&a, &pf, zero, 0.0f, v) == GARD_ERANGE);
    CHECK(memcmp(&saved, &a, sizeof a) == 0);
}

/* FNV-1a over bytes: golden values must match between host and target. */
static uint32_t fnv(uint32_t h, const void *data, size_t n)
{
    const uint8_t *p = (const uint8_t *)data;
    for (size_t i = 0; i < n; i++) {
        h = (h ^ p[i]) * 16777619u;
    }
    return h;
}

static uint32_t field_hash(const gard_spring_field_t *f)
{
    uint32_t h = 2166136261u;
    for (int y = 0; y < f->grid.height; y++) {
        for (int x = 0; x < f->grid.width; x++) {
            const uint8_t v = gard_grid_get(&f->grid, x, y, 0);
            h = fnv(h, &v, 1);
        }
    }
    return h;
}

static void test_spring(void)
{
    gard_map_t m;
    make_map(&m, 48);
    CHECK(gard_map_rect(&m, 0.0f, 20.0f, 64.0f, 22.0f, 1u, NULL) == GARD_OK);
    for (uint32_t method = 0; method <= 1u; method++) {
        gard_spring_field_t f;
        CHECK(gard_spring_init(&f, &m, 0, 6.0f, method, field_index,
                               sizeof field_index / sizeof field_index[0], field_pool,
                               sizeof field_pool) == GARD_OK);
        CHECK(gard_spring_scratch_bytes(&f) <= sizeof scratch);
        if (method == 0u) { /* the constant static buffers are sized with */
            CHECK(gard_spring_scratch_bytes(&f) ==
                  GARD_SPRING_SCRATCH_BYTES((uint32_t)f.zone_cells));
        }
        CHECK(gard_spring_build(&f, &m, scratch, sizeof scratch) == GARD_OK);
        CHECK(f.valid == 1);
        float frac;
        float g[2];
        float prev = -1.0f;
        for (float y = 22.2f; y < 27.5f; y += 0.25f) {
            const float p[2] = {32.0f, y};
            gard_spring_sample(&f, p, &frac, g);
            CHECK(frac >= prev);
            CHECK(g[1] >= 0.0f);
            prev = frac;
        }
        const float inside[2] = {32.0f, 21.0f};
        gard_spring_sample(&f, inside, &frac, g);
        CHECK(frac == 0.0f);
        const float beyond[2] = {32.0f, 30.0f};
        gard_spring_sample(&f, beyond, &frac, g);
        CHECK(frac == 1.0f);
        /* Edit + local update equals a full rebuild. */
        gard_rect_t r;
        CHECK(gard_map_disc(&m, 40.0f, 32.0f, 3.0f, 1u, &r) == GARD_OK);
        CHECK(gard_spring_update(&f, &m, &r, scratch, sizeof scratch) == GARD_OK);
        /* Compare via a hash of every cell (a copy would not fit the
         * target's RAM). */
        const uint32_t h1 = field_hash(&f);
        CHECK(gard_spring_build(&f, &m, scratch, sizeof scratch) == GARD_OK);
        CHECK(field_hash(&f) == h1);
        /* Staged: the same edit recomputed a few tiles per step gives the
         * same field; a staged full rebuild gives the built field and is
         * invalid until it ends. */
        gard_spring_job_t job = {{0u, 0u}, {0u, 0u}, {0u, 0u}, 0, 0};
        CHECK(gard_map_disc(&m, 20.0f, 24.0f, 1.5f, 1u, &r) == GARD_OK);
        CHECK(gard_spring_job_add(&job, &f, &r) == GARD_OK);
        CHECK(gard_map_disc(&m, 50.0f, 18.0f, 1.5f, 1u, &r) == GARD_OK);
        CHECK(gard_spring_job_add(&job, &f, &r) == GARD_OK);
        int32_t left;
        int steps = 0;
        while ((left = gard_spring_job_step(&job, &f, &m, scratch, sizeof scratch, 3u)) > 0) {
            steps++;
        }
        CHECK(left == 0 && steps > 1);
        const uint32_t staged = field_hash(&f);
        CHECK(gard_spring_build(&f, &m, scratch, sizeof scratch) == GARD_OK);
        CHECK(field_hash(&f) == staged);
        CHECK(gard_spring_job_rebuild(&job, &f) == GARD_OK);
        CHECK(f.valid == 0);
        while ((left = gard_spring_job_step(&job, &f, &m, scratch, sizeof scratch, 5u)) > 0) {
            CHECK(f.valid == 0);
        }
        CHECK(left == 0 && f.valid == 1);
        CHECK(field_hash(&f) == staged);
        CHECK(gard_spring_job_step(&job, &f, &m, scratch, sizeof scratch, 0u) == GARD_EINVAL);
        CHECK(gard_map_disc(&m, 20.0f, 24.0f, 1.5f, 0u, NULL) == GARD_OK);
        CHECK(gard_map_disc(&m, 50.0f, 18.0f, 1.5f, 0u, NULL) == GARD_OK);
        CHECK(gard_map_disc(&m, 40.0f, 32.0f, 3.0f, 0u, NULL) == GARD_OK);
    }
}

static void test_ctrl(void)
{
    gard_map_t m;
    gard_ring_cache_t rc;
    make_map(&m, 48);
    make_rings(&rc, RING_MAX);
    CHECK(gard_map_rect(&m, 2.0f, 20.0f, 62.0f, 21.0f, 1u, NULL) == GARD_OK);
    gard_ctrl_params_t p;
    gard_ctrl_default_params(&p);
    p.path_speed_mm_s = 50.0f;
    gard_ctrl_t c;
    CHECK(gard_ctrl_init(&c, &p, &m, NULL, &rc) == GARD_OK);
    const float start[2] = {10.0f, 20.5f};
    CHECK(gard_ctrl_set_mode(&c, GARD_MODE_AAN_SOFT, start) == GARD_ESTATE);
    CHECK(gard_ctrl_set_mode(&c, GARD_MODE_POWERED, start) == GARD_OK);
    gard_plant_t plant;
    gard_plant_default(&plant, start[0], start[1]);
    size_t done = 0;
    float pos[2000 * 2];
    gard_trace_t tr = {pos, NULL, NULL, NULL, NULL, NULL};
    CHECK(gard_sim_run(&c, &plant, NULL, 2000, 0.001f, &tr, &done) == GARD_OK);
    CHECK(done == 2000u);
    float max_dev = 0.0f;
    float max_x = 0.0f;
    for (size_t i = 0; i < done; i++) {
        const float dev = fabsf(pos[2 * i + 1] - 20.5f);
        max_dev = dev > max_dev ? dev : max_dev;
        max_x = pos[2 * i] > max_x ? pos[2 * i] : max_x;
    }
    CHECK(max_dev <= 0.5f + 0.1f); /* at most 0.1 mm outside the 1 mm band, at the reversal */
    CHECK(max_x > 55.0f); /* reached the far end, and turned back */
    CHECK(plant.pos_mm[0] < max_x);
    /* Powered, the handle 3 mm off the band: the recovery search takes
     * several steps; while it goes on the path does not reverse (before:
     * the BLOCKED of an unfinished search read as a dead end). */
    {
        gard_ctrl_t r;
        const float off[2] = {30.0f, 24.0f};
        gard_ctrl_input_t ri = {{off[0], off[1]}, {0.0f, 0.0f}, {0.0f, 0.0f}, 0.001f};
        gard_ctrl_output_t ro;
        int searching = 0, recovering = 0;
        CHECK(gard_ctrl_init(&r, &p, &m, NULL, &rc) == GARD_OK);
        CHECK(gard_ctrl_set_mode(&r, GARD_MODE_POWERED, off) == GARD_OK);
        for (int i = 0; i < 60 && !recovering; i++) {
            CHECK(gard_ctrl_step(&r, &ri, &ro) == GARD_OK);
            if (ro.flags & GARD_FLAG_SEARCHING) {
                searching++;
                CHECK(!(ro.flags & GARD_FLAG_REVERSED));
            }
            recovering = (ro.flags & GARD_FLAG_RECOVERING) != 0u;
        }
        CHECK(searching >= 2);
        CHECK(recovering);
        CHECK(ro.v_mm_s[1] < 0.0f); /* toward the band */
    }
    /* Garbage input: EINVAL, finite output within limits, and nothing changed
     * but the command, which is the last one braked at a_max. */
    gard_ctrl_t saved = c;
    gard_ctrl_input_t in = {{NAN, 1.0f}, {0.0f, 0.0f}, {1e30f, -1e30f}, 0.001f};
    gard_ctrl_output_t out;
    CHECK(gard_ctrl_step(&c, &in, &out) == GARD_EINVAL);
    CHECK(out.flags & GARD_FLAG_BAD_INPUT);
    CHECK(isfinite(out.v_mm_s[0]) && isfinite(out.v_mm_s[1]));
    CHECK(hypotf(out.v_mm_s[0], out.v_mm_s[1]) <= p.v_max_mm_s);
    for (int i = 0; i < 2; i++) {
        CHECK(fabsf(out.v_mm_s[i]) <= fabsf(saved.v_cmd_mm_s[i]));
        saved.v_cmd_mm_s[i] = saved.adm.v_mm_s[i] = out.v_mm_s[i];
    }
    CHECK(memcmp(&saved, &c, sizeof c) == 0);
    in.pos_mm[0] = 10.0f;
    in.dt_s = -1.0f;
    CHECK(gard_ctrl_step(&c, &in, &out) == GARD_EINVAL);
    /* Huge but finite force in transparent mode: output bounded. */
    CHECK(gard_ctrl_set_mode(&c, GARD_MODE_TRANSPARENT, start) == GARD_OK);
    in.pos_mm[0] = 10.0f;
    in.dt_s = 0.001f;
    for (int i = 0; i < 100; i++) {
        const float prev[2] = {c.v_cmd_mm_s[0], c.v_cmd_mm_s[1]};
        CHECK(gard_ctrl_step(&c, &in, &out) == GARD_OK);
        CHECK(isfinite(out.v_mm_s[0]) && isfinite(out.v_mm_s[1]));
        CHECK(hypotf(out.v_mm_s[0], out.v_mm_s[1]) <= p.v_max_mm_s * 1.0001f);
        CHECK(fabsf(out.v_mm_s[0] - prev[0]) <= p.a_max_mm_s2 * 0.001f * 1.0001f);
    }
    /* Parameter checks. */
    gard_ctrl_params_t bad = p;
    bad.v_max_mm_s = NAN;
    CHECK(gard_ctrl_set_params(&c, &bad) == GARD_EINVAL);
    bad = p;
    bad.path_speed_mm_s = 2000.0f;
    CHECK(gard_ctrl_set_params(&c, &bad) == GARD_ERANGE);
    CHECK(gard_ctrl_set_mode(&c, 99u, start) == GARD_ERANGE);
}

/*
 * Golden vectors: every mode for 3000 ticks on a fixed map with a hand that
 * circles (a rotation recurrence: no libm, so host and target compute the
 * same floats), hashed bit for bit. The host and the Cortex-M4F must print
 * the same lines (tests/test_target.py compares them).
 */
static void golden(void)
{
    gard_map_t m;
    gard_ring_cache_t rc;
    make_map(&m, 48);
    make_rings(&rc, 14); /* the same on host and target: it shapes the result */
    const float band[] = {8.0f, 24.0f, 56.0f, 24.0f, 56.0f, 40.0f, 8.0f, 40.0f, 8.0f, 24.0f};
    CHECK(gard_map_polyline(&m, band, 5, 1.0f, 1u, NULL) == GARD_OK);
    gard_spring_field_t f;
    CHECK(gard_spring_init(&f, &m, 1, 4.0f, GARD_SPRING_DISTANCE, field_index,
                           sizeof field_index / sizeof field_index[0], field_pool,
                           sizeof field_pool) == GARD_OK);
    CHECK(gard_spring_build(&f, &m, scratch, sizeof scratch) == GARD_OK);
    printf("golden field %08lx\n", (unsigned long)field_hash(&f));
    enum { CHUNK = 100, TICKS = 3000 };
    static float target[CHUNK * 2];
    static float pos[CHUNK * 2];
    static float cmd[CHUNK * 2];
    const float cs = 0.99978068f; /* cos, sin of 2 pi / 3000 */
    const float sn = 0.02094242f;
    for (uint32_t mode = 1; mode < GARD_MODE_COUNT; mode++) {
        gard_ctrl_params_t p;
        gard_ctrl_default_params(&p);
        p.path_speed_mm_s = 60.0f;
        p.admittance.mass_kg = 2.0f;
        gard_ctrl_t c;
        CHECK(gard_ctrl_init(&c, &p, &m, &f, &rc) == GARD_OK);
        const float start[2] = {44.0f, 24.0f};
        CHECK(gard_ctrl_set_mode(&c, mode, start) == GARD_OK);
        gard_plant_t plant;
        gard_plant_default(&plant, start[0], start[1]);
        const gard_hand_t hand = {target, NULL, 0.3f, 0.0f, 30.0f};
        gard_trace_t tr = {pos, NULL, cmd, NULL, NULL, NULL};
        uint32_t h = 2166136261u;
        float cx = 12.0f;
        float cy = 0.0f;
        for (int k = 0; k < TICKS / CHUNK; k++) {
            for (int i = 0; i < CHUNK; i++) {
                target[2 * i] = 32.0f + cx;
                target[2 * i + 1] = 32.0f + cy;
                const float nx = cs * cx - sn * cy;
                cy = sn * cx + cs * cy;
                cx = nx;
            }
            size_t done = 0;
            CHECK(gard_sim_run(&c, &plant, &hand, CHUNK, 0.001f, &tr, &done) == GARD_OK);
            h = fnv(h, pos, sizeof pos);
            h = fnv(h, cmd, sizeof cmd);
        }
        printf("golden mode%lu %08lx\n", (unsigned long)mode, (unsigned long)h);
    }
}

/* The stopping guard (gard_guard.h): clearance along a ray, the stopping
 * distance and its inverse, the anchor of a handle just outside. */
static void test_guard(void)
{
    gard_map_t m;
    make_map(&m, 48);
    /* a corridor from x = 2 to x = 50 mm, y in [20, 30) */
    CHECK(gard_map_rect(&m, 2.0f, 20.0f, 50.0f, 30.0f, 1u, NULL) == GARD_OK);
    const gard_view_t view = gard_view_of_map(&m);
    const float p[2] = {10.1f, 25.0f};
    const float east[2] = {1.0f, 0.0f};
    const float north[2] = {0.0f, 1.0f};
    /* within half a cell (samples every half cell, quarter-cell graze) */
    const float d_east = gard_guard_clearance(&m, &view, p, east, 100.0f);
    CHECK(d_east >= 39.9f - 0.5f * RES && d_east <= 39.9f + 0.5f * RES);
    CHECK(gard_guard_clearance(&m, &view, p, east, 5.0f) >= 5.0f); /* stops looking at the reach */
    const float d_north = gard_guard_clearance(&m, &view, p, north, 100.0f);
    CHECK(d_north >= 5.0f - 0.5f * RES && d_north <= 5.0f + 0.5f * RES);
    const float out[2] = {10.0f, 35.0f};
    CHECK(gard_guard_clearance(&m, &view, out, north, 10.0f) == 0.0f);
    /* stop distance and its inverse */
    for (float v = 0.5f; v < 1000.0f; v *= 1.7f) {
        const float d = gard_guard_stop_mm(v, 0.005f, 800.0f);
        CHECK(fabsf(gard_guard_stop_speed(d, 0.005f, 800.0f) - v) <= 1e-4f * v);
    }
    CHECK(gard_guard_stop_speed(0.0f, 0.005f, 800.0f) == 0.0f);
    CHECK(gard_guard_stop_speed(-1.0f, 0.0f, 800.0f) == 0.0f);
    /* anchor: the handle itself inside; the nearest permitted cell's centre
     * just outside; none far outside without a search */
    float a[2];
    CHECK(gard_guard_anchor(&m, &view, p, NULL, a) == 1 && a[0] == p[0] && a[1] == p[1]);
    const float just_out[2] = {20.1f, 30.1f};
    CHECK(gard_guard_anchor(&m, &view, just_out, NULL, a) == 1);
    CHECK(fabsf(a[0] - 20.125f) < 1e-4f && fabsf(a[1] - 29.875f) < 1e-4f);
    const float far[2] = {20.0f, 40.0f};
    CHECK(gard_guard_anchor(&m, &view, far, NULL, a) == 0);
}

/* Repeated bad input brakes at a_max tick by tick down to zero, and the
 * first valid step after it keeps to the acceleration limit; a spring field
 * made for another map is refused wherever it is given. */
static void test_ctrl_contract(void)
{
    gard_map_t m;
    gard_ring_cache_t rc;
    make_map(&m, 48);
    make_rings(&rc, RING_MAX);
    CHECK(gard_map_rect(&m, 2.0f, 2.0f, 62.0f, 46.0f, 1u, NULL) == GARD_OK);
    gard_ctrl_params_t p;
    gard_ctrl_default_params(&p);
    gard_ctrl_t c;
    CHECK(gard_ctrl_init(&c, &p, &m, NULL, &rc) == GARD_OK);
    const float start[2] = {10.0f, 20.0f};
    CHECK(gard_ctrl_set_mode(&c, GARD_MODE_TRANSPARENT, start) == GARD_OK);
    gard_ctrl_input_t in = {{10.0f, 20.0f}, {0.0f, 0.0f}, {60.0f, 0.0f}, 0.001f};
    gard_ctrl_output_t out;
    for (int i = 0; i < 200; i++) {
        CHECK(gard_ctrl_step(&c, &in, &out) == GARD_OK);
    }
    const float v0 = out.v_mm_s[0];
    CHECK(v0 > 100.0f);
    in.force_n[0] = NAN;
    int ticks = 0;
    float prev = v0;
    while (ticks < 1000) {
        CHECK(gard_ctrl_step(&c, &in, &out) == GARD_EINVAL);
        CHECK(out.flags & GARD_FLAG_BAD_INPUT);
        CHECK(fabsf(prev - out.v_mm_s[0] - p.a_max_mm_s2 * 0.001f) < 1e-3f || out.v_mm_s[0] == 0.0f);
        prev = out.v_mm_s[0];
        ticks++;
        if (out.v_mm_s[0] == 0.0f && out.v_mm_s[1] == 0.0f) {
            break;
        }
    }
    CHECK(ticks == (int)ceilf(v0 / (p.a_max_mm_s2 * 0.001f)));
    in.force_n[0] = 60.0f;
    CHECK(gard_ctrl_step(&c, &in, &out) == GARD_OK);
    CHECK(fabsf(out.v_mm_s[0]) <= p.a_max_mm_s2 * 0.001f * 1.0001f);
    /* a field initialised for another map */
    static uint16_t other_index[(W / 32) * (H / 32)];
    gard_map_t other;
    CHECK(gard_map_init(&other, W, H, RES, 0.0f, 0.0f, other_index,
                        sizeof other_index / sizeof other_index[0], NULL, 0u) == GARD_OK);
    gard_spring_field_t f;
    CHECK(gard_spring_init(&f, &other, 0, 4.0f, GARD_SPRING_DISTANCE, field_index,
                           sizeof field_index / sizeof field_index[0], field_pool,
                           sizeof field_pool) == GARD_OK);
    gard_ctrl_t c2;
    CHECK(gard_ctrl_init(&c2, &p, &m, &f, &rc) == GARD_EINVAL);
    CHECK(gard_ctrl_set_field(&c, &f) == GARD_EINVAL);
    CHECK(gard_spring_build(&f, &m, scratch, sizeof scratch) == GARD_EINVAL);
}

int main(void)
{
    test_grid_and_map();
    test_map_polygon();
    test_ievc();
    test_ievc_bounded_recovery();
    test_admittance();
    test_spring();
    test_ctrl();
    test_guard();
    test_ctrl_contract();
    golden();
    printf("%d checks, %d failed\n", checks, failures);
    return failures == 0 ? 0 : 1;
}
