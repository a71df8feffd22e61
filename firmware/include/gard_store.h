/*
 * gard_store.h - the device's store: what the host link configures and the
 * device runs on. The controller and its memory (map, spring field,
 * scratch), the parameters the host sees and sets, the clinician limits,
 * the move target, the map upload staging and its commit, the map edit
 * queue and the RPDO inputs. Part of gard_fw_t (fw->store); the object
 * dictionary binds its entries to these members (firmware/od/objects.toml),
 * the functions below are what its handlers call.
 *
 * Threading: everything runs in the tick / poll context except
 * gard_fw_background_step (the MCU's main loop, cfg.spring_staged), which
 * owns the queued map work; the members shared by both are volatile and
 * the hand-over is described at each.
 *
 * Memory: in gard_fw_t (with the 64-point polyline buffer; the figure:
 * docs/firmware.md, "Memory map"),
 * plus the caller's map, field, scratch and upload buffer.
 */
#ifndef GARD_STORE_H
#define GARD_STORE_H

#include "gard/gard_ctrl.h"
#include "gard_fw_types.h"

#ifdef __cplusplus
extern "C" {
#endif

#define GARD_FW_POLY_MAX 64u /* points of a polyline edit (0x2321) */

/* 0x2320:8 / 0x2310:10, the last map edit / upload commit (docs/device-od.md):
 * 0 done (or none), 1 queued for the main loop, else the SDO abort code the
 * request would have answered (the map then unchanged). */
#define GARD_FW_WORK_DONE 0u
#define GARD_FW_WORK_QUEUED 1u

/* The clinician limits (0x2200): no host command exceeds them. */
typedef struct gard_fw_limits {
    float max_speed_mm_s;
    float max_force_n;
    float ws_min_mm[GARD_FW_AXES];
    float ws_max_mm[GARD_FW_AXES];
} gard_fw_limits_t;

/* A map upload (0x2310, 0x2311) and its commit. */
typedef struct gard_fw_upload {
    uint8_t *buf; /* the caller's staging buffer (gard_fw_set_upload_buffer) */
    uint32_t cap_bytes, len_bytes;
    bool open;      /* a download into buf is in progress            */
    bool committed; /* buf holds the map now installed               */
    uint16_t width_cells, height_cells;
    float res_mm;
    float origin_mm[GARD_FW_AXES];
    uint32_t crc;
    volatile uint32_t commit_status; /* 0x2310:10: GARD_FW_WORK_* or an abort code */
    volatile bool commit_pending;    /* cfg.spring_staged: queued for the main loop */
    /* The commit's check that the new map's spring field fits the field's
     * pool (a commit that cannot build it installs nothing): the new map is
     * decoded into the field's pool, borrowed, and its field counted tile by
     * tile into a one-slot trial field (docs/device-od.md, "Map upload"). */
    gard_map_t trial_map;
    gard_spring_field_t trial_field;
    uint16_t trial_tiles; /* mixed field tiles the new map needs so far */
    bool trial_running;   /* cfg.spring_staged: counted in the main loop */
} gard_fw_upload_t;

/* A map edit (0x2320, 0x2321). */
typedef struct gard_fw_edit {
    uint8_t shape; /* 1 disc, 2 rectangle, 3 polyline */
    uint8_t value; /* 1 permit, 0 prohibit */
    /* Shared by the tick (sets pending) and the main loop (clears it after
     * the status): volatile, so the compiler keeps the order of the stores. */
    volatile uint32_t status; /* 0x2320:8: GARD_FW_WORK_* or an abort code */
    volatile bool pending;    /* cfg.spring_staged: queued, the main loop paints it */
    float p_mm[4];
    float poly_mm[2u * GARD_FW_POLY_MAX];
    uint32_t poly_bytes;
} gard_fw_edit_t;

typedef struct gard_fw_store {
    /* the controller and its memory (gard_fw_attach_core) */
    gard_ctrl_t *ctrl;
    gard_map_t *map;
    gard_spring_field_t *field;
    void *scratch;
    size_t scratch_bytes;
    size_t map_index_cap, field_index_cap;
    gard_spring_job_t spring_job; /* staged spring-field work (cfg.spring_staged), main loop only */
    gard_rect_t spring_pending;   /* edits queued by the tick for the main loop */
    bool spring_pending_edit;
    bool spring_pending_rebuild;
    gard_ctrl_params_t params; /* the parameters the host sees and sets (0x2100) */
    gard_fw_limits_t limits;
    float move_mm[GARD_FW_AXES]; /* 0x2012: the move target ... */
    float move_speed_mm_s;       /* ... and its speed */
    gard_fw_upload_t upload;
    uint32_t map_crc, map_gen; /* 0x2300:6, 7 */
    gard_fw_edit_t edit;
    float vlp_mm[GARD_FW_AXES];  /* RPDO1: the virtual leading point */
    float game_mm[GARD_FW_AXES]; /* RPDO2: the game target */
    int32_t last_cmd;            /* gard_status_t of the last command (0x2000:7) */
} gard_fw_store_t;

struct gard_fw;

/* Boot values: the controller's default parameters, the device's limits
 * as the clinician limits, the positions inside the workspace. Called by
 * gard_fw_init (after the configuration is in fw->cfg). */
void gard_fw_store_init(struct gard_fw *fw);

/*
 * Attach the c_core mode controller (gard_ctrl.h) as the RUNNING motion
 * source, with mutable access to the memory it runs on: `map` and `field`
 * must be the ones the controller points at (ctrl->map, ctrl->field; field
 * may be NULL), `scratch` is the spring-field build scratch (at least
 * gard_spring_scratch_bytes(field) bytes when a field is given). The host
 * link edits the map and rebuilds / updates the field in place, and a map
 * upload may re-initialise both with new geometry within the index and pool
 * sizes they have now. ctrl NULL detaches (other arguments ignored). All of
 * it is the caller's and must outlive the attachment. The host-visible
 * parameters (0x2100) and clinician limits (0x2200) start from the
 * controller's parameters. EINVAL: NULL fw, map/field not the controller's,
 * scratch too small; ESTATE while the controller is the running source.
 */
gard_status_t gard_fw_attach_core(struct gard_fw *fw, gard_ctrl_t *ctrl, gard_map_t *map,
                                  gard_spring_field_t *field, void *scratch, size_t scratch_bytes);

/* Staging buffer for map uploads over the host link (object 0x2311); its
 * size bounds an upload (0x05040005 beyond). NULL / 0 turns uploads off.
 * The buffer is the caller's. EINVAL: fw NULL, buf NULL with bytes != 0. */
gard_status_t gard_fw_set_upload_buffer(struct gard_fw *fw, void *buf, size_t bytes);

/*
 * Main-loop work, with interrupts enabled (the tick may preempt it): a
 * queued upload commit or map edit, then the spring-field tiles they left
 * to recompute (cfg.spring_staged), at most max_tiles per call (a tile
 * takes several ticks' worth of instructions on a Cortex-M4F,
 * docs/performance.md, so never inside a 1 ms tick). Returns the work left (0 = nothing to do)
 * or a negative error. The tick only queues work; this context owns the
 * job and writes the field's tiles. A tick that preempts a tile write reads
 * old or new values of that tile, both valid extensions; index entries are
 * single 16-bit stores. Not reentrant; call from one context only.
 */
int32_t gard_fw_background_step(struct gard_fw *fw, uint32_t max_tiles);

/* The device's limits: the lower of the two axes' speed / force limits
 * (cfg.safety), which no clinician limit exceeds (0x2201). */
float gard_fw_device_speed_mm_s(const struct gard_fw *fw);
float gard_fw_device_force_n(const struct gard_fw *fw);
/* The configuration state: every state but RUNNING (writes of the entries
 * flagged `config` in firmware/od/objects.toml are refused in RUNNING). */
bool gard_fw_configuration_state(const struct gard_fw *fw);
/* A REAL32's range check, the SDO answer of a value outside: 0x06090030
 * (non-finite), 0x06090032 (below lo, or at lo when lo_open), 0x06090031
 * (above hi); 0 inside. */
uint32_t gard_fw_check_f(float f, float lo, bool lo_open, float hi);

/* --- for the object dictionary's handlers (device_od.c) ----------------
 * Each returns 0 or the SDO abort code the request answers, and changes
 * nothing when refusing (docs/device-od.md, "SDO abort codes"). */

/* Check new controller parameters (gard_ctrl_params_check), hand them to
 * the attached controller and keep them as the host's (0x2100). */
uint32_t gard_fw_store_set_params(struct gard_fw *fw, const gard_ctrl_params_t *p);
/* A clinician limit, sub 1..6 of 0x2200, checked against the device's
 * limits and the other limits; the parameters follow (a lower speed limit
 * lowers the path, recovery and move speeds). */
uint32_t gard_fw_store_set_limit(struct gard_fw *fw, uint8_t sub, float value);
/* A new soft-zone width / method: the spring field re-initialised and
 * rebuilt (queued for the main loop when staged). 0x08000022 without a
 * field, 0x06090031 when the zone exceeds 250 field cells. */
uint32_t gard_fw_store_set_zone(struct gard_fw *fw, float zone_mm, uint32_t method);
/* The upload's commit (0x2310:7): checked, then installed or queued. */
uint32_t gard_fw_store_commit(struct gard_fw *fw);
/* The map edit (0x2320:7): checked, then applied or queued. */
uint32_t gard_fw_store_edit(struct gard_fw *fw);
/* The DOMAIN downloads 0x2311 (upload data) and 0x2321 (polyline points),
 * in the SDO server's calls (gard_sdo_od_t.write: data NULL and !last opens
 * a transfer of `total` bytes, data NULL and last ends a dead one). */
uint32_t gard_fw_store_upload_data(struct gard_fw *fw, uint32_t offset, const uint8_t *data,
                                   uint32_t len, uint32_t total, bool last);
uint32_t gard_fw_store_polyline(struct gard_fw *fw, uint32_t offset, const uint8_t *data,
                                uint32_t len, uint32_t total, bool last);

#ifdef __cplusplus
}
#endif

#endif /* GARD_STORE_H */
