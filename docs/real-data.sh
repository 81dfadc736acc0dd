#!/usr/bin/env bash
# The Cascaded Tanks and CED figures of docs/real-data.md: every configuration trained from
# five disjoint seed triples (--trials 3 --seed 1, 4, 7, 10, 13; --trials 10: 1, 11, 21, 31,
# 41) and scored once on the test data; each cell is the median [lowest, highest] over the five.
# Prints the Markdown of one section to stdout (docs/reproduce.sh compares it with the doc).
# Silverbox (minutes per command): the rows the doc cites, the best over seeds 1 to 5.
#   bash docs/real-data.sh tanks|ced|silverbox [WORKDIR]
# Needs the release binary ($G, built if missing) and python3; the data in ../shared/data.
set -euo pipefail
section=${1:?usage: real-data.sh tanks|ced|silverbox [WORKDIR]}
root=$(cd "$(dirname "$0")/.." && pwd)
G=${G:-$root/target/release/gimbal-sysid}
[ -x "$G" ] || (cd "$root" && cargo build --release -q -p gimbal-sysid)
G=$(realpath "$G")
data=${DATA:-$root/../shared/data}
# Exit 3 (docs/reproduce.sh: skipped) where the benchmark data are not beside the checkout.
[ -d "$data" ] || { echo "no benchmark data at $data (set DATA)" >&2; exit 3; }
work=${2:-$(mktemp -d)}
mkdir -p "$work"
export RAYON_NUM_THREADS=1

# rmse MODEL EVAL_ARGS... -> the free-run test RMSE (V), 6 significant digits.
rmse() {
  "$G" eval --model "$1" "${@:2}" --mode free-run --json 2>/dev/null |
    python3 -c "import json,sys; print('%.6g' % json.load(sys.stdin)['rmse'])" || echo nan
}
# summary DIGITS VALUES... -> "median [min, max]", or the one value of a seed-free model.
summary() {
  python3 - "$@" <<'EOF'
import statistics, sys
digits, values = int(sys.argv[1]), [float(v) for v in sys.argv[2:]]
f = lambda v: '%.*f' % (digits, v)
if len(set(values)) == 1:
    print(f(values[0]))
else:
    print('%s [%s, %s]' % (f(statistics.median(values)), f(min(values)), f(max(values))))
EOF
}
# seeds TRAIN_ARGS -> the five first seeds for the trials these arguments ask for.
seeds() { case " $* " in *" --trials 10 "*) echo 1 11 21 31 41 ;; *) echo 1 4 7 10 13 ;; esac; }

commands=()
# The exact commands, as a block under the table: S is each seed of the list above.
print_commands() {
  echo
  echo '```sh'
  echo 'export RAYON_NUM_THREADS=1 DATA=../shared/data'
  printf '%s\n' "${commands[@]}"
  echo '```'
}

tanks() {
  local train="train --data \$DATA/cascaded_tanks_est.csv --fs 0.25 --structure narx --mode free-run --time-limit 60"
  local test=(--data "$data/cascaded_tanks_val.csv" --fs 0.25 --init 5)
  echo "| model | name | test RMSE (V), median [lowest, highest] over 5 seed triples |"
  echo "|---|---|---|"
  while IFS='|' read -r name label args; do
    local values=()
    for s in $(seeds $args); do
      "$G" ${train//\$DATA/$data} $args --seed "$s" --quiet -o "$work/$name.$s.json" >/dev/null 2>&1
      values+=("$(rmse "$work/$name.$s.json" "${test[@]}")")
    done
    echo "| $label | \`$name\` | $(summary 3 "${values[@]}") |"
    commands+=("gimbal-sysid $train $args --seed S --quiet -o $name.json")
  done <<'EOF'
ct_lin2|linear OE, 2/2 delays|--hidden none --input-delays 2 --output-delays 2
ct_h5d2|NARX 5 tanh, 2/2, 3 trials|--hidden 5 --input-delays 2 --output-delays 2 --trials 3
ct_h10d2|NARX 10 tanh, 2/2, 3 trials|--hidden 10 --input-delays 2 --output-delays 2 --trials 3
ct_h3d3|NARX 3 tanh, 3/3, 3 trials|--hidden 3 --input-delays 3 --output-delays 3 --trials 3
ct_h3d3r|NARX 3 tanh, 3/3, decay 1e-3, 3 trials|--hidden 3 --input-delays 3 --output-delays 3 --regularization decay:1e-3 --trials 3
ct_h3d3r2|NARX 3 tanh, 3/3, decay 1e-2, 3 trials|--hidden 3 --input-delays 3 --output-delays 3 --regularization decay:1e-2 --trials 3
ct_h3d3r_t10|NARX 3 tanh, 3/3, decay 1e-3, 10 trials|--hidden 3 --input-delays 3 --output-delays 3 --regularization decay:1e-3 --trials 10
ct_h3d3_os|NARX 3 tanh, 3/3, decay 1e-3, one-step start|--hidden 3 --input-delays 3 --output-delays 3 --regularization decay:1e-3 --start one-step --trials 3
ct_h3d3rH|NARX 3 tanh, 3/3, decay 1e-3, horizons 50,200|--hidden 3 --input-delays 3 --output-delays 3 --regularization decay:1e-3 --horizons 50,200 --trials 3
ct_h3d3b|NARX 3 tanh, 3/3, Bayesian regularisation|--hidden 3 --input-delays 3 --output-delays 3 --regularization bayes --trials 3
ct_h5d2_val|NARX 5 tanh, 2/2, decay 1e-2, one-step start, est[0,824), early stop on est[824,1024)|--range 0:824 --validation 824:1024 --max-fail 10 --hidden 5 --input-delays 2 --output-delays 2 --regularization decay:1e-2 --start one-step --trials 3
EOF
  commands+=("gimbal-sysid eval --model ct_h3d3r.json --data \$DATA/cascaded_tanks_val.csv --fs 0.25 --init 5 --mode free-run --json")
  print_commands
}

ced() {
  # One model on both records: the column flags apply to every --data file, so each
  # record gets a file of its own with the columns named u, y.
  for k in 1 2; do
    python3 - "$data/ced_unif.csv" "$work/ced_unif_r$k.csv" "$k" <<'EOF'
import csv, sys
src, dst, k = sys.argv[1], sys.argv[2], sys.argv[3]
with open(src) as f, open(dst, 'w', newline='') as g:
    rows = csv.DictReader(f)
    out = csv.writer(g)
    out.writerow(['u', 'y'])
    for r in rows:
        out.writerow([r['u' + k], r['y' + k]])
EOF
  done
  local train="train --fs 50 --range 0:400 --structure narx --mode free-run --trials 3 --time-limit 60"
  echo "| model | name | rec 1 bench | rec 1 cont | rec 2 bench | rec 2 cont |"
  echo "|---|---|---|---|---|---|"
  while IFS='|' read -r name label files args; do
    local cells=() k rule
    for k in 1 2; do
      for rule in "--range 400:500 --init 4" "--range 0:500 --init 400"; do
        local values=()
        for s in $(seeds $args); do
          [ -f "$work/$name.$s.json" ] ||
            "$G" ${train} ${files//\$DATA/$data} $args --seed "$s" --quiet \
              -o "$work/$name.$s.json" >/dev/null 2>&1
          values+=("$(rmse "$work/$name.$s.json" --data "$data/ced_unif.csv" --inputs u$k \
            --outputs y$k --fs 50 $rule)")
        done
        local cell
        cell=$(summary 3 "${values[@]}")
        # Cross-record figures (trained on the other record) in parentheses.
        case " $args " in *" --inputs u$((3 - k)) "*) cell="($cell)" ;; esac
        cells+=("$cell")
      done
    done
    echo "| $label | \`$name\` | ${cells[0]} | ${cells[1]} | ${cells[2]} | ${cells[3]} |"
    commands+=("gimbal-sysid $train ${files} $args --seed S --quiet -o $name.json")
  done <<'EOF'
ced_r1_lin3|linear OE 3/3, rec 1|--data $DATA/ced_unif.csv|--inputs u1 --outputs y1 --hidden none --input-delays 3 --output-delays 3
ced_r2_lin3|linear OE 3/3, rec 2|--data $DATA/ced_unif.csv|--inputs u2 --outputs y2 --hidden none --input-delays 3 --output-delays 3
ced_r1_h2d4|NARX 2 tanh 4/4, rec 1|--data $DATA/ced_unif.csv|--inputs u1 --outputs y1 --hidden 2 --input-delays 4 --output-delays 4
ced_r1_h3d4|NARX 3 tanh 4/4, rec 1|--data $DATA/ced_unif.csv|--inputs u1 --outputs y1 --hidden 3 --input-delays 4 --output-delays 4
ced_r2_h2d4|NARX 2 tanh 4/4, rec 2|--data $DATA/ced_unif.csv|--inputs u2 --outputs y2 --hidden 2 --input-delays 4 --output-delays 4
ced_r2_h3d4|NARX 3 tanh 4/4, rec 2|--data $DATA/ced_unif.csv|--inputs u2 --outputs y2 --hidden 3 --input-delays 4 --output-delays 4
ced_both_h3d3|NARX 3 tanh 3/3, both records|--data ced_unif_r1.csv --data ced_unif_r2.csv|--hidden 3 --input-delays 3 --output-delays 3
ced_both_h3d4|NARX 3 tanh 4/4, both records|--data ced_unif_r1.csv --data ced_unif_r2.csv|--hidden 3 --input-delays 4 --output-delays 4
EOF
  commands+=("gimbal-sysid eval --model ced_r1_h2d4.json --data \$DATA/ced_unif.csv --inputs u1 --outputs y1 --fs 50 --range 400:500 --init 4 --mode free-run --json")
  commands+=("gimbal-sysid eval --model ced_r1_h2d4.json --data \$DATA/ced_unif.csv --inputs u1 --outputs y1 --fs 50 --range 0:500 --init 400 --mode free-run --json")
  print_commands
}

silverbox() {
  local train="train --data \$DATA/silverbox.csv --fs 610.35 --range 40650:105712 --structure narx --mode free-run --time-limit 600"
  echo "| model | name | seeds | arrow full (mV) | arrow no-extrap. (mV) | multisine (mV) |"
  echo "|---|---|---|---|---|---|"
  while IFS='|' read -r name label seeds args; do
    local range s volts
    local -a full=() inside=() multisine=()
    for s in $seeds; do
      "$G" ${train//\$DATA/$data} $args --seed "$s" --quiet -o "$work/$name.$s.json" >/dev/null 2>&1
      for range in 100:40575 100:32100 105712:127400; do
        volts=$(rmse "$work/$name.$s.json" --data "$data/silverbox.csv" --fs 610.35 --range "$range" --init 50)
        case $range in
          100:40575) full+=("$(python3 -c "print(1000 * $volts)")") ;;
          100:32100) inside+=("$(python3 -c "print(1000 * $volts)")") ;;
          *) multisine+=("$(python3 -c "print(1000 * $volts)")") ;;
        esac
      done
    done
    echo "| $label | \`$name\` | ${seeds// /, } | $(summary 3 "${full[@]}") | $(summary 3 "${inside[@]}") | $(summary 3 "${multisine[@]}") |"
    commands+=("gimbal-sysid $train $args --seed S --quiet -o $name.json")
  done <<'EOF'
sb_lin|linear OE, 4/4 delays|1|--hidden none --input-delays 4 --output-delays 4
sb_n10d4os_e150|NARX 10 tanh, 4/4, one-step start, 150 epochs|1 2 3 4 5|--hidden 10 --input-delays 4 --output-delays 4 --start one-step --epochs 150
sb_n10d4os_e500|NARX 10 tanh, 4/4, one-step start, 500 epochs|1|--hidden 10 --input-delays 4 --output-delays 4 --start one-step --epochs 500
EOF
  commands+=("# RMSE in V: arrow full 100:40575, no extrapolation 100:32100, multisine 105712:127400")
  commands+=("gimbal-sysid eval --model sb_n10d4os_e150.json --data \$DATA/silverbox.csv --fs 610.35 --range 100:40575 --init 50 --mode free-run --json")
  print_commands
}

case "$section" in
  silverbox) silverbox ;;
  tanks) tanks ;;
  ced) (cd "$work" && ced) ;;
  *) echo "real-data.sh: unknown section '$section' (tanks, ced or silverbox)" >&2; exit 2 ;;
esac
