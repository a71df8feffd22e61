/* gard_host_port.c - host HAL over the Python emulator; see gard_host_port.h. */
#include "gard_host_port.h"

#include <stddef.h>

/* Implemented in Python (pygard/sim/hil.py) as cffi extern "Python+C". */
void gard_py_gpio_write(void *py, uint8_t pin, uint8_t level);
uint8_t gard_py_gpio_read(void *py, uint8_t pin);
uint64_t gard_py_delay_us(void *py, uint32_t us);
int32_t gard_py_can_send(void *py, uint32_t id, uint8_t dlc, const uint8_t *data, uint32_t queue);
int32_t gard_py_can_fill(void *py, gard_hal_can_frame_t *frames, uint32_t cap);
uint32_t gard_py_can_status(void *py);
uint32_t gard_py_gpio_clock_in(void *py, uint8_t sclk_pin, uint8_t dout_pin, uint8_t n);

static gard_host_port_t *port_of(void *ctx)
{
    return (gard_host_port_t *)ctx;
}

static void host_gpio_write(void *ctx, uint8_t pin, uint8_t level)
{
    gard_py_gpio_write(port_of(ctx)->py, pin, level);
}

static uint8_t host_gpio_read(void *ctx, uint8_t pin)
{
    return gard_py_gpio_read(port_of(ctx)->py, pin);
}

static uint64_t host_now_us(void *ctx)
{
    return port_of(ctx)->now_us;
}

static void host_delay_us(void *ctx, uint32_t us)
{
    gard_host_port_t *p = port_of(ctx);
    p->now_us = gard_py_delay_us(p->py, us);
}

/* The emulated controller keeps the queues (emulator/canbus.py CanPort: a
 * FIFO each, their heads compete by identifier like bxCAN mailboxes). */
static int32_t host_can_send(void *ctx, const gard_hal_can_frame_t *frame, uint32_t queue)
{
    if (frame == NULL || frame->dlc > GARD_HAL_CAN_MAX_DLC || frame->id > 0x7FFu ||
        queue >= (uint32_t)GARD_HAL_CAN_QUEUES) {
        return -1;
    }
    return gard_py_can_send(port_of(ctx)->py, frame->id, frame->dlc, frame->data, queue);
}

static int32_t host_can_receive(void *ctx, gard_hal_can_frame_t *frame)
{
    gard_host_port_t *p = port_of(ctx);
    if (p->rx_i >= p->rx_n) {
        /* The emulator does not run while C runs (only inside delay_us, which
         * moves now_us): a queue seen empty at this time is still empty. */
        if (p->rx_empty_at == p->now_us + 1u) {
            return 0;
        }
        const int32_t n = gard_py_can_fill(p->py, p->rx, GARD_HOST_RX_BATCH);
        p->rx_i = 0u;
        p->rx_n = n > 0 ? (uint32_t)n : 0u;
        if (n >= 0 && (uint32_t)n < GARD_HOST_RX_BATCH) {
            p->rx_empty_at = p->now_us + 1u;
        }
        if (p->rx_n == 0u) {
            return n < 0 ? n : 0;
        }
    }
    *frame = p->rx[p->rx_i++];
    return 1;
}

static uint32_t host_gpio_clock_in(void *ctx, uint8_t sclk_pin, uint8_t dout_pin, uint8_t n)
{
    return gard_py_gpio_clock_in(port_of(ctx)->py, sclk_pin, dout_pin, n);
}

static uint32_t host_can_status(void *ctx)
{
    return gard_py_can_status(port_of(ctx)->py);
}

static void host_watchdog_kick(void *ctx)
{
    port_of(ctx)->kicks++;
}

/* One thread, no interrupts: the emulator never preempts the firmware. */
static uint32_t host_critical_enter(void *ctx)
{
    (void)ctx;
    return 0u;
}

static void host_critical_exit(void *ctx, uint32_t saved)
{
    (void)ctx;
    (void)saved;
}

void gard_host_port_init(gard_host_port_t *port, void *py)
{
    port->hal.ctx = port;
    port->hal.gpio_write = host_gpio_write;
    port->hal.gpio_read = host_gpio_read;
    port->hal.now_us = host_now_us;
    port->hal.delay_us = host_delay_us;
    port->hal.can_send = host_can_send;
    port->hal.can_receive = host_can_receive;
    port->hal.can_status = host_can_status;
    port->hal.watchdog_kick = host_watchdog_kick;
    port->hal.critical_enter = host_critical_enter;
    port->hal.critical_exit = host_critical_exit;
    port->hal.gpio_clock_in = host_gpio_clock_in;
    port->now_us = 0u;
    port->kicks = 0u;
    port->py = py;
    port->rx_n = 0u;
    port->rx_i = 0u;
    port->rx_empty_at = 0u;
}
