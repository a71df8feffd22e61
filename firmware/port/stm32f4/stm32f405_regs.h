/*
 * stm32f405_regs.h - the few STM32F405 / Cortex-M4 registers the port uses,
 * written from the reference manual (RM0090 rev 19, section numbers below)
 * and the Cortex-M4 generic user guide. No vendor header, nothing fetched.
 *
 * Registers are reached as GARD_REG(base + offset): one volatile 32-bit
 * access each. Only the bits this port touches are named.
 */
#ifndef GARD_STM32F405_REGS_H
#define GARD_STM32F405_REGS_H

#include <stdint.h>

#define GARD_REG(addr) (*(volatile uint32_t *)(uintptr_t)(addr))

/* --- memory map (RM0090 2.3) ----------------------------------------- */
#define STM32_FLASH_BASE 0x08000000u
#define STM32_SRAM_BASE 0x20000000u /* SRAM1 112 KB + SRAM2 16 KB */
#define STM32_CCM_BASE 0x10000000u  /* 64 KB core-coupled, D-bus only */

/* --- RCC (RM0090 7.3) --------------------------------------------------- */
#define RCC_BASE 0x40023800u
#define RCC_CR GARD_REG(RCC_BASE + 0x00u)
#define RCC_CR_HSION (1u << 0)
#define RCC_CR_HSEON (1u << 16)
#define RCC_CR_HSERDY (1u << 17)
#define RCC_CR_HSEBYP (1u << 18)
#define RCC_CR_PLLON (1u << 24)
#define RCC_CR_PLLRDY (1u << 25)
#define RCC_PLLCFGR GARD_REG(RCC_BASE + 0x04u)
#define RCC_PLLCFGR_M(m) ((uint32_t)(m) << 0)         /* 2..63, VCO in = 1..2 MHz */
#define RCC_PLLCFGR_N(n) ((uint32_t)(n) << 6)         /* 50..432               */
#define RCC_PLLCFGR_P(p) ((uint32_t)((p) / 2u - 1u) << 16) /* 2, 4, 6, 8       */
#define RCC_PLLCFGR_SRC_HSE (1u << 22)
#define RCC_PLLCFGR_Q(q) ((uint32_t)(q) << 24)        /* 2..15: 48 MHz domain  */
#define RCC_CFGR GARD_REG(RCC_BASE + 0x08u)
#define RCC_CFGR_SW_MASK (3u << 0)
#define RCC_CFGR_SW_PLL (2u << 0)
#define RCC_CFGR_SWS_MASK (3u << 2)
#define RCC_CFGR_SWS_PLL (2u << 2)
#define RCC_CFGR_HPRE_DIV1 (0u << 4)
#define RCC_CFGR_PPRE1_DIV4 (5u << 10)
#define RCC_CFGR_PPRE2_DIV2 (4u << 13)
#define RCC_CFGR_PRE_MASK ((0xFu << 4) | (7u << 10) | (7u << 13))
#define RCC_AHB1ENR GARD_REG(RCC_BASE + 0x30u)
#define RCC_AHB1ENR_GPIOBEN (1u << 1)
#define RCC_AHB1ENR_GPIOCEN (1u << 2)
#define RCC_AHB1ENR_CCMDATARAMEN (1u << 20) /* set at reset */
#define RCC_APB1ENR GARD_REG(RCC_BASE + 0x40u)
#define RCC_APB1ENR_TIM2EN (1u << 0)
#define RCC_APB1ENR_CAN1EN (1u << 25)
#define RCC_APB1ENR_PWREN (1u << 28)
#define RCC_CSR GARD_REG(RCC_BASE + 0x74u)
#define RCC_CSR_RMVF (1u << 24)
#define RCC_CSR_FLAGS_MASK (0xFEu << 24) /* BORRSTF .. LPWRRSTF */
#define RCC_CSR_BORRSTF (1u << 25)
#define RCC_CSR_PINRSTF (1u << 26)
#define RCC_CSR_PORRSTF (1u << 27)
#define RCC_CSR_SFTRSTF (1u << 28)
#define RCC_CSR_IWDGRSTF (1u << 29)
#define RCC_CSR_WWDGRSTF (1u << 30)
#define RCC_CSR_LPWRRSTF (1u << 31)

/* --- PWR (RM0090 5.4) --------------------------------------------------- */
#define PWR_CR GARD_REG(0x40007000u)
#define PWR_CR_VOS (1u << 14) /* regulator scale 1: needed for 168 MHz */

/* --- FLASH interface (RM0090 3.9) -------------------------------------- */
#define FLASH_ACR GARD_REG(0x40023C00u)
/* Option control register: the option bytes as loaded at reset (RM0090 3.9.10) */
#define FLASH_OPTCR GARD_REG(0x40023C14u)
#define FLASH_OPTCR_BOR_LEV(v) (((v) >> 2) & 3u) /* 3 off, 2 level 1, 1 level 2, 0 level 3 */
#define FLASH_OPTCR_RDP(v) (((v) >> 8) & 0xFFu)  /* 0xAA level 0, 0xCC level 2, else 1 */
#define FLASH_ACR_LATENCY_MASK 7u
#define FLASH_ACR_LATENCY_5WS 5u /* 150 < HCLK <= 168 MHz at 2.7-3.6 V (table 10) */
#define FLASH_ACR_PRFTEN (1u << 8)
#define FLASH_ACR_ICEN (1u << 9)
#define FLASH_ACR_DCEN (1u << 10)

/* --- GPIO (RM0090 8.4) -------------------------------------------------- */
#define GPIOB_BASE 0x40020400u
#define GPIOC_BASE 0x40020800u
#define GPIO_MODER(b) GARD_REG((b) + 0x00u)
#define GPIO_OTYPER(b) GARD_REG((b) + 0x04u)
#define GPIO_OSPEEDR(b) GARD_REG((b) + 0x08u)
#define GPIO_PUPDR(b) GARD_REG((b) + 0x0Cu)
#define GPIO_IDR(b) GARD_REG((b) + 0x10u)
#define GPIO_ODR(b) GARD_REG((b) + 0x14u)
#define GPIO_BSRR(b) GARD_REG((b) + 0x18u)
#define GPIO_AFRH(b) GARD_REG((b) + 0x24u)
#define GPIO_MODE_INPUT 0u
#define GPIO_MODE_OUTPUT 1u
#define GPIO_MODE_AF 2u
#define GPIO_PULL_NONE 0u
#define GPIO_PULL_UP 1u
#define GPIO_SPEED_HIGH 2u
#define GPIO_AF9_CAN1 9u

/* --- TIM2 (general-purpose, 32-bit; RM0090 18.4) ------------------------ */
#define TIM2_BASE 0x40000000u
#define TIM_CR1(b) GARD_REG((b) + 0x00u)
#define TIM_CR1_CEN (1u << 0)
#define TIM_EGR(b) GARD_REG((b) + 0x14u)
#define TIM_EGR_UG (1u << 0)
#define TIM_CNT(b) GARD_REG((b) + 0x24u)
#define TIM_PSC(b) GARD_REG((b) + 0x28u)
#define TIM_ARR(b) GARD_REG((b) + 0x2Cu)

/* --- IWDG (RM0090 19.4) ------------------------------------------------- */
#define IWDG_KR GARD_REG(0x40003000u)
#define IWDG_PR GARD_REG(0x40003004u)
#define IWDG_RLR GARD_REG(0x40003008u)
#define IWDG_SR GARD_REG(0x4000300Cu)
#define IWDG_KEY_START 0xCCCCu
#define IWDG_KEY_UNLOCK 0x5555u
#define IWDG_KEY_KICK 0xAAAAu

/* --- DBGMCU (RM0090 38.16) ---------------------------------------------- */
#define DBGMCU_APB1_FZ GARD_REG(0xE0042008u)
#define DBGMCU_APB1_FZ_IWDG (1u << 12) /* IWDG stops while the core is halted */

/* --- bxCAN1 (RM0090 32.9) ----------------------------------------------- */
#define CAN1_BASE 0x40006400u
#define CAN_MCR GARD_REG(CAN1_BASE + 0x000u)
#define CAN_MCR_INRQ (1u << 0)
#define CAN_MCR_SLEEP (1u << 1)
#define CAN_MCR_TXFP (1u << 2)
#define CAN_MCR_ABOM (1u << 6)
#define CAN_MCR_DBF (1u << 16)
#define CAN_MSR GARD_REG(CAN1_BASE + 0x004u)
#define CAN_MSR_INAK (1u << 0)
#define CAN_MSR_SLAK (1u << 1)
#define CAN_TSR GARD_REG(CAN1_BASE + 0x008u)
#define CAN_TSR_RQCP_ALL ((1u << 0) | (1u << 8) | (1u << 16))
#define CAN_TSR_ABRQ_ALL ((1u << 7) | (1u << 15) | (1u << 23))
#define CAN_TSR_TERR_ALL ((1u << 3) | (1u << 11) | (1u << 19))
#define CAN_TSR_CODE(tsr) (((tsr) >> 24) & 3u)
#define CAN_TSR_TME_ALL (7u << 26)
#define CAN_RF0R GARD_REG(CAN1_BASE + 0x00Cu)
#define CAN_RF0R_FMP_MASK 3u
#define CAN_RF0R_FOVR (1u << 4)
#define CAN_RF0R_RFOM (1u << 5)
#define CAN_IER GARD_REG(CAN1_BASE + 0x014u)
#define CAN_IER_TMEIE (1u << 0)
#define CAN_IER_FMPIE0 (1u << 1)
#define CAN_IER_FOVIE0 (1u << 3)
#define CAN_ESR GARD_REG(CAN1_BASE + 0x018u)
#define CAN_ESR_EPVF (1u << 1)
#define CAN_ESR_BOFF (1u << 2)
#define CAN_BTR GARD_REG(CAN1_BASE + 0x01Cu)
#define CAN_BTR_BRP(n) ((uint32_t)((n) - 1u) << 0)
#define CAN_BTR_TS1(n) ((uint32_t)((n) - 1u) << 16)
#define CAN_BTR_TS2(n) ((uint32_t)((n) - 1u) << 20)
#define CAN_BTR_SJW(n) ((uint32_t)((n) - 1u) << 24)
#define CAN_TIR(m) GARD_REG(CAN1_BASE + 0x180u + 0x10u * (m))
#define CAN_TDTR(m) GARD_REG(CAN1_BASE + 0x184u + 0x10u * (m))
#define CAN_TDLR(m) GARD_REG(CAN1_BASE + 0x188u + 0x10u * (m))
#define CAN_TDHR(m) GARD_REG(CAN1_BASE + 0x18Cu + 0x10u * (m))
#define CAN_TIR_TXRQ (1u << 0)
#define CAN_RI0R GARD_REG(CAN1_BASE + 0x1B0u)
#define CAN_RDT0R GARD_REG(CAN1_BASE + 0x1B4u)
#define CAN_RDL0R GARD_REG(CAN1_BASE + 0x1B8u)
#define CAN_RDH0R GARD_REG(CAN1_BASE + 0x1BCu)
#define CAN_RIR_RTR (1u << 1)
#define CAN_RIR_IDE (1u << 2)
#define CAN_ID_STD_SHIFT 21u
#define CAN_FMR GARD_REG(CAN1_BASE + 0x200u)
#define CAN_FMR_FINIT (1u << 0)
#define CAN_FM1R GARD_REG(CAN1_BASE + 0x204u)
#define CAN_FS1R GARD_REG(CAN1_BASE + 0x20Cu)
#define CAN_FFA1R GARD_REG(CAN1_BASE + 0x214u)
#define CAN_FA1R GARD_REG(CAN1_BASE + 0x21Cu)
#define CAN_F0R1 GARD_REG(CAN1_BASE + 0x240u)
#define CAN_F0R2 GARD_REG(CAN1_BASE + 0x244u)

/* --- interrupt numbers (RM0090 table 61) -------------------------------- */
#define STM32_IRQ_CAN1_TX 19u
#define STM32_IRQ_CAN1_RX0 20u
#define STM32_IRQ_COUNT 82u

/* --- Cortex-M4 system control space ------------------------------------- */
#define SCB_VTOR GARD_REG(0xE000ED08u)
#define SCB_AIRCR GARD_REG(0xE000ED0Cu)
#define SCB_AIRCR_KEY (0x05FAu << 16)
#define SCB_AIRCR_SYSRESETREQ (1u << 2)
#define SCB_SHPR3 GARD_REG(0xE000ED20u) /* [31:24] SysTick priority */
#define SCB_SHCSR GARD_REG(0xE000ED24u)
#define SCB_SHCSR_MEMFAULTENA (1u << 16)
#define SCB_SHCSR_BUSFAULTENA (1u << 17)
#define SCB_SHCSR_USGFAULTENA (1u << 18)
#define SCB_CFSR GARD_REG(0xE000ED28u) /* MMFSR [7:0], BFSR [15:8], UFSR [31:16] */
#define SCB_CPACR GARD_REG(0xE000ED88u)
/* PMSAv7 MPU (8 regions, ARMv7-M B3.5) */
#define MPU_TYPE GARD_REG(0xE000ED90u)
#define MPU_CTRL GARD_REG(0xE000ED94u)
#define MPU_CTRL_ENABLE (1u << 0)
#define MPU_CTRL_PRIVDEFENA (1u << 2) /* the default map for what no region covers */
#define MPU_RNR GARD_REG(0xE000ED98u)
#define MPU_RBAR GARD_REG(0xE000ED9Cu)
#define MPU_RASR GARD_REG(0xE000EDA0u)
#define MPU_RASR_ENABLE (1u << 0)
#define MPU_RASR_SIZE(log2_bytes) (((log2_bytes) - 1u) << 1)
#define MPU_RASR_AP_NONE (0u << 24)
#define MPU_RASR_XN (1u << 28)
#define SCB_CPACR_CP10_CP11_FULL (0xFu << 20)
#define NVIC_ISER(n) GARD_REG(0xE000E100u + 4u * (n))
#define NVIC_IPR_BYTE(irq) (*(volatile uint8_t *)(uintptr_t)(0xE000E400u + (irq)))
#define SYST_CSR GARD_REG(0xE000E010u)
#define SYST_CSR_ENABLE (1u << 0)
#define SYST_CSR_TICKINT (1u << 1)
#define SYST_CSR_CLKSOURCE_CPU (1u << 2)
#define SYST_RVR GARD_REG(0xE000E014u)
#define SYST_CVR GARD_REG(0xE000E018u)

/* STM32F4 implements 4 priority bits: the upper nibble of each byte. */
#define STM32_PRIO(p) ((uint8_t)((p) << 4))

#endif /* GARD_STM32F405_REGS_H */
