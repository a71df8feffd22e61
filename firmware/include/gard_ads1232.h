/*
 * gard_ads1232.h - pin-level driver for three TI ADS1232 24-bit ADCs (one
 * per load-cell axis) that share PDWN, SPEED and GAIN0/GAIN1 and each have
 * their own SCLK and DOUT/DRDY (docs/hil-contract.md pins 0..9).
 *
 * Facts used (TI SBAS350): DOUT low = data ready; 24-bit two's complement,
 * MSB first, one bit per SCLK rising edge (read after raising SCLK); the
 * 25th SCLK forces DOUT high until the next conversion; a 26th SCLK starts
 * an offset calibration, after which DOUT goes low with new data (~103 ms at
 * 80 SPS, ~803 ms at 10 SPS); output clips at 0x7FFFFF / 0x800000; SCLK
 * held high longer than ~12.46 ms (80 SPS) puts the device into standby.
 * Full scale is +-0.5 * VREF / gain.
 *
 * Usage: init (pins safe, powered down) -> start (PDWN high) -> poll() every
 * tick: each channel settles, runs its 26-SCLK offset calibration on the
 * first data, waits for post-calibration data, averages tare_samples
 * samples into its tare offset and then delivers one sample per conversion.
 * poll() never waits for a conversion: it reads a channel only when its DRDY
 * is already low ("sample if DRDY low"), so it costs one gpio_read per
 * channel when nothing is ready.
 *
 * Why each read runs in a critical section: an interrupt between a rising
 * and a falling SCLK edge stretches the high time; longer than ~12.46 ms
 * puts the ADS1232 into standby and the word is lost, and a read that is
 * not finished before the next conversion completes gets bits of two
 * conversions. Masking interrupts for the 25/26 clocks (about 80 gpio
 * calls, a few microseconds on a Cortex-M4) makes both impossible. Channels
 * are read one after the other, interrupts are enabled in between.
 *
 * Errors are conditions, re-evaluated on every poll (the safety supervisor
 * latches them): no DRDY after power-up or calibration, no new data for
 * data_timeout_us while running, DOUT stuck low (still low after the 25th
 * clock), the same code stuck_code_limit times in a row. Saturation is a
 * flag on the sample.
 *
 * Memory: caller-owned gard_fw_ads1232_t, part of gard_fw_t; keeps a pointer to
 * the hal. Time per poll: O(channels), at most 3 x 26 SCLK pulses.
 */
#ifndef GARD_ADS1232_H
#define GARD_ADS1232_H

#include "gard_fw_types.h"
#include "gard_hal.h"

#ifdef __cplusplus
extern "C" {
#endif

#define GARD_FW_ADS1232_CHANNELS 3u
#define GARD_FW_ADS1232_CODE_MAX 0x7FFFFF    /* positive clip               */
#define GARD_FW_ADS1232_CODE_MIN (-0x800000) /* negative clip               */

typedef enum gard_fw_ads1232_phase {
    GARD_FW_ADS1232_OFF = 0,     /* PDWN low                                 */
    GARD_FW_ADS1232_SETTLING,    /* powered or woken, waiting for first DRDY */
    GARD_FW_ADS1232_CALIBRATING, /* 26 SCLKs given, waiting for new data     */
    GARD_FW_ADS1232_TARE,        /* averaging the tare offset                */
    GARD_FW_ADS1232_READY,       /* delivering samples                       */
    GARD_FW_ADS1232_STANDBY      /* SCLK held high on purpose                */
} gard_fw_ads1232_phase_t;

typedef enum gard_fw_ads1232_error {
    GARD_FW_ADS1232_ERR_NONE = 0,
    GARD_FW_ADS1232_ERR_STARTUP_TIMEOUT, /* no DRDY after power-up / wake    */
    GARD_FW_ADS1232_ERR_CAL_TIMEOUT,     /* no DRDY after offset calibration */
    GARD_FW_ADS1232_ERR_NO_DATA,         /* DRDY stopped while running       */
    GARD_FW_ADS1232_ERR_STUCK_LOW,       /* DOUT low after the 25th SCLK     */
    GARD_FW_ADS1232_ERR_STUCK_CODE       /* identical codes, see config      */
} gard_fw_ads1232_error_t;

/* How the 80 SPS force is presented to a 1 kHz tick. */
typedef enum gard_fw_force_estimator {
    GARD_FW_FORCE_HOLD = 0,    /* zero-order hold of the newest sample       */
    GARD_FW_FORCE_EXTRAPOLATE  /* first-order extrapolation from the last two
                                  samples, clamped to one conversion period  */
} gard_fw_force_estimator_t;

typedef struct gard_fw_ads1232_channel_config {
    uint8_t sclk_pin;
    uint8_t dout_pin;
    float rated_force_n;    /* load at rated output (98.0665 N = 10 kg)     */
    float sensitivity_mv_v; /* rated output (1.0 mV/V)                      */
    float polarity;         /* +1 or -1: sign of force per positive code    */
} gard_fw_ads1232_channel_config_t;

typedef struct gard_fw_ads1232_config {
    uint8_t pdwn_pin, speed_pin, gain0_pin, gain1_pin;
    bool rate_80sps;          /* true: 80 SPS (default), false: 10 SPS      */
    uint8_t gain;             /* 1, 2, 64 or 128 (default 128)              */
    float excitation_v;       /* bridge excitation (5 V)                    */
    float vref_v;             /* ADC reference (5 V)                        */
    uint16_t tare_samples;    /* samples averaged at start-up / tare (16)   */
    uint16_t stuck_code_limit;/* identical consecutive codes = stuck (100);
                                 0 disables (noise-free simulation)        */
    uint32_t sclk_delay_us;   /* extra wait per SCLK half period (0)        */
    uint32_t startup_timeout_us; /* 0 = 12 conversion periods               */
    uint32_t cal_timeout_us;     /* 0 = 20 conversion periods               */
    uint32_t data_timeout_us;    /* 0 = 4 conversion periods                */
    uint8_t words_per_poll;      /* most words clocked out per poll, 0 = all (0).
                                    The three convert together; 1 spreads them
                                    over three ticks (a word stays until the
                                    next conversion, 12.5 ms at 80 SPS): a word's
                                    SCLK timing is a large share of an MCU tick
                                    (docs/performance.md), so the port reads one */
    gard_fw_ads1232_channel_config_t channel[GARD_FW_ADS1232_CHANNELS];
} gard_fw_ads1232_config_t;

/* Per-channel state; read-only for users. */
typedef struct gard_fw_ads1232_channel {
    gard_fw_ads1232_phase_t phase;
    gard_fw_ads1232_error_t error;
    bool calibrate_next;   /* first data after settling starts calibration  */
    bool standby_req;      /* enter standby at the next data ready          */
    uint64_t wait_us;      /* phase entry or last sample: timeout origin    */
    bool has_sample;
    int32_t code;          /* newest raw code                               */
    bool saturated;
    uint64_t sample_us;    /* time the newest sample was read               */
    uint32_t seq;          /* samples read so far                           */
    bool has_prev;
    int32_t prev_code;
    uint64_t prev_sample_us;
    int32_t tare_counts;   /* subtracted before scaling                     */
    int64_t tare_sum;
    uint16_t tare_n;
    uint16_t same_run;     /* consecutive repeats of `code`                 */
    float n_per_count;     /* derived: newtons per code, sign included      */
    uint32_t saturations;
} gard_fw_ads1232_channel_t;

typedef struct gard_fw_ads1232 {
    const gard_hal_t *hal;
    gard_fw_ads1232_config_t cfg;
    uint32_t period_us;          /* derived: 12 500 or 100 000              */
    uint32_t startup_timeout_us; /* derived (config or default)             */
    uint32_t cal_timeout_us;
    uint32_t data_timeout_us;
    bool powered;                /* PDWN is high                            */
    uint8_t next_ch;             /* first channel the next poll reads (round robin) */
    gard_fw_ads1232_channel_t ch[GARD_FW_ADS1232_CHANNELS];
} gard_fw_ads1232_t;

/* A force value as the control tick sees it. */
typedef struct gard_fw_force_sample {
    float force_n;     /* tared, calibrated, estimator applied             */
    int32_t code;      /* newest raw code                                  */
    uint32_t age_us;   /* now - time the newest sample was read            */
    uint32_t seq;      /* changes with each new sample                     */
    bool saturated;    /* newest code is at a clip value                   */
    bool valid;        /* there is a sample and the channel has no error   */
} gard_fw_force_sample_t;

/* Defaults: contract pins, 80 SPS, gain 128, 5 V / 5 V, 98.0665 N at
 * 1.0 mV/V for each axis, 16 tare samples. EINVAL on NULL. */
gard_status_t gard_fw_ads1232_config_default(gard_fw_ads1232_config_t *cfg);

/* Validate and copy cfg, drive SCLKs low, PDWN low (power-down), SPEED and
 * GAIN pins per cfg. All channels OFF. EINVAL: NULL, bad hal, pin >= 13,
 * SCLK/DOUT pins not distinct, gain not 1/2/64/128, non-finite or <= 0
 * analog values, polarity not +-1, tare_samples 0 or > 1024. */
gard_status_t gard_fw_ads1232_init(gard_fw_ads1232_t *adc, const gard_hal_t *hal,
                                      const gard_fw_ads1232_config_t *cfg);

/* PDWN high; every channel SETTLING, to calibrate on its first data.
 * ESTATE unless powered down. */
gard_status_t gard_fw_ads1232_start(gard_fw_ads1232_t *adc, uint64_t now_us);

/* PDWN low, SCLKs low, every channel OFF (samples kept, marked by age).
 * Restart with gard_fw_ads1232_start() on a later call (PDWN low >= 1 tick). */
gard_status_t gard_fw_ads1232_power_down(gard_fw_ads1232_t *adc);

/* Request standby: at each channel's next data ready poll() raises SCLK
 * (unread word; SBAS350 enters standby that way) and holds it; the ADC is
 * in standby ~12.46 ms later. Raising SCLK at any other time would be the
 * 26th clock of the last word and start a calibration. ESTATE unless
 * powered. */
gard_status_t gard_fw_ads1232_standby(gard_fw_ads1232_t *adc);

/* SCLKs low again; channels SETTLING (offset calibration is retained, so
 * they go straight to READY on their first data). ESTATE unless in standby. */
gard_status_t gard_fw_ads1232_wake(gard_fw_ads1232_t *adc, uint64_t now_us);

/* Re-measure the tare offset of every channel from the next tare_samples
 * samples. ESTATE unless all channels are READY. */
gard_status_t gard_fw_ads1232_tare(gard_fw_ads1232_t *adc);

/* Advance every channel and read those whose DRDY is low. Returns the number
 * of new samples (0..3) or EINVAL. Never blocks; see the header comment for
 * the critical section. */
int32_t gard_fw_ads1232_poll(gard_fw_ads1232_t *adc, uint64_t now_us);

/* Phase of the slowest channel (OFF < SETTLING < CALIBRATING < TARE <
 * READY), STANDBY if any channel is in standby. OFF for NULL. */
gard_fw_ads1232_phase_t gard_fw_ads1232_phase(const gard_fw_ads1232_t *adc);

/* Force of channel `ch` at `now_us`. EINVAL: NULL, ch >= 3, estimator
 * unknown. ESTATE: no sample yet (out untouched). */
gard_status_t gard_fw_ads1232_sample(const gard_fw_ads1232_t *adc, uint8_t ch,
                                        uint64_t now_us, gard_fw_force_estimator_t estimator,
                                        gard_fw_force_sample_t *out);

#ifdef __cplusplus
}
#endif

#endif /* GARD_ADS1232_H */
