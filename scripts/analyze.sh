#!/usr/bin/env bash
# Static analysis of the C code: cppcheck and clang-tidy, zero findings
# (deviations are annotated inline with their reason). Exit 1 on any finding.
set -euo pipefail
cd "$(dirname "$0")/.."
dirs=("$@")
[ ${#dirs[@]} -gt 0 ] || dirs=(c_core)
status=0
for d in "${dirs[@]}"; do
  incs=(-I c_core/include -I c_core/src)
  [ -d "$d/include" ] && incs+=(-I "$d/include")
  [ -d "$d/src" ] && incs+=(-I "$d/src")
  if ! out=$(cppcheck -j2 --enable=warning,style,performance,portability --std=c99 --inline-suppr \
        --error-exitcode=1 -q "${incs[@]}" "$d/src" 2>&1); then
    echo "$out"; status=1
  fi
  # one clang-tidy per file, two at a time (the machine's two cores)
  out=$(printf '%s\0' "$d"/src/*.c | xargs -0 -P2 -I{} clang-tidy -quiet --warnings-as-errors='*' \
        -checks='-*,bugprone-*,cert-*,clang-analyzer-*,performance-*,portability-*,-bugprone-easily-swappable-parameters,-cert-err33-c' \
        {} -- -std=c99 "${incs[@]}" 2>&1) || { echo "$out" | grep -E "warning|error" ; status=1; }
done
[ $status -eq 0 ] && echo "static analysis: no findings in ${dirs[*]}"
exit $status
