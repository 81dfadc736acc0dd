#!/bin/bash
# The digital-twin figures of the state models: the hybrid and the neural state-space model
# beside the grey-box physics model, the best free-run NARX of issue 4 and the one-step
# NARX-SP run free. Run from the repository root:
#   bash docs/state-protocols.sh [OUT_DIR]
# (4 min on 2 cores; docs/reproduce.sh --slow compares the output with docs/state-models.md;
# wall times go to stderr)
# Every seed is fixed. The physical models start from the twin's own lab tests (the torque
# test and the step set, identified by `physics identify`), not from the thesis's values,
# which are the twin's linear core; the hybrid from the thesis start is shown beside, for
# comparison. Protocols: (a) random.csv only; (b) one 20 s broadband record: random steps
# within +-0.45 V, uniform holds of 5 ms to 1 s, signal seed 7, twin seed 9.
set -euo pipefail
G=${G:-target/release/gimbal-sysid}
[ -x "$G" ] || cargo build --release
OUT=${1:-state-protocols}
mkdir -p "$OUT"
SETS="sine5 sine35 multifreq sines_multi chirp random step"
"$G" datasets --out "$OUT/sets" --seed 1 >/dev/null
"$G" plant torque-test -o "$OUT/torque_angle.csv" >/dev/null
"$G" physics identify --step "$OUT/sets/step.csv" --torque-angle "$OUT/torque_angle.csv" \
  -o "$OUT/physics.json" > "$OUT/physics.log" 2>&1
"$G" signal random-steps --min-hold 0.005 --max-hold 1 --amplitude 0.45 --duration 20 \
  --seed 7 -o "$OUT/broadband_u.csv" >/dev/null
"$G" plant simulate --input "$OUT/broadband_u.csv" --seed 9 -o "$OUT/broadband.csv" >/dev/null

R2_DIGITS=5
. "$(dirname "$0")/protocol-table.sh"
run() { # name log args... (wall time into the log)
  local name=$1; shift
  local started=$EPOCHREALTIME
  "$G" "$@" --output "$OUT/$name.json" > "$OUT/$name.log" 2>&1
  awk -v a="$started" -v b="$EPOCHREALTIME" 'BEGIN { printf "%.2f s wall\n", b - a }' \
    >> "$OUT/$name.log"
}
for proto in a b; do
  case $proto in
    a) data="$OUT/sets/random.csv";;
    b) data="$OUT/broadband.csv";;
  esac
  d=(--data "$data" --outputs y)
  run "$proto-hybrid" train "${d[@]}" --structure hybrid --physics "$OUT/physics.json" --seed 1 --quiet
  run "$proto-hybrid_thesis" train "${d[@]}" --structure hybrid --physics thesis --seed 1 --quiet
  run "$proto-hybrid_c_held" train "${d[@]}" --structure hybrid --physics "$OUT/physics.json" \
    --free j,k --seed 1 --quiet
  run "$proto-neural_ss" train "${d[@]}" --structure neural-ss --states 3 \
    --encoder-lags 25 --horizons 500 --epochs 100 --rest-start --seed 1 --quiet
  run "$proto-greybox" physics fit "${d[@]}" --start "$OUT/physics.json"
  run "$proto-narx_free_run" train "${d[@]}" --structure narx --hidden 5 --input-delays 5 \
    --output-delays 5 --mode free-run --rest-start --epochs 100 --seed 1 --quiet
  run "$proto-narx_sp_one_step" train "${d[@]}" --structure narx-sp --hidden 2 \
    --input-delays 2 --output-delays 2 --trials 3 --seed 1 --quiet
  table "protocol ($proto): trained on $(basename "$data")" \
    "$OUT/$proto-hybrid.json" "$OUT/$proto-hybrid_thesis.json" "$OUT/$proto-hybrid_c_held.json" \
    "$OUT/$proto-neural_ss.json" "$OUT/$proto-greybox.json" \
    "$OUT/$proto-narx_free_run.json" "$OUT/$proto-narx_sp_one_step.json"
  echo
  for m in hybrid hybrid_thesis hybrid_c_held greybox; do
    log="$OUT/$proto-$m.log"
    params=$(grep -h "^physical parameters" "$log" || awk '/^(J|c|K) /{printf "%s%s %s", sep, $1, $3; sep=", "}' "$log")
    printf -- "- %s: %s\n" "$proto-$m" "${params#physical parameters: }"
    echo "$proto-$m: $(tail -1 "$log")" >&2
  done
done

# Why sine35 fails from random.csv: the twin with its bearing friction and cable hysteresis
# off, on sine35's input, against the twin's own noise-free output (and the c-held hybrid
# against both). Both losses act at the small angles of sine35's slow ring.
"$G" plant show --toml | sed -e 's/^enabled = true  # Dahl/enabled = false  # Dahl/' \
  -e 's/^enabled = true  # cable/enabled = false  # cable/' > "$OUT/no_friction.toml"
grep -q "enabled = false  # Dahl" "$OUT/no_friction.toml"
"$G" plant simulate --plant "$OUT/no_friction.toml" --input "$OUT/sets/sine35.csv" --seed 1 \
  -o "$OUT/sine35_no_friction.csv" >/dev/null
"$G" eval --model "$OUT/a-hybrid_c_held.json" --data "$OUT/sets/sine35.csv" --mode free-run \
  --rest-start --predictions "$OUT/sine35_c_held.csv" >/dev/null 2>&1
python3 - "$OUT" <<'PY'
import csv, sys
out = sys.argv[1]
col = lambda f, n: [float(r[n]) for r in csv.DictReader(open(f"{out}/{f}"))]
twin, smooth = col("sets/sine35.csv", "y_true"), col("sine35_no_friction.csv", "y_true")
model = col("sine35_c_held.csv", "y_hat")
def r2(a, b):  # 1 - SSE/SST of b against a
    m = sum(a) / len(a)
    return 1 - sum((x - y) ** 2 for x, y in zip(a, b)) / sum((x - m) ** 2 for x in a)
print(f"\nsine35, noise-free outputs, R2 (1 - SSE/SST): twin without friction and cable against "
      f"the twin {r2(twin, smooth):.4f}; a-hybrid_c_held against the twin {r2(twin, model):.4f}, "
      f"against the twin without friction and cable {r2(smooth, model):.4f}")
PY
