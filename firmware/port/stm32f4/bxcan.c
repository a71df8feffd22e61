/*
 * bxcan.c - CAN1 of the STM32F405 (RM0090 ch. 32) behind the HAL's
 * can_send / can_receive / can_status.
 *
 * The controller has 3 TX mailboxes and a 3-deep RX FIFO per FIFO. The
 * firmware queues up to GARD_FW_CIA402_MAX_FRAMES (10) frames per tick and
 * drops a frame on "no space" (it does not retry), so the HAL's three
 * transmit queues (gard_hal.h) get a software ring each - 16 CONTROL frames
 * (SYNC, RPDOs, NMT, SDO client, EMCY), 2 HEARTBEAT, 8 SERVICE (SDO
 * answers, TPDOs) - and a mailbox each: mailbox k is refilled from ring k
 * in the mailbox-empty interrupt. can_send returns 0 only when that
 * queue's ring is full. On reception the two drives answer each SYNC with 4
 * TPDOs in ~0.5 ms, more than FIFO0 holds, so the FIFO-pending interrupt
 * moves frames into a 32-frame ring that can_receive empties.
 *
 * Order: TXFP = 0, identifier priority between the mailboxes, like the bus
 * itself. With one mailbox per queue a queue keeps its order (the RPDOs
 * leave before the SYNC queued after them, though SYNC 0x080 outranks
 * them), and a mailbox losing arbitration holds back its own queue only:
 * the heartbeat (0x710) under a flood of a PC's requests (0x610) no longer
 * stops the SYNC (with TXFP = 1, request order, it did: the oldest pending
 * mailbox goes first), and SDO answers or TPDOs, however many, hold one
 * mailbox.
 *
 * Concurrency: the rings are written by the CAN interrupts (priority
 * GARD_PORT_PRIO_CAN) and by can_send/can_receive, which run in the tick
 * (SysTick) or in the main loop; the latter sides mask interrupts (PRIMASK)
 * around each ring operation.
 */
#include <stddef.h>

#include "gard_stm32f4_port.h"
#include "stm32f405_regs.h"

#define RX_MASK (GARD_PORT_CAN_RX_RING - 1u)
#define CAN_MODE_WAIT_US 10000u /* entering / leaving initialisation mode */

/* One transmit ring per HAL queue, drained into the mailbox of the same
 * number. Sizes are powers of two. */
static const uint32_t k_tx_size[GARD_HAL_CAN_QUEUES] = {
    GARD_PORT_CAN_TX_RING, GARD_PORT_CAN_HEARTBEAT_RING, GARD_PORT_CAN_SERVICE_RING};

typedef struct can_state {
    gard_hal_can_frame_t rx[GARD_PORT_CAN_RX_RING];
    gard_hal_can_frame_t tx_control[GARD_PORT_CAN_TX_RING];
    gard_hal_can_frame_t tx_heartbeat[GARD_PORT_CAN_HEARTBEAT_RING];
    gard_hal_can_frame_t tx_service[GARD_PORT_CAN_SERVICE_RING];
    uint32_t rx_head, rx_tail; /* free-running; head written by the RX ISR */
    uint32_t tx_head[GARD_HAL_CAN_QUEUES], tx_tail[GARD_HAL_CAN_QUEUES];
    uint32_t sticky;           /* GARD_HAL_CAN_RX_OVERRUN until reported  */
    gard_port_can_stats_t stats;
} can_state_t;

static can_state_t s_can;
GARD_FW_STATIC_ASSERT(sizeof(can_state_t) <= GARD_PORT_CAN_BUDGET_BYTES, can_rings_fit_their_ram_budget);

static gard_hal_can_frame_t *tx_slot(uint32_t q, uint32_t n)
{
    gard_hal_can_frame_t *const ring[GARD_HAL_CAN_QUEUES] = {s_can.tx_control, s_can.tx_heartbeat,
                                                             s_can.tx_service};
    return &ring[q][n & (k_tx_size[q] - 1u)];
}

static uint32_t pack4(const uint8_t *d)
{
    return (uint32_t)d[0] | ((uint32_t)d[1] << 8) | ((uint32_t)d[2] << 16) |
           ((uint32_t)d[3] << 24);
}

static void unpack4(uint32_t w, uint8_t *d)
{
    d[0] = (uint8_t)w;
    d[1] = (uint8_t)(w >> 8);
    d[2] = (uint8_t)(w >> 16);
    d[3] = (uint8_t)(w >> 24);
}

/* Refill every empty mailbox from its queue's ring. Interrupts are masked
 * (can_send) or this is the TX interrupt itself. */
static void tx_pump(void)
{
    const uint32_t empty = (CAN_TSR >> 26) & 7u;
    for (uint32_t m = 0u; m < GARD_HAL_CAN_QUEUES; m++) {
        if ((empty & (1u << m)) != 0u && s_can.tx_tail[m] != s_can.tx_head[m]) {
            const gard_hal_can_frame_t *f = tx_slot(m, s_can.tx_tail[m]);
            CAN_TDTR(m) = f->dlc;
            CAN_TDLR(m) = pack4(&f->data[0]);
            CAN_TDHR(m) = pack4(&f->data[4]);
            CAN_TIR(m) = (f->id << CAN_ID_STD_SHIFT) | CAN_TIR_TXRQ;
            s_can.tx_tail[m]++;
            s_can.stats.tx_frames++;
        }
    }
}

/* Bus-off: whatever is queued is stale by the time the controller has
 * recovered (ABOM), and the firmware is stopping the machine meanwhile
 * (CAN_BUS_OFF): abort the mailboxes and drop the rings, so that only frames
 * queued after the recovery go out. Interrupts masked by the caller. */
static void tx_flush(void)
{
    CAN_TSR = CAN_TSR_ABRQ_ALL;
    for (uint32_t q = 0u; q < GARD_HAL_CAN_QUEUES; q++) {
        s_can.tx_tail[q] = s_can.tx_head[q];
    }
}

int32_t gard_port_can_send(void *ctx, const gard_hal_can_frame_t *frame, uint32_t queue)
{
    uint32_t saved;
    int32_t r;
    (void)ctx;
    if (frame == NULL || frame->id > 0x7FFu || frame->dlc > GARD_HAL_CAN_MAX_DLC ||
        queue >= (uint32_t)GARD_HAL_CAN_QUEUES) {
        return GARD_EINVAL;
    }
    saved = gard_port_irq_save();
    if ((CAN_ESR & CAN_ESR_BOFF) != 0u) {
        tx_flush();
        r = GARD_EIO;
    } else if (s_can.tx_head[queue] - s_can.tx_tail[queue] >= k_tx_size[queue]) {
        s_can.stats.tx_full[queue]++;
        r = 0;
    } else {
        *tx_slot(queue, s_can.tx_head[queue]) = *frame;
        s_can.tx_head[queue]++;
        tx_pump();
        r = 1;
    }
    gard_port_irq_restore(saved);
    return r;
}

int32_t gard_port_can_receive(void *ctx, gard_hal_can_frame_t *frame)
{
    uint32_t saved;
    int32_t r = 0;
    (void)ctx;
    if (frame == NULL) {
        return GARD_EINVAL;
    }
    saved = gard_port_irq_save();
    if (s_can.rx_tail != s_can.rx_head) {
        *frame = s_can.rx[s_can.rx_tail & RX_MASK];
        s_can.rx_tail++;
        r = 1;
    }
    gard_port_irq_restore(saved);
    return r;
}

#ifdef GARD_PORT_QEMU_SMOKE
/* QEMU has no bxCAN: the smoke test puts a frame where the RX interrupt
 * would, to measure can_receive's path with a frame. */
void gard_port_smoke_can_rx(const gard_hal_can_frame_t *frame)
{
    const uint32_t saved = gard_port_irq_save();
    s_can.rx[s_can.rx_head & RX_MASK] = *frame;
    s_can.rx_head++;
    gard_port_irq_restore(saved);
}
#endif

uint32_t gard_port_can_status(void *ctx)
{
    const uint32_t esr = CAN_ESR;
    uint32_t saved;
    uint32_t st = 0u;
    (void)ctx;
    if ((esr & CAN_ESR_BOFF) != 0u) {
        st |= GARD_HAL_CAN_BUS_OFF;
    }
    if ((esr & CAN_ESR_EPVF) != 0u) {
        st |= GARD_HAL_CAN_ERROR_PASSIVE;
    }
    saved = gard_port_irq_save();
    if ((st & GARD_HAL_CAN_BUS_OFF) != 0u) {
        tx_flush();
    }
    st |= s_can.sticky;
    s_can.sticky = 0u;
    gard_port_irq_restore(saved);
    return st;
}

void gard_port_can_stats(gard_port_can_stats_t *out)
{
    uint32_t saved;
    if (out == NULL) {
        return;
    }
    saved = gard_port_irq_save();
    *out = s_can.stats;
    gard_port_irq_restore(saved);
}

void CAN1_TX_IRQHandler(void)
{
    const uint32_t tsr = CAN_TSR;
    uint32_t m;
    for (m = 0u; m < 3u; m++) {
        if ((tsr & (1u << (3u + 8u * m))) != 0u) {
            s_can.stats.tx_errors++;
        }
    }
    CAN_TSR = tsr & CAN_TSR_RQCP_ALL; /* clears RQCP/TXOK/ALST/TERR */
    tx_pump();
}

void CAN1_RX0_IRQHandler(void)
{
    uint32_t n;
    for (n = 0u; n < 3u && (CAN_RF0R & CAN_RF0R_FMP_MASK) != 0u; n++) {
        const uint32_t rir = CAN_RI0R;
        const uint32_t rdtr = CAN_RDT0R;
        const uint32_t lo = CAN_RDL0R;
        const uint32_t hi = CAN_RDH0R;
        uint32_t k;
        CAN_RF0R = CAN_RF0R_RFOM;
        for (k = 0u; k < 16u && (CAN_RF0R & CAN_RF0R_RFOM) != 0u; k++) {
            /* the output mailbox is released within a few APB cycles */
        }
        if ((rir & (CAN_RIR_IDE | CAN_RIR_RTR)) != 0u) {
            s_can.stats.rx_ignored++;
            continue;
        }
        if (s_can.rx_head - s_can.rx_tail >= GARD_PORT_CAN_RX_RING) {
            s_can.stats.rx_lost++;
            s_can.sticky |= GARD_HAL_CAN_RX_OVERRUN;
            continue;
        }
        {
            gard_hal_can_frame_t *f = &s_can.rx[s_can.rx_head & RX_MASK];
            const uint32_t dlc = rdtr & 0xFu;
            f->id = rir >> CAN_ID_STD_SHIFT;
            f->dlc = (uint8_t)(dlc > GARD_HAL_CAN_MAX_DLC ? GARD_HAL_CAN_MAX_DLC : dlc);
            unpack4(lo, &f->data[0]);
            unpack4(hi, &f->data[4]);
        }
        s_can.rx_head++;
        s_can.stats.rx_frames++;
    }
    if ((CAN_RF0R & CAN_RF0R_FOVR) != 0u) {
        CAN_RF0R = CAN_RF0R_FOVR;
        s_can.stats.rx_lost++;
        s_can.sticky |= GARD_HAL_CAN_RX_OVERRUN;
    }
}

static int wait_msr(uint32_t mask, uint32_t want)
{
    const uint32_t start = gard_port_us32();
    while ((CAN_MSR & mask) != want) {
        if (gard_port_us32() - start > CAN_MODE_WAIT_US) {
            return 0;
        }
        gard_port_watchdog_kick();
    }
    return 1;
}

gard_status_t gard_port_can_init(void)
{
    gard_status_t st = GARD_OK;

    RCC_AHB1ENR |= RCC_AHB1ENR_GPIOBEN;
    RCC_APB1ENR |= RCC_APB1ENR_CAN1EN;
    (void)RCC_APB1ENR;

    /* PB8 = CAN1_RX (pull-up: reads recessive without a transceiver),
     * PB9 = CAN1_TX, both AF9. */
    GPIO_AFRH(GPIOB_BASE) = (GPIO_AFRH(GPIOB_BASE) & ~0xFFu) | (GPIO_AF9_CAN1 << 0) |
                            (GPIO_AF9_CAN1 << 4);
    GPIO_PUPDR(GPIOB_BASE) = (GPIO_PUPDR(GPIOB_BASE) & ~(0xFu << 16)) | (GPIO_PULL_UP << 16);
    GPIO_OSPEEDR(GPIOB_BASE) |= GPIO_SPEED_HIGH << 18;
    GPIO_MODER(GPIOB_BASE) = (GPIO_MODER(GPIOB_BASE) & ~(0xFu << 16)) | (GPIO_MODE_AF << 16) |
                             (GPIO_MODE_AF << 18);

    /* out of sleep, into initialisation */
    CAN_MCR = (CAN_MCR & ~CAN_MCR_SLEEP) | CAN_MCR_INRQ;
    if (!wait_msr(CAN_MSR_INAK | CAN_MSR_SLAK, CAN_MSR_INAK)) {
        st = GARD_ETIMEOUT;
    }
    /* TX by identifier priority (TXFP = 0, one mailbox per HAL queue: see
     * the top of the file), automatic bus-off recovery (128 x 11 recessive
     * bits; the firmware latches CAN_BUS_OFF meanwhile), automatic
     * retransmission, FIFO overwrite on overrun, frozen while debugging. */
    CAN_MCR = CAN_MCR_INRQ | CAN_MCR_ABOM | CAN_MCR_DBF;
    /* 1 Mbit/s: 42 MHz / 3 = 14 MHz, 1 + 11 + 2 = 14 tq per bit; sample
     * point at 12/14 = 85.7 % (CiA 301 recommends 87.5 %; 42 MHz offers
     * 14 or 21 tq, both 85.7 %); SJW 1 tq. */
    CAN_BTR = CAN_BTR_SJW(1u) | CAN_BTR_TS2(2u) | CAN_BTR_TS1(11u) | CAN_BTR_BRP(3u);

    /* Filter bank 0: 32-bit mask mode, mask 0 = accept everything, to
     * FIFO0. The CiA 402 master sorts frames by COB-ID itself. */
    CAN_FMR |= CAN_FMR_FINIT;
    CAN_FA1R &= ~1u;
    CAN_FS1R |= 1u;
    CAN_FM1R &= ~1u;
    CAN_FFA1R &= ~1u;
    CAN_F0R1 = 0u;
    CAN_F0R2 = 0u;
    CAN_FA1R |= 1u;
    CAN_FMR &= ~CAN_FMR_FINIT;

    CAN_IER = CAN_IER_TMEIE | CAN_IER_FMPIE0 | CAN_IER_FOVIE0;

    /* leave initialisation: needs 11 recessive bits on CAN_RX */
    CAN_MCR &= ~CAN_MCR_INRQ;
    if (!wait_msr(CAN_MSR_INAK, 0u)) {
        st = GARD_ETIMEOUT;
    }
    return st;
}
