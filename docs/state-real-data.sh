#!/bin/bash
# Issue 7's real-data figures: the neural state-space model on the public benchmarks of
# ../shared/data (see its README for splits and published figures). Every seed is fixed;
# free-run test RMSE after each benchmark's initialisation window (its measured samples feed
# the encoder, unscored). Prints the Markdown of one section (docs/reproduce.sh compares it
# with docs/state-models.md; train times go to stderr, they are not figures):
#   bash docs/state-real-data.sh benchmarks|silverbox [OUT_DIR]
# benchmarks: Cascaded Tanks and CED, five seeds each (about 20 s); silverbox: 3 minutes.
set -euo pipefail
section=${1:?usage: state-real-data.sh benchmarks|silverbox [OUT_DIR]}
G=${G:-target/release/gimbal-sysid}
[ -x "$G" ] || cargo build --release
D=${D:-../shared/data}
# Exit 3 (docs/reproduce.sh: skipped) where the benchmark data are not beside the checkout.
[ -d "$D" ] || { echo "no benchmark data at $D (set D)" >&2; exit 3; }
OUT=${2:-state-real-data}
mkdir -p "$OUT"
rmse() { # model scale args... -> RMSE (times scale) or "diverged"
  local m=$1 k=$2; shift 2
  "$G" eval --model "$m" "$@" --mode free-run --json 2>/dev/null |
    python3 -c "import json,sys; print('%.4f' % (json.load(sys.stdin)['rmse'] * $k))" || echo diverged
}
train() { # name args...
  local name=$1; shift
  local started=$EPOCHREALTIME
  "$G" train --structure neural-ss "$@" -o "$OUT/$name.json" --quiet > "$OUT/$name.log" 2>&1
  awk -v a="$started" -v b="$EPOCHREALTIME" -v n="$name" \
    'BEGIN { printf "%s: train %.2f s\n", n, b - a }' >&2
}
median() { # values... -> "median [lowest, highest]" (diverged runs count as infinite)
  python3 -c "
import statistics, sys
v = [float('inf') if x == 'diverged' else float(x) for x in sys.argv[1:]]
print('%.4f [%.4f, %.4f]' % (statistics.median(v), min(v), max(v)))" "$@"
}

silverbox() {
  echo "#### Silverbox (mV), one seed per configuration"
  echo
  echo "| configuration | arrow full | arrow without extrapolation | multisine |"
  echo "|---|---|---|---|"
  SB=(--data "$D/silverbox.csv" --fs 610.35)
  for cfg in "4 8 10 oe 1" "4 8 10 oe 2" "4 8 10 oe 3" "4 8 10 subspace 1"; do
    read -r st lags h start seed <<< "$cfg"
    name="sb_s${st}_l${lags}_h${h}_${start}_seed$seed"
    train "$name" "${SB[@]}" --range 40650:105712 --states "$st" --encoder-lags "$lags" --init 50 \
      --hidden "$h" --linear-start "$start" --horizons 200 --epochs 100 --seed "$seed"
    echo "| \`$name\` | $(rmse "$OUT/$name.json" 1000 "${SB[@]}" --range 100:40575 --init 50) |" \
      "$(rmse "$OUT/$name.json" 1000 "${SB[@]}" --range 100:32100 --init 50) |" \
      "$(rmse "$OUT/$name.json" 1000 "${SB[@]}" --range 105712:127400 --init 50) |"
  done
}

benchmarks() {
  local seed values r
  echo "#### Cascaded tanks (V; test on cascaded_tanks_val.csv), seeds 1 to 5"
  echo
  echo "| seed 1 | seed 2 | seed 3 | seed 4 | seed 5 | median [lowest, highest] |"
  echo "|---|---|---|---|---|---|"
  values=()
  for seed in 1 2 3 4 5; do
    name="ct_seed$seed"
    train "$name" --data "$D/cascaded_tanks_est.csv" --fs 0.25 --states 2 --encoder-lags 5 --init 5 \
      --hidden 8 --output-hidden 4 --linear-start oe --horizons 50 --epochs 200 \
      --regularization decay:1 --seed "$seed"
    values+=("$(rmse "$OUT/$name.json" 1 --data "$D/cascaded_tanks_val.csv" --fs 0.25 --init 5)")
  done
  echo "| $(printf '%s | ' "${values[@]}")$(median "${values[@]}") |"
  echo
  echo "#### Coupled electric drives (ced_unif.csv; train [0,400), test [400,500)), 5 trials from seeds 1, 6, 11, 16, 21"
  echo
  echo "| record | seed 1 | seed 6 | seed 11 | seed 16 | seed 21 | median [lowest, highest] |"
  echo "|---|---|---|---|---|---|---|"
  for r in 1 2; do
    values=()
    for seed in 1 6 11 16 21; do
      name="ced${r}_seed$seed"
      C=(--data "$D/ced_unif.csv" --fs 50 --inputs "u$r" --outputs "y$r")
      train "$name" "${C[@]}" --range 0:400 --states 3 --encoder-lags 4 --init 4 --hidden 4 \
        --output-hidden 4 --linear-start oe --horizons 50 --epochs 200 --trials 5 --seed "$seed"
      values+=("$(rmse "$OUT/$name.json" 1 "${C[@]}" --range 400:500 --init 4)")
    done
    echo "| $r | $(printf '%s | ' "${values[@]}")$(median "${values[@]}") |"
  done
}

case "$section" in
  benchmarks) benchmarks ;;
  silverbox) silverbox ;;
  *) echo "state-real-data.sh: unknown section '$section' (benchmarks or silverbox)" >&2; exit 2 ;;
esac
