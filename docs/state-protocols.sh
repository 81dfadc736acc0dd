#!/bin/bash
# Issue 7's digital-twin figures: the hybrid and neural state-space models beside the
# grey-box physics model, the best free-run NARX of issue 4 and the one-step NARX-SP run
# free. Run from the repository root:
#   bash docs/state-protocols.sh [OUT_DIR]
# Every seed is fixed. Protocols: (a) random.csv only; (b) issue 4's broadband record
# (docs/twin-protocols.sh); (b+) that record and a second one of the same design at
# +-0.6 V (seeds 778/4243), which reaches the travel stops as random.csv does.
set -euo pipefail
G=${G:-target/release/gimbal-sysid}
[ -x "$G" ] || cargo build --release
OUT=${1:-state-protocols}
mkdir -p "$OUT"
SETS="sine5 sine35 multifreq sines_multi chirp random step"
"$G" datasets --out "$OUT/sets" --seed 1 >/dev/null
broadband() { # amplitude signal-seed noise-seed file
  "$G" signal random-steps --hold-spacing log --min-hold 0.0004 --max-hold 1 --amplitude "$1" \
    --duration 40 --seed "$2" -o "$OUT/$4_u.csv" >/dev/null
  "$G" plant simulate --input "$OUT/$4_u.csv" --seed "$3" -o "$OUT/$4.csv" >/dev/null
}
broadband 0.2 777 4242 broadband
broadband 0.6 778 4243 broadband_large

R2_DIGITS=5
. "$(dirname "$0")/protocol-table.sh"
run() { # name log args... (wall time into the log)
  local name=$1; shift
  /usr/bin/time -f "%e s wall" "$G" "$@" --output "$OUT/$name.json" > "$OUT/$name.log" 2>&1
}
for proto in a b b+; do
  case $proto in
    a) data=("$OUT/sets/random.csv");;
    b) data=("$OUT/broadband.csv");;
    b+) data=("$OUT/broadband.csv" "$OUT/broadband_large.csv");;
  esac
  d=(); for f in "${data[@]}"; do d+=(--data "$f"); done
  run "$proto-hybrid" train "${d[@]}" --outputs y --structure hybrid --epochs 200 --seed 1 --quiet
  run "$proto-neural_ss" train "${d[@]}" --outputs y --structure neural-ss --states 3 \
    --encoder-lags 25 --horizons 500 --epochs 100 --rest-start --seed 1 --quiet
  run "$proto-greybox" physics fit "${d[@]}" --outputs y
  run "$proto-narx_free_run" train "${d[@]}" --outputs y --structure narx --hidden 5 --input-delays 5 \
    --output-delays 5 --mode free-run --rest-start --epochs 100 --seed 1 --quiet
  run "$proto-narx_sp_one_step" train "${d[@]}" --outputs y --structure narx-sp --hidden 2 \
    --input-delays 2 --output-delays 2 --trials 3 --seed 1 --quiet
  table "protocol ($proto): trained on $(for f in "${data[@]}"; do basename "$f"; done | paste -sd+)" \
    "$OUT/$proto-hybrid.json" "$OUT/$proto-neural_ss.json" "$OUT/$proto-greybox.json" \
    "$OUT/$proto-narx_free_run.json" "$OUT/$proto-narx_sp_one_step.json"
done
