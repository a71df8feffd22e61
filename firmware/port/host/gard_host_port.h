/*
 * gard_host_port.h - the firmware's HAL on a PC, wired to the Python
 * emulator (emulator/rig.py) through cffi "extern Python" callbacks.
 *
 * Time is the emulator's virtual clock: Python stores it in now_us before
 * every call into the firmware and delay_us() asks Python to run the
 * emulator forward. Watchdog kicks are counted here and read by Python
 * after each tick, so the hot path (now_us, kick, critical sections) never
 * leaves C. Everything else (GPIO, CAN) is one Python call per HAL call.
 */
#ifndef GARD_HOST_PORT_H
#define GARD_HOST_PORT_H

#include <stdint.h>

#include "gard_hal.h"

#define GARD_HOST_RX_BATCH 16u

typedef struct gard_host_port {
    gard_hal_t hal;        /* filled by gard_host_port_init; ctx = this port */
    uint64_t now_us;       /* virtual time, written by the emulator side */
    uint32_t kicks;        /* watchdog kicks since start */
    void *py;              /* the emulator side's handle (cffi new_handle) */
    /* Received frames fetched from the emulator in batches: one Python call
     * hands over every pending frame (time does not pass inside a tick). */
    gard_hal_can_frame_t rx[GARD_HOST_RX_BATCH];
    uint32_t rx_n, rx_i;
    uint64_t rx_empty_at;  /* time at which the emulator's queue was seen empty, +1 (0: never) */
} gard_host_port_t;

/* Fill port->hal with the host implementations; port->py = py. */
void gard_host_port_init(gard_host_port_t *port, void *py);

#endif /* GARD_HOST_PORT_H */
