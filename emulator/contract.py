"""Numbers fixed by docs/hil-contract.md: pin ids, node ids, COB-IDs, mechanics.

Kept in one place so that the emulator and its tests cannot disagree with
the contract in two different ways.
"""

from __future__ import annotations

# -- GPIO pin ids (MCU view) ---------------------------------------------------
ADC_X_SCLK = 0
ADC_X_DOUT = 1
ADC_Y_SCLK = 2
ADC_Y_DOUT = 3
ADC_Z_SCLK = 4
ADC_Z_DOUT = 5
ADC_PDWN = 6          # shared, active low (0 = power-down)
ADC_SPEED = 7         # shared, 0 = 10 SPS, 1 = 80 SPS
ADC_GAIN0 = 8         # shared
ADC_GAIN1 = 9         # shared; GAIN1:GAIN0 = 00->1, 01->2, 10->64, 11->128
LIMIT_X = 10          # in, 1 = X home switch actuated (x = 0)
LIMIT_Y = 11          # in, 1 = Y home switch actuated (y = 0)
DRIVE_ENABLE = 12     # out, 1 = motor power stage relay closed (safe state 0)
PIN_COUNT = 13

OUTPUT_PINS = (ADC_X_SCLK, ADC_Y_SCLK, ADC_Z_SCLK, ADC_PDWN, ADC_SPEED,
               ADC_GAIN0, ADC_GAIN1, DRIVE_ENABLE)
INPUT_PINS = (ADC_X_DOUT, ADC_Y_DOUT, ADC_Z_DOUT, LIMIT_X, LIMIT_Y)

ADC_PINS = {"x": (ADC_X_SCLK, ADC_X_DOUT), "y": (ADC_Y_SCLK, ADC_Y_DOUT),
            "z": (ADC_Z_SCLK, ADC_Z_DOUT)}
GAIN_FROM_PINS = {(0, 0): 1, (0, 1): 2, (1, 0): 64, (1, 1): 128}   # (GAIN1, GAIN0) -> gain

# -- CAN -------------------------------------------------------------------------
BITRATE = 1_000_000
NODE_X = 1
NODE_Y = 2
NODE_CONTROLLER = 0x10

COB_NMT = 0x000
COB_SYNC = 0x080
COB_EMCY = 0x080      # + node id
COB_TPDO1 = 0x180     # + node id: statusword u16, position actual i32
COB_RPDO1 = 0x200     # + node id: controlword u16, target velocity i32
COB_TPDO2 = 0x280     # + node id: velocity actual i32
COB_RPDO2 = 0x300
COB_TPDO3 = 0x380
COB_RPDO3 = 0x400
COB_TPDO4 = 0x480
COB_RPDO4 = 0x500
COB_SDO_TX = 0x580    # server -> client, + node id
COB_SDO_RX = 0x600    # client -> server, + node id
COB_HEARTBEAT = 0x700

MODE_PV = 3           # 0x6060 values the drives support
MODE_HOMING = 6
MODE_CSV = 9

# -- mechanics defaults ----------------------------------------------------------
LEAD_MM_PER_REV = 2.0
COUNTS_PER_REV = 4000
MAX_SPEED_REV_S = 80.0
MAX_ACCEL_REV_S2 = 800.0
MAX_TORQUE_NM = 0.22
TRAVEL_X_MM = 650.0
TRAVEL_Y_MM = 550.0
TICK_PERIOD_US = 1000


def counts_per_mm(lead_mm_per_rev: float = LEAD_MM_PER_REV,
                  counts_per_rev: int = COUNTS_PER_REV) -> float:
    return counts_per_rev / lead_mm_per_rev
