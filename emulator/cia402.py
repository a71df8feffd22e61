"""CiA 402 power state machine: states, controlword decoding, statusword bits.

Pure functions, so the transition table can be tested on its own; the
drive (emulator/drive.py) adds the timed parts (quick-stop ramps, fault
reaction) around them.
"""

from __future__ import annotations

from enum import IntEnum

__all__ = ["State", "Command", "decode_controlword", "next_state", "STATE_BITS",
           "MODE_PV", "MODE_HOMING", "MODE_CSV", "MODE_NONE", "SUPPORTED_MODES"]


class State(IntEnum):
    NOT_READY = 0
    SWITCH_ON_DISABLED = 1
    READY_TO_SWITCH_ON = 2
    SWITCHED_ON = 3
    OPERATION_ENABLED = 4
    QUICK_STOP_ACTIVE = 5
    FAULT_REACTION_ACTIVE = 6
    FAULT = 7


class Command(IntEnum):
    NONE = 0
    SHUTDOWN = 1
    SWITCH_ON = 2            # also "disable operation"
    ENABLE_OPERATION = 3     # also "switch on + enable operation"
    DISABLE_VOLTAGE = 4
    QUICK_STOP = 5
    FAULT_RESET = 6


# statusword bits 0-3, 5, 6 for each state (CiA 402 table; bit 5 = quick stop *not* active)
STATE_BITS = {
    State.NOT_READY: 0x0000,
    State.SWITCH_ON_DISABLED: 0x0040,
    State.READY_TO_SWITCH_ON: 0x0021,
    State.SWITCHED_ON: 0x0023,
    State.OPERATION_ENABLED: 0x0027,
    State.QUICK_STOP_ACTIVE: 0x0007,
    State.FAULT_REACTION_ACTIVE: 0x000F,
    State.FAULT: 0x0008,
}

MODE_NONE = 0
MODE_PV = 3
MODE_HOMING = 6
MODE_CSV = 9
SUPPORTED_MODES = (MODE_NONE, MODE_PV, MODE_HOMING, MODE_CSV)


def decode_controlword(cw: int, previous: int) -> Command:
    """The device-control command in controlword ``cw`` (fault reset needs a 0->1 edge on bit 7)."""
    if cw & 0x80:
        return Command.FAULT_RESET if not previous & 0x80 else Command.NONE
    if not cw & 0x02:
        return Command.DISABLE_VOLTAGE
    if not cw & 0x04:
        return Command.QUICK_STOP
    low = cw & 0x0F
    if low == 0x06 or low == 0x0E:
        return Command.SHUTDOWN
    if low == 0x07:
        return Command.SWITCH_ON
    if low == 0x0F:
        return Command.ENABLE_OPERATION
    return Command.NONE


def next_state(state: State, cmd: Command, voltage: bool, quick_stop_option: int) -> State:
    """State after ``cmd``; transition numbers of CiA 402 in the comments.

    ``voltage`` is the power stage supply: switching on (3) needs it.
    Quick stop active returns to operation enabled (16) only for quick stop
    option codes 5-8, as the profile says.
    """
    S, C = State, Command
    if state == S.SWITCH_ON_DISABLED:
        if cmd == C.SHUTDOWN:
            return S.READY_TO_SWITCH_ON                                      # 2
    elif state == S.READY_TO_SWITCH_ON:
        if cmd in (C.SWITCH_ON, C.ENABLE_OPERATION) and voltage:
            return S.OPERATION_ENABLED if cmd == C.ENABLE_OPERATION else S.SWITCHED_ON  # 3 (+4)
        if cmd in (C.DISABLE_VOLTAGE, C.QUICK_STOP):
            return S.SWITCH_ON_DISABLED                                      # 7
    elif state == S.SWITCHED_ON:
        if cmd == C.ENABLE_OPERATION:
            return S.OPERATION_ENABLED                                       # 4
        if cmd == C.SHUTDOWN:
            return S.READY_TO_SWITCH_ON                                      # 6
        if cmd in (C.DISABLE_VOLTAGE, C.QUICK_STOP):
            return S.SWITCH_ON_DISABLED                                      # 10
    elif state == S.OPERATION_ENABLED:
        if cmd == C.SWITCH_ON:
            return S.SWITCHED_ON                                             # 5
        if cmd == C.SHUTDOWN:
            return S.READY_TO_SWITCH_ON                                      # 8
        if cmd == C.DISABLE_VOLTAGE:
            return S.SWITCH_ON_DISABLED                                      # 9
        if cmd == C.QUICK_STOP:
            return S.QUICK_STOP_ACTIVE                                       # 11
    elif state == S.QUICK_STOP_ACTIVE:
        if cmd == C.DISABLE_VOLTAGE:
            return S.SWITCH_ON_DISABLED                                      # 12
        if cmd == C.ENABLE_OPERATION and 5 <= quick_stop_option <= 8:
            return S.OPERATION_ENABLED                                       # 16
    elif state == S.FAULT:
        if cmd == C.FAULT_RESET:
            return S.SWITCH_ON_DISABLED                                      # 15
    return state
