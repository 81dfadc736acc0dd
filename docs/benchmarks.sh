#!/usr/bin/env bash
# docs/benchmarks.md: the public benchmarks under an honest protocol. `gimbal-sysid select`
# chooses each benchmark's configuration on a hold-out tail of the training record only,
# from five seeds (median and spread); the chosen configuration is trained again on the
# whole training record (--refit) and the test data are scored once, at the end. Prints the Markdown of one section (docs/reproduce.sh
# compares it with the doc):
#   bash docs/benchmarks.sh tanks|tanks-folds|ced|silverbox [WORKDIR]
# tanks and ced take a minute; tanks-folds about 4 minutes, silverbox about 5 on 2 cores.
set -euo pipefail
section=${1:?usage: benchmarks.sh tanks|tanks-folds|ced|silverbox [WORKDIR]}
root=$(cd "$(dirname "$0")/.." && pwd)
G=${G:-$root/target/release/gimbal-sysid}
[ -x "$G" ] || (cd "$root" && cargo build --release -q -p gimbal-sysid)
data=${DATA:-$root/../shared/data}
# Exit 3 (docs/reproduce.sh: skipped) where the benchmark data are not beside the checkout.
[ -d "$data" ] || { echo "no benchmark data at $data (set DATA)" >&2; exit 3; }
work=${2:-$(mktemp -d)}
mkdir -p "$work"
export RAYON_NUM_THREADS=1
narx="--structure narx --mode free-run --time-limit 600"
# The tanks template (Torricelli outflow, overflow), alone or with a network flow term.
tanks="--structure hybrid --equations template:cascaded-tanks --epochs 200"
# The coupled-drives template (motor lag, belt resonance, sign-blind counter).
drives="--structure hybrid --equations template:coupled-drives --epochs 200"

# select TITLE SCALE UNIT DIGITS SELECT_ARGS... -> the validation table and the test line.
select_table() {
  local title=$1 scale=$2 unit=$3 digits=$4
  shift 4
  "$G" select "$@" --json 2>/dev/null > "$work/select.json"
  echo "#### $title"
  echo
  python3 - "$work/select.json" "$scale" "$unit" "$digits" <<'EOF'
import json, statistics, sys
sel = json.load(open(sys.argv[1]))
scale, unit, digits = float(sys.argv[2]), sys.argv[3], int(sys.argv[4])
def cell(values):
    v = [x * scale if x is not None else float('inf') for x in values]
    f = lambda x: '%.*f' % (digits, x) if x != float('inf') else 'diverged'
    return '%s [%s, %s]' % (f(statistics.median(v)), f(min(v)), f(max(v)))
seeds = ', '.join(map(str, sel['seeds']))
unit_s = f' ({unit})' if unit else ''
print(f'| configuration | flags | validation RMSE{unit_s}, median [lowest, highest] | |')
print('|---|---|---|---|')
for c in sel['candidates']:
    mark = '**chosen**' if c['name'] == sel['chosen'] else ''
    print(f"| {c['name']} | `{c['flags']}` | {cell(c['validation'])} | {mark} |")
print()
for t in sel['test']:
    where = f" {t['range']}" if t['range'] else ''
    refit = f", trained again on {sel['refit']}" if sel['refit'] else ''
    print(f"Test{where}, scored once, `{sel['chosen']}`{refit}, seeds {seeds}: "
          f"**{cell(t['rmse'])}{' ' + unit if unit else ''}** (median [lowest, highest]).")
    print()
EOF
  echo '```sh'
  printf 'gimbal-sysid select'
  local a
  for a in "$@"; do
    case $a in
      *" "*|*=*) printf " '%s'" "${a//$data/\$DATA}" ;;
      *) printf ' %s' "${a//$data/\$DATA}" ;;
    esac
  done
  echo
  echo '```'
}

tanks() {
  select_table "Cascaded Tanks: trained on est[0,824), validated on est[824,1024), tested on val" \
    1 V 3 \
    --data "$data/cascaded_tanks_est.csv" --fs 0.25 --range 0:824 --holdout 824:1024 --init 5 \
    --test "$data/cascaded_tanks_val.csv" --refit 0:1024 \
    --config "lin2=$narx --hidden none --input-delays 2 --output-delays 2" \
    --config "h5d2=$narx --hidden 5 --input-delays 2 --output-delays 2 --trials 3" \
    --config "h3d3=$narx --hidden 3 --input-delays 3 --output-delays 3 --trials 3" \
    --config "h3d3r=$narx --hidden 3 --input-delays 3 --output-delays 3 --regularization decay:1e-3 --trials 3" \
    --config "h3d3r2=$narx --hidden 3 --input-delays 3 --output-delays 3 --regularization decay:1e-2 --trials 3" \
    --config "h3d3rH=$narx --hidden 3 --input-delays 3 --output-delays 3 --regularization decay:1e-3 --horizons 50,200 --trials 3" \
    --config "tanks=$tanks --hidden none" \
    --config "tanks_h2=$tanks --hidden 2 --trials 3" \
    --config "tanks_h3=$tanks --hidden 3 --trials 3"
}

# The same choice with every block of the estimation record left out in turn (--folds 4)
# instead of its tail: the best NARX configuration of the tail's table and the template's.
tanks_folds() {
  select_table "Cascaded Tanks: each quarter of est left out in turn, tested on val" \
    1 V 3 \
    --data "$data/cascaded_tanks_est.csv" --fs 0.25 --range 0:1024 --folds 4 --init 5 \
    --test "$data/cascaded_tanks_val.csv" --refit 0:1024 \
    --config "h3d3rH=$narx --hidden 3 --input-delays 3 --output-delays 3 --regularization decay:1e-3 --horizons 50,200 --trials 3" \
    --config "tanks=$tanks --hidden none" \
    --config "tanks_h2=$tanks --hidden 2 --trials 3" \
    --config "tanks_h3=$tanks --hidden 3 --trials 3"
}

ced() {
  local k
  for k in 1 2; do
    select_table "CED record $k: trained on [0,300), validated on [300,400), tested on [400,500) (benchmark rule, init 4)" \
      1 "" 3 \
      --data "$data/ced_unif.csv" --inputs "u$k" --outputs "y$k" --fs 50 --range 0:300 \
      --holdout 300:400 --init 4 --test "$data/ced_unif.csv" --test-range 400:500 --refit 0:400 \
      --config "lin3=$narx --hidden none --input-delays 3 --output-delays 3" \
      --config "h2d4=$narx --hidden 2 --input-delays 4 --output-delays 4 --trials 3" \
      --config "h3d4=$narx --hidden 3 --input-delays 4 --output-delays 4 --trials 3" \
      --config "h3d3=$narx --hidden 3 --input-delays 3 --output-delays 3 --trials 3" \
      --config "h3d4r=$narx --hidden 3 --input-delays 4 --output-delays 4 --regularization decay:1e-2 --trials 3" \
      --config "drives=$drives --hidden none" \
      --config "drives_h2=$drives --hidden 2 --trials 3" \
      --config "drives_h3=$drives --hidden 3 --trials 3" \
      --config "drives_h3r=$drives --hidden 3 --trials 3 --regularization decay:1e-2"
    echo
  done
}

silverbox() {
  select_table "Silverbox: trained on [40650,95000), validated on [95000,105712), tested on the arrow [100,40575) and the multisine [105712,127400)" \
    1000 mV 3 \
    --data "$data/silverbox.csv" --fs 610.35 --range 40650:95000 --holdout 95000:105712 \
    --init 50 --seeds 1,2,3,4,5 --test "$data/silverbox.csv" --test-range 100:40575 \
    --test-range 105712:127400 --refit 40650:105712 \
    --config "lin4=$narx --hidden none --input-delays 4 --output-delays 4" \
    --config "n10d4_linear=$narx --hidden 10 --input-delays 4 --output-delays 4 --epochs 150" \
    --config "n10d4_onestep=$narx --hidden 10 --input-delays 4 --output-delays 4 --start one-step --epochs 150"
}

case "$section" in
  tanks) tanks ;;
  tanks-folds) tanks_folds ;;
  ced) ced ;;
  silverbox) silverbox ;;
  *) echo "benchmarks.sh: unknown section '$section' (tanks, tanks-folds, ced or silverbox)" >&2; exit 2 ;;
esac
