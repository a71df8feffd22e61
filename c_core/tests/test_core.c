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

static uint16_t map_index[(W / 32) * (H / 32)];
static uint32_t map_pool[(W / 32) * (H / 32) * 32];
static uint16_t field_index[(W / 32) * (H / 32)];
static uint32_t field_pool[(W / 32) * (H / 32) * 256];
static uint32_t scratch[200000];
static gard_ring_point_t ring_points[20000];
static uint32_t ring_start[300];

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
    static uint8_t rows[H][W / 8];
    static uint8_t back[H][W / 8];
    for (int y = 0; y < H; y++) {
        for (int x = 0; x < W / 8; x++) {
            rows[y][x] = (uint8_t)((x * 7 + y * 3) & 0xFF);
        }
    }
    make_map(&m, 48);
    CHECK(gard_grid_load_bits(&m.grid, &rows[0][0], W / 8) == GARD_OK);
    CHECK(gard_grid_store_bits(&m.grid, &back[0][0], W / 8) == GARD_OK);
    CHECK(memcmp(rows, back, sizeof rows) == 0);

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
    make_rings(&rc, 24);
    /* A horizontal band y in [20, 21] mm. */
    CHECK(gard_map_rect(&m, 2.0f, 20.0f, 62.0f, 21.0f, 1u, NULL) == GARD_OK);
    const gard_view_t view = gard_view_of_map(&m);
    const gard_ievc_params_t prm = {0.02f, 10.0f, 0.0f, GARD_IEVC_SUBCELL, 0u};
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
        static uint8_t a1[H][W];
        static uint8_t a2[H][W];
        CHECK(gard_grid_store_bytes(&f.grid, &a1[0][0], W) == GARD_OK);
        CHECK(gard_spring_build(&f, &m, scratch, sizeof scratch) == GARD_OK);
        CHECK(gard_grid_store_bytes(&f.grid, &a2[0][0], W) == GARD_OK);
        CHECK(memcmp(a1, a2, sizeof a1) == 0);
        CHECK(gard_map_disc(&m, 40.0f, 32.0f, 3.0f, 0u, NULL) == GARD_OK);
    }
}

static void test_ctrl(void)
{
    gard_map_t m;
    gard_ring_cache_t rc;
    make_map(&m, 48);
    make_rings(&rc, 24);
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
    /* Garbage input: EINVAL, finite output within limits, state unchanged. */
    const gard_ctrl_t saved = c;
    gard_ctrl_input_t in = {{NAN, 1.0f}, {0.0f, 0.0f}, {1e30f, -1e30f}, 0.001f};
    gard_ctrl_output_t out;
    CHECK(gard_ctrl_step(&c, &in, &out) == GARD_EINVAL);
    CHECK(out.flags & GARD_FLAG_BAD_INPUT);
    CHECK(isfinite(out.v_mm_s[0]) && isfinite(out.v_mm_s[1]));
    CHECK(hypotf(out.v_mm_s[0], out.v_mm_s[1]) <= p.v_max_mm_s);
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

int main(void)
{
    test_grid_and_map();
    test_ievc();
    test_admittance();
    test_spring();
    test_ctrl();
    printf("%d checks, %d failed\n", checks, failures);
    return failures == 0 ? 0 : 1;
}
