/*
 * memory.c - the control core's memory on the STM32F405: static buffers in
 * .bss (SRAM), sized for a typical trajectory so that the ELF's RAM figure
 * includes it (docs/performance.md, "Memory"; docs/firmware.md, "STM32F405
 * port"):
 *
 *   map     2600 x 2200 cells of 0.25 mm (the 650 x 550 mm workspace):
 *           5658 index entries (11 316 B) + 112 tiles of 128 B (14 336 B);
 *           a 100 mm-radius circle with a 0.5 mm band uses 100 tiles
 *   spring  its 12 mm zone at 1 mm cells (shift 2, 650 x 550): 378 index
 *           entries (756 B) + 40 tiles of 1 KB; the circle uses 38
 *   scratch the minimum gard_spring_build/update scratch for that field
 *   rings   the IEVC ring cache, radii 2..GARD_PORT_RING_R_MAX cells
 *   upload  the host link's staging buffer for an encoded map (0x2311);
 *           the circle encodes in ~5 KB (docs/device-od.md)
 *
 * These are the port's single instances (file statics); gard_port_memory_init
 * hands them out once.
 */
#include <stddef.h>

#include "gard_stm32f4_port.h"

#define TILES(n) (((n) + 31u) / 32u)
#define MAP_INDEX_LEN (TILES(GARD_PORT_MAP_W) * TILES(GARD_PORT_MAP_H))
#define FIELD_SIDE(n) (((n) + (1u << GARD_PORT_FIELD_SHIFT) - 1u) >> GARD_PORT_FIELD_SHIFT)
#define FIELD_INDEX_LEN (TILES(FIELD_SIDE(GARD_PORT_MAP_W)) * TILES(FIELD_SIDE(GARD_PORT_MAP_H)))

/* gard_spring_scratch_bytes() for the distance method, one tile at a time
 * (gard_spring.h). Checked at init. */
#define FIELD_ZONE_CELLS 12u /* ceil(12 mm / 1 mm) */
#define SCRATCH_BYTES GARD_SPRING_SCRATCH_BYTES(FIELD_ZONE_CELLS)

/* gard_ring_cache_points(2, r_max) for the radii offered (checked at init). */
#if GARD_PORT_RING_R_MAX == 10
#define RING_POINTS 656u
#elif GARD_PORT_RING_R_MAX == 16
#define RING_POINTS 1656u
#elif GARD_PORT_RING_R_MAX == 20
#define RING_POINTS 2580u
#elif GARD_PORT_RING_R_MAX == 32
#define RING_POINTS 6568u
#elif GARD_PORT_RING_R_MAX == 40
#define RING_POINTS 10212u
#else
#error "GARD_PORT_RING_R_MAX: add its gard_ring_cache_points(2, r_max) here"
#endif

static uint16_t s_map_index[MAP_INDEX_LEN];
static uint32_t s_map_pool[GARD_PORT_MAP_SLOTS * 128u / 4u];
static uint16_t s_field_index[FIELD_INDEX_LEN];
static uint32_t s_field_pool[GARD_PORT_FIELD_SLOTS * 1024u / 4u];
static uint32_t s_scratch[SCRATCH_BYTES / 4u];
static gard_ring_point_t s_ring_points[RING_POINTS];
static uint32_t s_ring_start[GARD_PORT_RING_R_MAX - GARD_PORT_RING_R_MIN + 2u];
static uint32_t s_upload[GARD_PORT_UPLOAD_BYTES / 4u];
static gard_port_core_t s_core;

GARD_FW_STATIC_ASSERT(sizeof s_map_index + sizeof s_map_pool + sizeof s_field_index + sizeof s_field_pool +
                              sizeof s_scratch + sizeof s_ring_points + sizeof s_ring_start +
                              sizeof s_upload + sizeof s_core <=
                          GARD_PORT_CORE_BUDGET_BYTES,
                      core_buffers_fit_their_ram_budget);
GARD_FW_STATIC_ASSERT(GARD_PORT_FW_BUDGET_BYTES + GARD_PORT_CORE_BUDGET_BYTES + GARD_PORT_CAN_BUDGET_BYTES +
                              GARD_PORT_HAL_BUDGET_BYTES + GARD_PORT_STACK_BYTES <=
                          GARD_PORT_RAM_BUDGET_BYTES,
                      ram_budgets_add_up);

gard_status_t gard_port_memory_init(gard_port_core_t **core)
{
    gard_port_core_t *c = &s_core;
    gard_ctrl_params_t params;
    if (core == NULL) {
        return GARD_EINVAL;
    }
    if (gard_ring_cache_points(GARD_PORT_RING_R_MIN, GARD_PORT_RING_R_MAX) > RING_POINTS) {
        return GARD_ENOMEM;
    }
    if (gard_map_init(&c->map, GARD_PORT_MAP_W, GARD_PORT_MAP_H, GARD_PORT_MAP_RES_MM, 0.0f,
                      0.0f, s_map_index, MAP_INDEX_LEN, s_map_pool, sizeof s_map_pool) !=
            GARD_OK ||
        gard_spring_init(&c->field, &c->map, GARD_PORT_FIELD_SHIFT, GARD_PORT_FIELD_ZONE_MM,
                         GARD_SPRING_DISTANCE, s_field_index, FIELD_INDEX_LEN, s_field_pool,
                         sizeof s_field_pool) != GARD_OK ||
        gard_spring_scratch_bytes(&c->field) > sizeof s_scratch ||
        gard_ring_cache_init(&c->rings, GARD_PORT_RING_R_MIN, GARD_PORT_RING_R_MAX,
                             s_ring_points, RING_POINTS, s_ring_start,
                             sizeof s_ring_start / sizeof s_ring_start[0]) != GARD_OK) {
        return GARD_ENOMEM;
    }
    gard_ctrl_default_params(&params);
    if (gard_ctrl_init(&c->ctrl, &params, &c->map, &c->field, &c->rings) != GARD_OK) {
        return GARD_ENOMEM;
    }
    c->scratch = s_scratch;
    c->scratch_bytes = (uint32_t)sizeof s_scratch;
    c->upload = s_upload;
    c->upload_bytes = (uint32_t)sizeof s_upload;
    *core = c;
    return GARD_OK;
}
