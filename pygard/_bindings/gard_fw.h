/* cdef of the firmware and its host port (firmware/port/host) for cffi. */

typedef int gard_fw_state_t;
typedef int gard_fw_fault_t;

typedef struct gard_hal { ...; } gard_hal_t;
typedef struct gard_hal_can_frame { uint32_t id; uint8_t dlc; uint8_t data[8]; } gard_hal_can_frame_t;

typedef struct gard_host_port {
    gard_hal_t hal; uint64_t now_us; uint32_t kicks; void *py; ...;
} gard_host_port_t;
void gard_host_port_init(gard_host_port_t *port, void *py);

/* The emulator side, called from C. */
extern "Python+C" void gard_py_gpio_write(void *py, uint8_t pin, uint8_t level);
extern "Python+C" uint8_t gard_py_gpio_read(void *py, uint8_t pin);
extern "Python+C" uint64_t gard_py_delay_us(void *py, uint32_t us);
extern "Python+C" int32_t gard_py_can_send(void *py, uint32_t id, uint8_t dlc, const uint8_t *data, uint32_t queue);
extern "Python+C" int32_t gard_py_can_fill(void *py, gard_hal_can_frame_t *frames, uint32_t cap);
extern "Python+C" uint32_t gard_py_can_status(void *py);
extern "Python+C" uint32_t gard_py_gpio_clock_in(void *py, uint8_t sclk_pin, uint8_t dout_pin, uint8_t n);

typedef struct gard_fw_safety_config {
    uint32_t tick_period_us; float soft_min_mm[2]; float soft_max_mm[2]; float soft_tol_mm;
    float speed_limit_mm_s[2]; float accel_limit_mm_s2[2]; float stop_decel_mm_s2[2];
    float force_limit_n[3]; uint32_t force_stale_us; uint32_t max_tick_gap_us;
    uint32_t max_tick_duration_us; ...;
} gard_fw_safety_config_t;

typedef struct gard_fw_ads1232_config { uint8_t words_per_poll; ...; } gard_fw_ads1232_config_t;

typedef struct gard_fw_cia402_config {
    uint8_t node[2]; uint8_t own_node; uint16_t drive_heartbeat_ms; uint16_t drive_consumer_ms;
    uint16_t own_heartbeat_ms; uint16_t heartbeat_timeout_ms; ...;
} gard_fw_cia402_config_t;
typedef struct gard_fw_axis_config { float counts_per_mm; float direction; float travel_mm; } gard_fw_axis_config_t;

typedef struct gard_fw_config {
    uint32_t tick_period_us; gard_fw_axis_config_t axis[2]; gard_fw_safety_config_t safety;
    gard_fw_ads1232_config_t adc; gard_fw_cia402_config_t can;
    uint32_t limit_debounce_us;
    uint32_t relay_settle_us; uint32_t enable_timeout_us; uint32_t reset_timeout_us;
    uint32_t jog_timeout_us; float jog_limit_mm_s; bool auto_home; uint8_t rx_budget;
    uint32_t drive_lag_us; uint16_t spring_staged; ...;
} gard_fw_config_t;

typedef struct gard_fw_telemetry {
    uint32_t tick; uint64_t time_us; uint8_t state; uint8_t first_fault;
    uint8_t homing_phase[2]; uint8_t drive_state[2]; uint32_t faults; uint32_t motion_flags;
    float pos_mm[2]; float vel_mm_s[2]; float target_mm_s[2]; float desired_mm_s[2]; float force_n[3];
    uint32_t force_age_us; uint16_t statusword[2]; uint16_t controlword[2];
    uint32_t tick_gap_us; uint32_t tick_duration_us;
} gard_fw_telemetry_t;

typedef struct gard_fw { uint32_t tick_count; ...; } gard_fw_t;
typedef struct gard_fw_platform { uint8_t reset_cause; uint8_t brown_out_level; uint8_t readout_protect; } gard_fw_platform_t;
gard_status_t gard_fw_set_platform(gard_fw_t *fw, const gard_fw_platform_t *p);

gard_status_t gard_fw_config_default(gard_fw_config_t *cfg);
gard_status_t gard_fw_init(gard_fw_t *fw, const gard_hal_t *hal, const gard_fw_config_t *cfg);
gard_status_t gard_fw_tick(gard_fw_t *fw);
gard_status_t gard_fw_poll(gard_fw_t *fw);
gard_status_t gard_fw_home(gard_fw_t *fw);
gard_status_t gard_fw_jog(gard_fw_t *fw, float vx_mm_s, float vy_mm_s);
gard_status_t gard_fw_attach_core(gard_fw_t *fw, gard_ctrl_t *ctrl, gard_map_t *map,
                                     gard_spring_field_t *field, void *scratch, size_t scratch_bytes);
gard_status_t gard_fw_set_upload_buffer(gard_fw_t *fw, void *buf, size_t bytes);
gard_status_t gard_fw_run_mode(gard_fw_t *fw, uint32_t mode);
gard_status_t gard_fw_move_to(gard_fw_t *fw, float x_mm, float y_mm, float speed_mm_s);
int32_t gard_fw_background_step(gard_fw_t *fw, uint32_t max_tiles);
gard_status_t gard_fw_halt(gard_fw_t *fw);
gard_status_t gard_fw_tare(gard_fw_t *fw);
gard_status_t gard_fw_estop(gard_fw_t *fw);
gard_status_t gard_fw_reset_fault(gard_fw_t *fw);
gard_fw_state_t gard_fw_state(const gard_fw_t *fw);
gard_status_t gard_fw_faults(const gard_fw_t *fw, uint32_t *mask, gard_fw_fault_t *first);
bool gard_fw_homed(const gard_fw_t *fw);
const gard_fw_telemetry_t *gard_fw_telemetry(const gard_fw_t *fw);
const char *gard_fw_state_name(gard_fw_state_t state);
const char *gard_fw_fault_name(gard_fw_fault_t fault);
const char *gard_hal_pin_name(uint32_t pin);
uint16_t gard_fw_link_emcy_code(uint32_t fault);
uint8_t gard_fw_link_error_register(uint32_t latched_mask);
#define GARD_FW_STATE_COUNT ...
#define GARD_FW_FAULT_COUNT ...
#define GARD_HAL_PIN_COUNT ...
#define GARD_FW_MOTION_FLAG_ARRIVED ...
#define GARD_FW_MOTION_CORE_FLAG_SHIFT ...
