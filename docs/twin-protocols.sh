#!/bin/bash
# Issue 4's digital-twin protocols, free-run figures. Run from the repository root:
#   bash docs/twin-protocols.sh [OUT_DIR]
# Every seed is fixed; the output is a markdown table per protocol. The thesis sets and the
# broadband record start at rest, so training and evaluation use --rest-start.
set -euo pipefail
G=${G:-target/release/gimbal-sysid}
[ -x "$G" ] || cargo build --release
OUT=${1:-twin-protocols}
mkdir -p "$OUT"
SETS="sine5 sine35 multifreq sines_multi chirp random step"
"$G" datasets --out "$OUT/sets" --seed 1 >/dev/null
# (b) One broadband design: random steps with log-uniform holds from 0.4 ms (one sample,
# energy up to the Nyquist rate, past the gyro's 100 Hz mode) to 1 s (below the 1.8 Hz
# resonance, down to the static gain), at +-0.2 V, 40 s. Signal seed 777 and noise seed
# 4242, which the thesis sets (seeds 1000-1071) do not use.
"$G" signal random-steps --hold-spacing log --min-hold 0.0004 --max-hold 1 --amplitude 0.2 \
  --duration 40 --seed 777 -o "$OUT/broadband_u.csv" >/dev/null
"$G" plant simulate --input "$OUT/broadband_u.csv" --seed 4242 -o "$OUT/broadband.csv" >/dev/null

. "$(dirname "$0")/protocol-table.sh"
for proto in a b; do
  if [ $proto = a ]; then data="$OUT/sets/random.csv"; else data="$OUT/broadband.csv"; fi
  "$G" train --data "$data" --structure narx-sp --hidden 2 --input-delays 2 --output-delays 2 \
    --trials 3 --seed 1 -o "$OUT/$proto-narx_sp_one_step.json" --quiet > "$OUT/$proto-narx_sp.log" 2>&1
  "$G" train --data "$data" --structure narx --hidden none --input-delays 3 --output-delays 3 \
    --mode free-run --rest-start --epochs 100 -o "$OUT/$proto-oe_3.json" --quiet > "$OUT/$proto-oe.log" 2>&1
  "$G" train --data "$data" --structure narx --hidden 5 --input-delays 5 --output-delays 5 \
    --mode free-run --rest-start --epochs 100 --seed 1 -o "$OUT/$proto-narx_free_run.json" --quiet > "$OUT/$proto-narx.log" 2>&1
  table "protocol ($proto): trained on $(basename "$data")" \
    "$OUT/$proto-narx_sp_one_step.json" "$OUT/$proto-oe_3.json" "$OUT/$proto-narx_free_run.json"
done
