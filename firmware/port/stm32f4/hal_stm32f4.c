/*
 * hal_stm32f4.c - the gard_hal_t of the STM32F405 port: GPIO (pin table of
 * docs/firmware.md), the microsecond clock (TIM2), the independent watchdog,
 * PRIMASK critical sections, the SysTick control tick; CAN is in bxcan.c.
 *
 * The HAL and its context are the port's single instance (file statics).
 */
#include <stddef.h>

#include "gard_stm32f4_port.h"
#include "stm32f405_regs.h"

/* --- pins ------------------------------------------------------------- */

typedef struct port_pin {
    uint32_t gpio;   /* GPIOx base            */
    uint8_t bit;     /* 0..15                 */
    uint8_t output;  /* 1 = push-pull output  */
    uint8_t pull_up; /* inputs: 1 = pull-up   */
} port_pin_t;

/* DOUT/DRDY inputs are pulled up so that an unplugged ADC reads "no data"
 * (the driver's DRDY timeout) rather than "data ready, stuck low"; the home
 * switches are normally-closed to GND with a pull-up, so an open switch
 * and a broken wire both read 1 = actuated. DRIVE_ENABLE needs an external
 * pull-down: it floats from reset until gard_port_gpio_init. */
static const port_pin_t k_pins[GARD_HAL_PIN_COUNT] = {
    [GARD_HAL_PIN_ADC_X_SCLK] = {GPIOC_BASE, 0u, 1u, 0u},
    [GARD_HAL_PIN_ADC_X_DOUT] = {GPIOC_BASE, 1u, 0u, 1u},
    [GARD_HAL_PIN_ADC_Y_SCLK] = {GPIOC_BASE, 2u, 1u, 0u},
    [GARD_HAL_PIN_ADC_Y_DOUT] = {GPIOC_BASE, 3u, 0u, 1u},
    [GARD_HAL_PIN_ADC_Z_SCLK] = {GPIOC_BASE, 4u, 1u, 0u},
    [GARD_HAL_PIN_ADC_Z_DOUT] = {GPIOC_BASE, 5u, 0u, 1u},
    [GARD_HAL_PIN_ADC_PDWN] = {GPIOC_BASE, 6u, 1u, 0u},
    [GARD_HAL_PIN_ADC_SPEED] = {GPIOC_BASE, 7u, 1u, 0u},
    [GARD_HAL_PIN_ADC_GAIN0] = {GPIOC_BASE, 8u, 1u, 0u},
    [GARD_HAL_PIN_ADC_GAIN1] = {GPIOC_BASE, 9u, 1u, 0u},
    [GARD_HAL_PIN_LIMIT_X] = {GPIOB_BASE, 12u, 0u, 1u},
    [GARD_HAL_PIN_LIMIT_Y] = {GPIOB_BASE, 13u, 0u, 1u},
    [GARD_HAL_PIN_DRIVE_ENABLE] = {GPIOB_BASE, 14u, 1u, 0u},
};

/* >= 17 core cycles = 100 ns at 168 MHz: every pass of the loop loads and
 * stores the volatile counter and branches (>= 6 cycles, slower with flash
 * wait states, never faster). The ADS1232 needs SCLK high and low >= 100 ns
 * each and DOUT is valid <= 50 ns after the rising edge (SBAS350). */
#define PIN_SETTLE_LOOPS 3u

static void pin_settle(void)
{
    volatile uint32_t n;
    for (n = PIN_SETTLE_LOOPS; n != 0u; n--) {
    }
}

static void mode_bits(uint32_t gpio, uint8_t bit, uint32_t mode, uint32_t pull, uint32_t speed)
{
    const uint32_t sh = 2u * bit;
    GPIO_PUPDR(gpio) = (GPIO_PUPDR(gpio) & ~(3u << sh)) | (pull << sh);
    GPIO_OSPEEDR(gpio) = (GPIO_OSPEEDR(gpio) & ~(3u << sh)) | (speed << sh);
    GPIO_OTYPER(gpio) &= ~(1u << bit);
    GPIO_MODER(gpio) = (GPIO_MODER(gpio) & ~(3u << sh)) | (mode << sh);
}

void gard_port_gpio_init(void)
{
    uint8_t i;
    RCC_AHB1ENR |= RCC_AHB1ENR_GPIOBEN | RCC_AHB1ENR_GPIOCEN;
    (void)RCC_AHB1ENR;
    for (i = 0u; i < (uint8_t)GARD_HAL_PIN_COUNT; i++) {
        const port_pin_t *p = &k_pins[i];
        if (p->output) {
            /* level first, so the pin never drives 1 on the way */
            GPIO_BSRR(p->gpio) = 1u << (p->bit + 16u);
            mode_bits(p->gpio, p->bit, GPIO_MODE_OUTPUT, GPIO_PULL_NONE, GPIO_SPEED_HIGH);
        } else {
            mode_bits(p->gpio, p->bit, GPIO_MODE_INPUT,
                      p->pull_up ? GPIO_PULL_UP : GPIO_PULL_NONE, 0u);
        }
    }
}

void gard_port_gpio_safe(void)
{
    const port_pin_t *p = &k_pins[GARD_HAL_PIN_DRIVE_ENABLE];
    GPIO_BSRR(p->gpio) = 1u << (p->bit + 16u);
}

static void port_gpio_write(void *ctx, uint8_t pin, uint8_t level)
{
    (void)ctx;
    if (pin < (uint8_t)GARD_HAL_PIN_COUNT && k_pins[pin].output) {
        const port_pin_t *p = &k_pins[pin];
        GPIO_BSRR(p->gpio) = 1u << (level ? p->bit : p->bit + 16u);
        (void)GPIO_ODR(p->gpio); /* the write has reached the port */
        pin_settle();
    }
}

/* An unknown pin reads 1: "not ready" for a DOUT, "actuated" for a
 * switch, both of which stop the machine. */
static uint8_t port_gpio_read(void *ctx, uint8_t pin)
{
    (void)ctx;
    if (pin >= (uint8_t)GARD_HAL_PIN_COUNT) {
        return 1u;
    }
    return (uint8_t)((GPIO_IDR(k_pins[pin].gpio) >> k_pins[pin].bit) & 1u);
}

/* The ADS1232 word in one call: the same pin sequence as the driver's
 * bit-banged loop without 78 indirect calls, so its critical section is
 * ~26 x 2 x 150 ns instead of several times that. */
static uint32_t port_gpio_clock_in(void *ctx, uint8_t sclk_pin, uint8_t dout_pin, uint8_t n)
{
    uint32_t bits = 0u;
    (void)ctx;
    if (sclk_pin >= (uint8_t)GARD_HAL_PIN_COUNT || !k_pins[sclk_pin].output ||
        dout_pin >= (uint8_t)GARD_HAL_PIN_COUNT || n == 0u || n > 32u) {
        return 0xFFFFFFFFu;
    }
    {
        const uint32_t sg = k_pins[sclk_pin].gpio;
        const uint32_t set = 1u << k_pins[sclk_pin].bit;
        const uint32_t clr = set << 16;
        const uint32_t dg = k_pins[dout_pin].gpio;
        const uint8_t db = k_pins[dout_pin].bit;
        for (uint8_t i = 0u; i < n; i++) {
            GPIO_BSRR(sg) = set;
            (void)GPIO_ODR(sg);
            pin_settle();
            bits = (bits << 1) | ((GPIO_IDR(dg) >> db) & 1u);
            GPIO_BSRR(sg) = clr;
            (void)GPIO_ODR(sg);
            pin_settle();
        }
    }
    return bits;
}

/* --- time --------------------------------------------------------------- */

typedef struct port_state {
    gard_hal_t hal;
    uint64_t us_high;  /* upper 32 bits of the microsecond clock */
    uint32_t us_last;  /* TIM2 at the previous now_us()          */
    uint32_t kicks;
    uint32_t reset_flags;
    uint8_t reset_read;
    uint8_t hal_ready;
} port_state_t;

static port_state_t s_port;
GARD_FW_STATIC_ASSERT(sizeof(port_state_t) <= GARD_PORT_HAL_BUDGET_BYTES, hal_context_fits_its_ram_budget);

void gard_port_time_init(void)
{
    RCC_APB1ENR |= RCC_APB1ENR_TIM2EN;
    (void)RCC_APB1ENR;
    TIM_CR1(TIM2_BASE) = 0u;
    TIM_PSC(TIM2_BASE) = GARD_PORT_TIM2_CLK_HZ / 1000000u - 1u;
    TIM_ARR(TIM2_BASE) = 0xFFFFFFFFu;
    TIM_EGR(TIM2_BASE) = TIM_EGR_UG; /* load the prescaler now */
    TIM_CNT(TIM2_BASE) = 0u;
    TIM_CR1(TIM2_BASE) = TIM_CR1_CEN;
}

uint32_t gard_port_us32(void)
{
    return TIM_CNT(TIM2_BASE);
}

static uint32_t port_critical_enter(void *ctx)
{
    (void)ctx;
    return gard_port_irq_save();
}

static void port_critical_exit(void *ctx, uint32_t saved)
{
    (void)ctx;
    gard_port_irq_restore(saved);
}

/* 64 bits from the 32-bit TIM2: a wrap is seen as the counter going
 * backwards. Needs a call at least every 71.6 minutes, which the 1 kHz
 * tick guarantees; masked because the tick (interrupt) and the main loop
 * both call it. */
static uint64_t port_now_us(void *ctx)
{
    port_state_t *p = (port_state_t *)ctx;
    uint32_t saved = gard_port_irq_save();
    uint32_t cnt = TIM_CNT(TIM2_BASE);
    uint64_t now;
    if (cnt < p->us_last) {
        p->us_high += 1ull << 32;
    }
    p->us_last = cnt;
    now = p->us_high | cnt;
    gard_port_irq_restore(saved);
    return now;
}

/* At least `us` microseconds: counting us + 1 edges of the 1 MHz clock
 * covers a start just before an edge. */
static void port_delay_us(void *ctx, uint32_t us)
{
    const uint32_t start = TIM_CNT(TIM2_BASE);
    (void)ctx;
    if (us == 0u) {
        return;
    }
    if (us == 0xFFFFFFFFu) {
        us--;
    }
    /* elapsed modulo 2^32, correct across a wrap of the counter */
    // cppcheck-suppress unsignedPositive
    while (TIM_CNT(TIM2_BASE) - start <= us) {
    }
}

/* --- watchdog ----------------------------------------------------------- */

/* LSI 32 kHz nominal (17..47 kHz over temperature and parts, DS8626) / 4
 * = 8 counts per ms. The default 10 ms nominal (6.8 ms at the fastest LSI)
 * tolerates several missed ticks (the supervisor's TICK_MISSED is 2.5 ms)
 * and opens the relay (reset) long before the drives' own heartbeat
 * consumer (300 ms) would stop them. Anything that blocks the tick or the
 * main loop for longer resets the MCU: see docs/firmware.md on map edits. */
#ifndef GARD_PORT_WATCHDOG_MS
#define GARD_PORT_WATCHDOG_MS 10u
#endif
#define IWDG_PRESCALER_DIV4 0u
#define IWDG_RELOAD (GARD_PORT_WATCHDOG_MS * 8u - 1u)
#if IWDG_RELOAD > 4095u
#error "GARD_PORT_WATCHDOG_MS: at most 512 ms with the /4 prescaler"
#endif

void gard_port_watchdog_start(void)
{
    uint32_t n;
    DBGMCU_APB1_FZ |= DBGMCU_APB1_FZ_IWDG;
    IWDG_KR = IWDG_KEY_START; /* also starts the LSI */
    IWDG_KR = IWDG_KEY_UNLOCK;
    IWDG_PR = IWDG_PRESCALER_DIV4;
    IWDG_RLR = IWDG_RELOAD;
    for (n = 0u; n < 100000u && IWDG_SR != 0u; n++) {
        /* PVU/RVU: the values cross into the LSI domain (~5 LSI periods) */
    }
    IWDG_KR = IWDG_KEY_KICK;
}

void gard_port_watchdog_kick(void)
{
    IWDG_KR = IWDG_KEY_KICK;
}

/* The boot's facts for the host (object 0x2001): why the MCU reset, from
 * RCC_CSR's flags (a power-on also sets PIN and BOR, a watchdog reset also
 * PIN: the most specific wins), and the brown-out and read-out protection
 * levels the option bytes hold. A device for patients wants BOR level 3
 * (2.70 V: the core stays in reset below the 168 MHz / 5 wait-state range)
 * and RDP >= 1; both are programmed with the option bytes (docs/firmware.md,
 * "Before the first flash"), not by the firmware. */
void gard_port_platform(gard_fw_platform_t *p)
{
    const uint32_t f = gard_port_reset_flags();
    const uint32_t opt = FLASH_OPTCR;
    const uint32_t rdp = FLASH_OPTCR_RDP(opt);
    static const uint8_t k_bor[4] = {3u, 2u, 1u, 0u};
    if ((f & RCC_CSR_IWDGRSTF) != 0u) {
        p->reset_cause = GARD_FW_RESET_WATCHDOG;
    } else if ((f & RCC_CSR_WWDGRSTF) != 0u) {
        p->reset_cause = GARD_FW_RESET_WINDOW_WATCHDOG;
    } else if ((f & RCC_CSR_LPWRRSTF) != 0u) {
        p->reset_cause = GARD_FW_RESET_LOW_POWER;
    } else if ((f & RCC_CSR_SFTRSTF) != 0u) {
        p->reset_cause = GARD_FW_RESET_SOFTWARE;
    } else if ((f & RCC_CSR_PORRSTF) != 0u) {
        p->reset_cause = GARD_FW_RESET_POWER_ON;
    } else if ((f & RCC_CSR_BORRSTF) != 0u) {
        p->reset_cause = GARD_FW_RESET_BROWN_OUT;
    } else if ((f & RCC_CSR_PINRSTF) != 0u) {
        p->reset_cause = GARD_FW_RESET_PIN;
    } else {
        p->reset_cause = GARD_FW_RESET_UNKNOWN;
    }
    p->brown_out_level = k_bor[FLASH_OPTCR_BOR_LEV(opt)];
    p->readout_protect = rdp == 0xAAu ? 0u : (rdp == 0xCCu ? 2u : 1u);
}

static void port_watchdog_kick(void *ctx)
{
    port_state_t *p = (port_state_t *)ctx;
    IWDG_KR = IWDG_KEY_KICK;
    p->kicks++;
}

uint32_t gard_port_watchdog_kicks(void)
{
    return s_port.kicks;
}

uint32_t gard_port_reset_flags(void)
{
    if (!s_port.reset_read) {
        s_port.reset_flags = RCC_CSR & RCC_CSR_FLAGS_MASK;
        RCC_CSR |= RCC_CSR_RMVF;
        s_port.reset_read = 1u;
    }
    return s_port.reset_flags;
}

/* --- tick --------------------------------------------------------------- */

static void nvic_enable(uint32_t irq, uint32_t prio)
{
    NVIC_IPR_BYTE(irq) = STM32_PRIO(prio);
    NVIC_ISER(irq / 32u) = 1u << (irq % 32u);
}

void gard_port_tick_start(void)
{
    nvic_enable(STM32_IRQ_CAN1_TX, GARD_PORT_PRIO_CAN);
    nvic_enable(STM32_IRQ_CAN1_RX0, GARD_PORT_PRIO_CAN);
    SCB_SHPR3 = (SCB_SHPR3 & 0x00FFFFFFu) | ((uint32_t)STM32_PRIO(GARD_PORT_PRIO_TICK) << 24);
    SYST_RVR = GARD_PORT_SYSCLK_HZ / GARD_PORT_TICK_HZ - 1u;
    SYST_CVR = 0u;
    SYST_CSR = SYST_CSR_CLKSOURCE_CPU | SYST_CSR_TICKINT | SYST_CSR_ENABLE;
}

void SysTick_Handler(void)
{
    gard_port_on_tick();
}

/* --- the HAL -------------------------------------------------------------- */

const gard_hal_t *gard_port_hal(void)
{
    if (!s_port.hal_ready) {
        gard_hal_t *h = &s_port.hal;
        h->ctx = &s_port;
        h->gpio_write = port_gpio_write;
        h->gpio_read = port_gpio_read;
        h->now_us = port_now_us;
        h->delay_us = port_delay_us;
        h->can_send = gard_port_can_send;
        h->can_receive = gard_port_can_receive;
        h->can_status = gard_port_can_status;
        h->watchdog_kick = port_watchdog_kick;
        h->critical_enter = port_critical_enter;
        h->critical_exit = port_critical_exit;
        h->gpio_clock_in = port_gpio_clock_in;
        s_port.us_last = TIM_CNT(TIM2_BASE);
        s_port.hal_ready = 1u;
    }
    return &s_port.hal;
}
