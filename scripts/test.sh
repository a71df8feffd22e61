#!/usr/bin/env bash
# The whole test suite: set up, build the C code for the host and run ctest,
# cross-compile it for the Cortex-M4F, then run pytest (unit, property, HIL).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh

build=build/host
cmake -S . -B "$build" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$build" -j2
ctest --test-dir "$build" --output-on-failure

# The same C tests under AddressSanitizer + UndefinedBehaviorSanitizer.
cmake -S . -B build/sanitize -DCMAKE_BUILD_TYPE=Debug -DGARD_SANITIZE=ON >/dev/null
cmake --build build/sanitize -j2
ctest --test-dir build/sanitize --output-on-failure

bash scripts/analyze.sh

cmake -S . -B build/stm32f405 -DCMAKE_TOOLCHAIN_FILE=cmake/arm-none-eabi.cmake \
  -DCMAKE_BUILD_TYPE=MinSizeRel >/dev/null
cmake --build build/stm32f405 -j2
echo "Cortex-M4F object sizes (text data bss):"
find build/stm32f405 -name '*.a' -exec arm-none-eabi-size -t {} + | tail -n 1

.venv/bin/python -m pytest "$@"
