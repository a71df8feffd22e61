#!/usr/bin/env bash
# Boot test of the STM32F405 port (docs/firmware.md, "STM32F405 port"):
# cross-build the device ELF and its QEMU smoke variant, run the smoke ELF on
# qemu-system-arm -M netduinoplus2 twice, and check the size budget.
#   1. deterministic: -icount shift=3,sleep=off (every instruction 8 ns,
#      virtual time independent of the host), polling main loop: strict
#      tick-timing checks;
#   2. real time, the device's WFI main loop: the sleep/wake path;
#   3. a deliberate stack overflow: the MPU guard and the fault handlers;
# then the firmware's instructions per tick in every state and mode
# (gard_fw_tick_cost.elf on -M mps2-an386, -icount shift=6: firmware/tests/
# tick_cost.c), and the size budget.
# Exits non-zero when the build, a smoke check or a budget fails.
# GARD_TARGET_BUILD overrides the build directory (default build/stm32f405).
set -euo pipefail
cd "$(dirname "$0")/.."
build=${GARD_TARGET_BUILD:-build/stm32f405}

cmake -S . -B "$build" -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake \
  -DCMAKE_BUILD_TYPE=MinSizeRel >/dev/null
cmake --build "$build" -j2 --target gard_stm32f405 gard_stm32f405_smoke gard_fw_tick_cost

elf="$build/firmware/gard_stm32f405_smoke.elf"
smoke() {
  timeout 300 qemu-system-arm -M netduinoplus2 -nographic -monitor none -serial none \
    -semihosting-config enable=on,target=native "$@" -kernel "$elf"
}

echo "== QEMU netduinoplus2, -icount shift=3 (8 ns per instruction), polling main loop"
smoke -icount shift=3,sleep=off 2>&1 | tee "$build/target-smoke.txt"
echo "== QEMU netduinoplus2, real time, WFI main loop"
smoke -append wfi 2>&1 | tee -a "$build/target-smoke.txt"
echo "== QEMU netduinoplus2, stack overflow on purpose: the MPU guard"
smoke -append stackguard 2>&1 | tee "$build/target-stackguard.txt" | tail -n 3

echo "== instructions per tick: the port's buffers, fake drives and ADCs (QEMU mps2-an386, -icount shift=6)"
timeout 300 qemu-system-arm -M mps2-an386 -nographic -monitor none -serial none \
  -semihosting-config enable=on,target=native -icount shift=6,sleep=off \
  -kernel "$build/firmware/gard_fw_tick_cost.elf" 2>&1 | tee "$build/target-tick-cost.txt"
grep -q '^TICK COST OK' "$build/target-tick-cost.txt" || { echo "tick cost run FAILED"; exit 1; }

echo "== size and stack (scripts/target_size.py)"
python3 scripts/target_size.py --elf "$build/firmware/gard_stm32f405.elf" > "$build/target-size.json" \
  && status=0 || status=$?
python3 - "$build/target-size.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1]))
s, b = d["stack"], d["budget"]
print(f"flash {d['flash_bytes']} B, RAM {d['ram_bytes']} B SRAM + {d['ccm_bytes']} B CCM "
      f"= {d['ram_total_bytes']} B (budgets {b['flash_bytes']} / {b['ram_bytes']}); "
      f"tick stack {d['tick_stack_bytes']} B, whole-stack worst case {s['worst_case_bytes']} "
      f"of {s['reserved_bytes']} B; {'OK' if d['ok'] else 'OVER BUDGET'}")
PY
exit "$status"
