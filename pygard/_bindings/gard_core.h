/* cdef of c_core for cffi (no preprocessor here: keep it plain C). Struct
 * bodies end in "...;" so cffi takes the real layout from the C headers. */

typedef enum {
    GARD_OK = 0, GARD_EINVAL = -1, GARD_ERANGE = -2, GARD_ENOMEM = -3,
    GARD_ESTATE = -4, GARD_ETIMEOUT = -5, GARD_EIO = -6
} gard_status_t;
const char *gard_status_str(int status);

/* name tables (pygard/names.py): the values come from the C headers */
#define GARD_MODE_COUNT ...
const char *gard_mode_name(uint32_t mode);
const char *gard_flag_name(uint32_t bit);

#define GARD_TILE ...
static const float GARD_G_M_S2;  /* a float #define: cffi reads it as a constant */
#define GARD_GRID_MAX_SIDE ...

typedef struct {
    uint16_t width; uint16_t height; uint16_t tiles_x; uint16_t tiles_y;
    uint8_t bits; uint16_t tile_bytes; uint16_t slots; uint16_t used;
    ...;
} gard_grid_t;
size_t gard_grid_index_len(uint32_t width, uint32_t height);
size_t gard_grid_tile_bytes(uint32_t bits);
gard_status_t gard_grid_load_bits(gard_grid_t *g, const uint8_t *rows, size_t stride);
gard_status_t gard_grid_store_bits(const gard_grid_t *g, uint8_t *rows, size_t stride);
gard_status_t gard_grid_store_bytes(const gard_grid_t *g, uint8_t *out, size_t stride);

typedef struct {
    gard_grid_t grid; float res_mm; float origin_mm[2]; ...;
} gard_map_t;
typedef struct { int32_t x0, y0, x1, y1; } gard_rect_t;
gard_status_t gard_map_init(gard_map_t *m, uint32_t width, uint32_t height, float res_mm,
                            float origin_x_mm, float origin_y_mm, uint16_t *index,
                            size_t index_len, void *pool, size_t pool_bytes);
int gard_map_permitted_at(const gard_map_t *m, float x_mm, float y_mm);
gard_status_t gard_map_disc(gard_map_t *m, float cx_mm, float cy_mm, float radius_mm,
                            uint32_t value, gard_rect_t *touched);
gard_status_t gard_map_rect(gard_map_t *m, float x0_mm, float y0_mm, float x1_mm,
                            float y1_mm, uint32_t value, gard_rect_t *touched);
gard_status_t gard_map_polyline(gard_map_t *m, const float *xy_mm, size_t n,
                                float width_mm, uint32_t value, gard_rect_t *touched);
gard_status_t gard_map_rom_fan(gard_map_t *m, const float *xy_mm, size_t n, uint32_t value,
                               gard_rect_t *touched);
size_t gard_map_polygon_scratch_bytes(size_t n);
gard_status_t gard_map_polygon(gard_map_t *m, const float *xy_mm, size_t n, uint32_t value,
                               void *scratch, size_t scratch_bytes, gard_rect_t *touched);
size_t gard_map_bytes_used(const gard_map_t *m);

typedef struct { int8_t dx, dy; uint16_t pa; } gard_ring_point_t;
typedef struct { uint16_t r_min, r_max; ...; } gard_ring_cache_t;
size_t gard_ring_cache_points(uint32_t r_min, uint32_t r_max);
gard_status_t gard_ring_cache_init(gard_ring_cache_t *c, uint32_t r_min, uint32_t r_max,
                                   gard_ring_point_t *points, size_t capacity,
                                   uint32_t *start, size_t start_len);
typedef struct { ...; } gard_view_t;
gard_view_t gard_view_of_map(const gard_map_t *m);

typedef struct {
    float lookahead_s; float recovery_speed_mm_s; float brake_mm_s2; float wall_decel_mm_s2;
    uint32_t variant;
    uint32_t centerline;
    float lag_s;
} gard_ievc_params_t;
gard_status_t gard_ievc_params_check(const gard_ievc_params_t *p);
gard_status_t gard_ievc_step(const gard_ievc_params_t *params, const gard_ring_cache_t *rings,
                             const gard_map_t *map, const gard_view_t *view,
                             const float p_mm[2], const float v_mm_s[2], float v_out_mm_s[2],
                             uint32_t *flags);

float gard_guard_clearance(const gard_map_t *map, const gard_view_t *view, const float p_mm[2],
                           const float u[2], float reach_mm);
float gard_guard_stop_mm(float speed_mm_s, float lag_s, float decel_mm_s2);
float gard_guard_stop_speed(float d_mm, float lag_s, float decel_mm_s2);

typedef struct { float mass_kg; float damping_n_s_per_m; float friction_mu; } gard_admittance_params_t;
typedef struct { float v_mm_s[2]; float f_last_n[2]; } gard_admittance_t;
gard_status_t gard_admittance_params_check(const gard_admittance_params_t *p);
void gard_admittance_reset(gard_admittance_t *a);
gard_status_t gard_admittance_step(gard_admittance_t *a, const gard_admittance_params_t *p,
                                   const float f_n[2], float dt_s, float v_out_mm_s[2]);

typedef struct {
    gard_grid_t grid; uint32_t shift; uint32_t method; float zone_mm; float res_mm;
    int32_t zone_cells; int32_t valid; ...;
} gard_spring_field_t;
uint32_t gard_spring_field_side(uint32_t map_cells, uint32_t shift);
size_t gard_spring_scratch_bytes(const gard_spring_field_t *f);
size_t gard_spring_scratch_bytes_run(const gard_spring_field_t *f, uint32_t tiles);
gard_status_t gard_spring_init(gard_spring_field_t *f, const gard_map_t *map, uint32_t shift,
                               float zone_mm, uint32_t method, uint16_t *index,
                               size_t index_len, void *pool, size_t pool_bytes);
gard_status_t gard_spring_build(gard_spring_field_t *f, const gard_map_t *map, void *scratch,
                                size_t scratch_bytes);
gard_status_t gard_spring_update(gard_spring_field_t *f, const gard_map_t *map,
                                 const gard_rect_t *touched, void *scratch,
                                 size_t scratch_bytes);
void gard_spring_sample(const gard_spring_field_t *f, const float p_mm[2], float *frac,
                        float grad_per_mm[2]);
gard_view_t gard_view_of_spring(const gard_spring_field_t *f);
typedef struct { float k_n_per_mm; float c_n_s_per_mm; } gard_impedance_params_t;
gard_status_t gard_impedance_step(const gard_impedance_params_t *p,
                                  const gard_spring_field_t *f, const float p_mm[2],
                                  const float v_last_mm_s[2], const float f_in_n[2],
                                  float f_out_n[2], float spring_n[2], uint32_t *flags);

typedef struct {
    float v_max_mm_s; float a_max_mm_s2;
    float workspace_min_mm[2]; float workspace_max_mm[2];
    gard_ievc_params_t ievc;
    float path_speed_mm_s; float path_dir[2]; uint32_t path_centerline;
    gard_admittance_params_t admittance;
    gard_impedance_params_t impedance;
    float guide_k_n_per_mm; float guide_c_n_s_per_mm; float guide_lead_mm;
} gard_ctrl_params_t;
typedef struct { float pos_mm[2]; float vel_mm_s[2]; float force_n[2]; float dt_s; } gard_ctrl_input_t;
typedef struct {
    float v_mm_s[2]; float force_total_n[2]; float spring_n[2]; float vlp_mm[2]; uint32_t flags;
} gard_ctrl_output_t;
typedef struct {
    uint32_t found_r; int32_t found_cell[2];
    uint32_t latch_len; uint32_t has_ahead; float ahead[2]; float ahead_mm; uint32_t has_trail; float trail[2]; ...;
} gard_ievc_search_t;
typedef struct {
    gard_ctrl_params_t params; uint32_t mode; gard_admittance_t adm;
    float v_cmd_mm_s[2]; float dir[2]; float vlp_mm[2];
    gard_ievc_search_t search; gard_ievc_search_t vlp_search; ...;
} gard_ctrl_t;
void gard_ctrl_default_params(gard_ctrl_params_t *p);
gard_status_t gard_ctrl_params_check(const gard_ctrl_params_t *p);
gard_status_t gard_ctrl_init(gard_ctrl_t *c, const gard_ctrl_params_t *p, const gard_map_t *map,
                             const gard_spring_field_t *field, const gard_ring_cache_t *rings);
gard_status_t gard_ctrl_set_params(gard_ctrl_t *c, const gard_ctrl_params_t *p);
gard_status_t gard_ctrl_set_field(gard_ctrl_t *c, const gard_spring_field_t *field);
gard_status_t gard_ctrl_set_mode(gard_ctrl_t *c, uint32_t mode, const float pos_mm[2]);
void gard_ctrl_reset(gard_ctrl_t *c);
gard_status_t gard_ctrl_step(gard_ctrl_t *c, const gard_ctrl_input_t *in, gard_ctrl_output_t *out);

typedef struct {
    float v_max_mm_s; float a_max_mm_s2; float tau_s;
    float pos_min_mm[2]; float pos_max_mm[2]; float pos_mm[2]; float vel_mm_s[2];
} gard_plant_t;
void gard_plant_default(gard_plant_t *p, float x_mm, float y_mm);
gard_status_t gard_plant_step(gard_plant_t *p, const float cmd_mm_s[2], float dt_s);
typedef struct {
    const float *target_mm; const float *extra_n;
    float k_n_per_mm; float c_n_s_per_mm; float f_max_n;
} gard_hand_t;
typedef struct {
    float *pos_mm; float *vel_mm_s; float *cmd_mm_s; float *force_n; float *spring_n; uint32_t *flags;
} gard_trace_t;
gard_status_t gard_sim_run(gard_ctrl_t *c, gard_plant_t *plant, const gard_hand_t *hand,
                           size_t n, float dt_s, const gard_trace_t *trace, size_t *done);

/* benchmark support: time n steps of a fixed input sequence in C */
int gard_bench_steps(gard_ctrl_t *c, const gard_ctrl_input_t *inputs, size_t n, uint64_t *ns_out);
