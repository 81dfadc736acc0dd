#!/usr/bin/env bash
# A model trained on a `signal design` record (envelope 50 % of the stop angle) against one
# trained on the thesis's random set, both scored free-run on the seven thesis sets.
# The design record is acquired from the virtual gimbal over loopback, as on a bench.
# Usage: scripts/design-vs-random.sh [WORKDIR]   (gimbal-sysid on the PATH, or built in
# target/release). Prints a Markdown table of free-run fit (%).
set -euo pipefail
here="$(cd "$(dirname "$0")/.." && pwd)"
export PATH="$here/target/release:$PATH"
work="${1:-$(mktemp -d)}"
mkdir -p "$work" && cd "$work"

gimbal-sysid datasets --out sets >/dev/null
# The hybrid starts from the twin's own lab tests, not the thesis's values (its linear core).
gimbal-sysid plant torque-test -o torque_angle.csv >/dev/null
gimbal-sysid physics identify --step sets/step.csv --torque-angle torque_angle.csv \
    -o physics.json >/dev/null
# The same length as the random set (20000 samples, 8 s), the lowest line two periods long.
# Two spectra: limited (the default: the resonance lowered to the band's low-frequency
# level, so the amplifier's unclipped range binds first) and flat (the envelope binds).
for spectrum in limited flat; do
  gimbal-sysid signal design --plant twin --max-angle 50% --band 0.25:50 --duration 8 \
      --spectrum "$spectrum" --seed 1 -o "design_${spectrum}_u.csv"
  rm -f port.txt
  gimbal-sysid virtual-gimbal --pace fast --once --port-file port.txt 2>/dev/null &
  for _ in $(seq 100); do [ -s port.txt ] && break; sleep 0.1; done
  gimbal-sysid acquire --device "tcp://127.0.0.1:$(cat port.txt)" \
      --input "design_${spectrum}_u.csv" -o "design_${spectrum}.csv" --quiet
  wait
done

# family: name and train flags (eval takes --rest-start for the free-run families).
families=(
  "narx-sp|--structure narx-sp --hidden 2 --input-delays 2 --output-delays 2 --epochs 200 --trials 3"
  "narx-oe|--structure narx --hidden none --input-delays 4 --output-delays 4 --mode free-run --rest-start"
  "narx-free|--structure narx --hidden 5 --input-delays 4 --output-delays 4 --mode free-run --rest-start --epochs 50"
  "hybrid|--structure hybrid --hidden 8 --physics physics.json --free j,c,k --epochs 50"
)
sets=(sine5 sine35 multifreq sines_multi chirp random step)
# A diverged free run has no fit: eval's JSON says where it diverged (and eval exits 1).
fit() { python3 -c 'import json,sys; d=json.load(sys.stdin); print("%.1f" % d["fit_pct"] if "fit_pct" in d else "div. %s" % d["error"]["sample"])'; }

printf '| trained on | family |'; for s in "${sets[@]}"; do printf ' %s |' "$s"; done; echo
printf '|---|---|'; for _ in "${sets[@]}"; do printf -- '---:|'; done; echo
for train in design_limited design_flat sets/random; do
  for f in "${families[@]}"; do
    name="${f%%|*}"; flags="${f#*|}"
    model="$(basename "$train")_$name.json"
    # shellcheck disable=SC2086
    gimbal-sysid train --data "$train.csv" $flags --seed 1 --quiet -o "$model" >/dev/null 2>&1
    printf '| %s | %s |' "$(basename "$train")" "$name"
    for s in "${sets[@]}"; do
      score=$( (gimbal-sysid eval --model "$model" --data "sets/$s.csv" --mode free-run \
          --rest-start --json 2>/dev/null || true) | fit)
      printf ' %s |' "$score"
    done
    echo
  done
done
