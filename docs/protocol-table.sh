# Shared by docs/twin-protocols.sh and docs/state-protocols.sh (sourced, not run): free-run
# figures of model files on the thesis sets in $OUT/sets, as one markdown table. Needs $G
# (the binary), $OUT and $SETS; $R2_DIGITS sets the R2 precision (default 4).
metric() { # model set column -> "R2 RMSE"
  "$G" eval --model "$1" --data "$OUT/sets/$2.csv" --outputs "$3" --mode free-run --rest-start --json 2>/dev/null |
    python3 -c "import json,sys; d=json.load(sys.stdin); print('%.${R2_DIGITS:-4}f %.3e' % (d['r2'], d['rmse']))" ||
    echo "diverged -"
}
table() { # title models...
  echo; echo "### $1"; echo
  echo "free-run R2 (thesis: squared correlation) and RMSE (rad/s) against y (measured) / y_true (noise-free)"; echo
  printf "| set |"; for m in "${@:2}"; do printf " %s R2 y | RMSE y | RMSE y_true |" "$(basename "$m" .json)"; done; echo
  printf "|---|"; for m in "${@:2}"; do printf -- "---|---|---|"; done; echo
  for s in $SETS; do
    printf "| %s |" "$s"
    for m in "${@:2}"; do
      read -r r2 rmse < <(metric "$m" "$s" y); read -r _ rmse_t < <(metric "$m" "$s" y_true)
      printf " %s | %s | %s |" "$r2" "$rmse" "$rmse_t"
    done; echo
  done
}
