/* consumer.c — a program built against the installed GARD libraries: a disc map
 * in caller memory, the mode controller in Transparent Mode pushed along +x for
 * 20 ticks (c_core, gard::core), the firmware's name of its first state
 * (gard::fw). Prints one line; exit code 0 when every call succeeded. */
#include <stdio.h>

#include "gard/gard.h"
#include "gard_fw.h"

enum { W = 64, H = 64, R_MAX = 16 };

static uint16_t map_index[64];
static uint8_t map_pool[16 * 128];
static gard_ring_point_t ring_points[2048];
static uint32_t ring_start[R_MAX];
static gard_ctrl_output_t out; /* zero until the first step */

int main(void)
{
    gard_map_t map;
    gard_ring_cache_t rings;
    gard_ctrl_params_t params;
    gard_ctrl_t ctrl;
    gard_rect_t touched;
    const float start[2] = {32.0f, 32.0f};
    int st;

    if (gard_grid_index_len(W, H) > sizeof map_index / sizeof map_index[0] ||
        gard_ring_cache_points(2, R_MAX) > sizeof ring_points / sizeof ring_points[0]) {
        puts("gard consumer: memory too small");
        return 1;
    }
    st = gard_map_init(&map, W, H, 1.0f, 0.0f, 0.0f, map_index, sizeof map_index / sizeof map_index[0],
                       map_pool, sizeof map_pool);
    if (st == GARD_OK) st = gard_map_disc(&map, 32.0f, 32.0f, 30.0f, 1u, &touched);
    if (st == GARD_OK) st = gard_ring_cache_init(&rings, 2, R_MAX, ring_points,
                                                 sizeof ring_points / sizeof ring_points[0],
                                                 ring_start, sizeof ring_start / sizeof ring_start[0]);
    gard_ctrl_default_params(&params);
    if (st == GARD_OK) st = gard_ctrl_init(&ctrl, &params, &map, NULL, &rings);
    if (st == GARD_OK) st = gard_ctrl_set_mode(&ctrl, GARD_MODE_TRANSPARENT, start);
    for (int i = 0; i < 20 && st == GARD_OK; i++) {
        const gard_ctrl_input_t in = {{32.0f, 32.0f}, {0.0f, 0.0f}, {10.0f, 0.0f}, 0.001f};
        st = gard_ctrl_step(&ctrl, &in, &out);
    }
    /* whole micrometres per second: newlib-nano's printf has no %f by default */
    printf("gard consumer: status %s, v_um_s %ld %ld, first state %s\n", gard_status_str(st),
           (long)(out.v_mm_s[0] * 1000.0f), (long)(out.v_mm_s[1] * 1000.0f), gard_fw_state_name(0));
    return st == GARD_OK ? 0 : 1;
}
