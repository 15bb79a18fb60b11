#!/usr/bin/env bash
# Memory check of the native FMUs: build the FMI 2.0 and FMI 3.0 controller and plant for
# SCENARIO (default paper), compile the C master benchmarks/fmu_step_harness.c, and run both
# closed loops (with FMU-state save/serialize/restore and misuse calls: a foreign FMU state,
# a corrupted serialized state, NaN, a negative step) under valgrind memcheck.
# Exit 0 only if valgrind reports no error and no definite/indirect leak.
#   scripts/valgrind_fmu.sh [SCENARIO] [STEPS]
set -euo pipefail
cd "$(dirname "$0")/.."
SCENARIO="${1:-paper}"
STEPS="${2:-10000}"
PY="${PYTHON:-python}"
command -v valgrind >/dev/null || { echo "valgrind is not installed" >&2; exit 2; }
WORK="$(mktemp -d)"
trap 'rm -rf "$WORK"' EXIT
"$PY" -m vatc fmu build "$SCENARIO" --fmi both --out "$WORK" >/dev/null  # the same vatc as $PY's
for fmu in controller plant controller-fmi3 plant-fmi3; do
  mkdir -p "$WORK/$fmu" && (cd "$WORK/$fmu" && "$PY" -m zipfile -e "../$fmu.fmu" .)
done
token() { sed -n 's/.*\(guid\|instantiationToken\)="\([^"]*\)".*/\2/p' "$WORK/$1/modelDescription.xml" | head -1; }
binary() { ls "$WORK/$1"/binaries/*/*.so; }
HEADERS="$("$PY" -c 'from vatc.fmu_build.builder import fmi_headers_dir; print(fmi_headers_dir())')"
${CC:-cc} -O2 -g -I"$HEADERS" benchmarks/fmu_step_harness.c -o "$WORK/harness" -ldl -lm
for version in "" "-fmi3"; do
  mode="loop${version:+3}"
  WIRING="$("$PY" benchmarks/harness_wiring.py "$WORK/controller$version" "$WORK/plant$version")"
  valgrind --error-exitcode=3 --leak-check=full --errors-for-leak-kinds=definite,indirect -q \
    "$WORK/harness" "$mode" "$(binary "controller$version")" "$(token "controller$version")" \
    "$(binary "plant$version")" "$(token "plant$version")" "$STEPS" $WIRING  # WIRING: words
done
echo "valgrind: no errors, no leaks (FMI 2.0 and 3.0, $STEPS closed-loop steps, scenario $SCENARIO)"
