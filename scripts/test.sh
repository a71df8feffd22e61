#!/usr/bin/env bash
# The whole test suite: set up, build the C code for the host and run ctest,
# cross-compile it for the Cortex-M4F, then run pytest (unit, property, HIL).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh

build=build/host
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j2
ctest --test-dir "$build" --output-on-failure -j2

# The same C tests under AddressSanitizer + UndefinedBehaviorSanitizer.
cmake -S . -B build/sanitize -DCMAKE_BUILD_TYPE=Debug -DGARD_SANITIZE=ON >/dev/null
cmake --build build/sanitize -j2
ctest --test-dir build/sanitize --output-on-failure -j2

bash scripts/analyze.sh c_core firmware

# Fuzzing smoke run: each libFuzzer harness for a few seconds over its corpus
# (new inputs go to a scratch folder; a crash fails the run). Longer runs:
# docs/fuzzing.md.
cmake -S . -B build/fuzz -DCMAKE_C_COMPILER=clang -DGARD_FUZZ=ON -DGARD_BUILD_TESTS=OFF \
  -DCMAKE_BUILD_TYPE=RelWithDebInfo >/dev/null
cmake --build build/fuzz -j2
for h in build/fuzz/*/tests/fuzz/fuzz_*; do
  [ -x "$h" ] || continue
  name=$(basename "$h")
  corpus=$(dirname "$(find . -path ./build -prune -o -type d -path "*/fuzz/corpus/${name#fuzz_}" -print | head -n 1)")/${name#fuzz_}
  scratch=$(mktemp -d)
  "$h" -max_total_time="${GARD_FUZZ_SECONDS:-8}" -artifact_prefix=build/fuzz/ "$scratch" "$corpus" 2>&1 | tail -n 1
  rm -rf "$scratch"
done

cmake -S . -B build/stm32f405 -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake \
  -DCMAKE_BUILD_TYPE=MinSizeRel -DGARD_FW_QEMU_TESTS=ON >/dev/null
cmake --build build/stm32f405 -j2
# The firmware's C unit tests on an emulated Cortex-M4F (qemu mps2-an386).
ctest --test-dir build/stm32f405/firmware --output-on-failure -j2 | tail -n 3
echo "Cortex-M4F object sizes (text data bss):"
find build/stm32f405 -name '*.a' -exec arm-none-eabi-size -t {} + | tail -n 1

# The STM32F405 port: linked ELF, QEMU boot smoke test, flash/RAM/stack budget.
bash scripts/target_smoke.sh | tail -n 3

# The core's tests on an emulated STM32F405 (Cortex-M4F, hard float), and the
# golden vectors of host and target compared bit for bit.
elf=build/stm32f405/c_core/tests/target/test_core_m4.elf
timeout 600 qemu-system-arm -M netduinoplus2 -nographic -monitor none -serial none \
  -semihosting-config enable=on,target=native -kernel "$elf" > build/target-tests.txt 2>&1 \
  || { cat build/target-tests.txt; echo "core tests FAILED on the Cortex-M4F"; exit 1; }
tail -n 1 build/target-tests.txt
grep '^golden' build/target-tests.txt > build/golden-target.txt
"$build"/c_core/tests/test_core | grep '^golden' > build/golden-host.txt
diff build/golden-host.txt build/golden-target.txt \
  && echo "golden vectors: host and Cortex-M4F bit-identical ($(wc -l < build/golden-host.txt) vectors)"

# pytest: with arguments, as given; without, the tests on the wall clock alone
# (tests/conftest.py: REALTIME), then the rest in two processes (pytest-xdist).
if [ $# -gt 0 ]; then
  exec .venv/bin/python -m pytest "$@"
fi
.venv/bin/python -m pytest -m realtime
.venv/bin/python -m pytest -m "not realtime" -n 2 --dist loadfile
