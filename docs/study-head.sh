#!/usr/bin/env bash
# The quick study's recommendation and its two summary tables, as README.md shows them
# (docs/reproduce.sh compares them). `study --quick`: 1 trial, 10 epochs, seeds fixed; 6 s.
#   bash docs/study-quick.sh [WORKDIR]
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
G=${G:-$root/target/release/gimbal-sysid}
[ -x "$G" ] || (cd "$root" && cargo build --release -q -p gimbal-sysid)
case "${1:-}" in
  quick) flags=(--quick) ;;
  full) flags=() ;;
  *) echo "usage: study-head.sh quick|full [WORKDIR]" >&2; exit 2 ;;
esac
work=${2:-$(mktemp -d)}
"$G" study "${flags[@]}" --out "$work/report" >/dev/null
# From the report's head: the recommendation's bullets, the tables and their captions (the
# prose around them carries wall times, which are not figures).
awk '/^## The study/ { exit } /^- \*\*|^\*\*|^\|/ { print; next } /^$/ { print }' \
  "$work/report/report.md" | cat -s
