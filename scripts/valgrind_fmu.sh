#!/usr/bin/env bash
# Memory check of the native FMUs: build controller.fmu and plant.fmu for SCENARIO (default
# paper), compile the C master benchmarks/fmu_step_harness.c, and run the closed loop
# (with FMU-state save/serialize/restore and misuse calls) under valgrind memcheck.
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
"$PY" -m vatc fmu build "$SCENARIO" --out "$WORK" >/dev/null  # the same vatc as $PY's
for role in controller plant; do
  mkdir -p "$WORK/$role" && (cd "$WORK/$role" && "$PY" -m zipfile -e "../$role.fmu" .)
done
guid() { sed -n 's/.*guid="\([^"]*\)".*/\1/p' "$WORK/$1/modelDescription.xml" | head -1; }
binary() { ls "$WORK/$1"/binaries/linux64/*.so; }
WIRING="$("$PY" benchmarks/harness_wiring.py "$WORK/controller" "$WORK/plant")"
HEADERS="$("$PY" -c 'from vatc.fmu_build.builder import fmi_headers_dir; print(fmi_headers_dir())')"
${CC:-cc} -O2 -g -I"$HEADERS" benchmarks/fmu_step_harness.c -o "$WORK/harness" -ldl -lm
valgrind --error-exitcode=3 --leak-check=full --errors-for-leak-kinds=definite,indirect -q \
  "$WORK/harness" loop "$(binary controller)" "$(guid controller)" \
  "$(binary plant)" "$(guid plant)" "$STEPS" $WIRING  # WIRING: several words on purpose
echo "valgrind: no errors, no leaks ($STEPS closed-loop steps, scenario $SCENARIO)"
