#!/usr/bin/env bash
# This build against an older one, every mode, alternating in one run.
#
#   bash bench/compare.sh OLD_VOLSHADE [ROUNDS] [FRAMES]
#
# Builds volshade (release), then ROUNDS times (default 5) runs `volshade
# bench --paper-order --lit --json` of this build and of OLD_VOLSHADE back
# to back on each input (the 256³ sphere and noisy phantom, the CT head in
# its bone window), and prints the median ms per frame of each mode and
# thread count with old/new (> 1: this build is faster). Machines of this
# kind vary by 2× from minute to minute; only ratios from one run mean much.
# BENCH_FLAGS replaces `--paper-order --lit` for another blend, e.g.
#   BENCH_FLAGS="--blend composite --preset ct-bone" bash bench/compare.sh OLD
#   BENCH_FLAGS="--blend mip" bash bench/compare.sh OLD
set -euo pipefail
cd "$(dirname "$0")/.."
OLD="${1:?usage: bash bench/compare.sh OLD_VOLSHADE [ROUNDS] [FRAMES]}"
ROUNDS="${2:-5}"
FRAMES="${3:-9}"
DATA="${VOLSHADE_DATA:-$PWD/../shared/data}"
OUT="target/compare"
read -r -a FLAGS <<<"${BENCH_FLAGS:---paper-order --lit}"
mkdir -p "$OUT"
cargo build --release --locked -p volshade-cli >/dev/null 2>&1
NEW=target/release/volshade
# Both builds read the same raw 8-bit files (an older build may not know every generated volume).
$NEW convert sphere:size=256,supersample=1 --grey -o "$OUT/sphere-256.raw" >/dev/null
$NEW convert phantom:size=256 --grey -o "$OUT/phantom-256.raw" >/dev/null
CASES=("sphere-256|$OUT/sphere-256.raw|256,256,256|128")
CASES+=("phantom-256|$OUT/phantom-256.raw|256,256,256|128")
if [ -f "$DATA/ct-head/ct-head.nhdr" ]; then
  $NEW convert "$DATA/ct-head/ct-head.nhdr" --window bone --grey -o "$OUT/ct-head.raw" >/dev/null
  dims=$($NEW info "$DATA/ct-head/ct-head.nhdr" --json | sed -n 's/.*"dims": *\[\([0-9]*\), *\([0-9]*\), *\([0-9]*\).*/\1,\2,\3/p')
  t=$($NEW render "$OUT/ct-head.raw" --raw-dims "$dims" --size 8x8 -o "$OUT/t.png" --json | sed -n 's/.*"threshold": *\([0-9]*\).*/\1/p')
  CASES+=("ct-head|$OUT/ct-head.raw|$dims|$t")
fi
rows="$OUT/rows.txt"
: >"$rows"
for r in $(seq "$ROUNDS"); do
  for c in "${CASES[@]}"; do
    IFS='|' read -r name file dims threshold <<<"$c"
    for build in new old; do
      bin=$NEW; [ "$build" = old ] && bin=$OLD
      "$bin" bench "$file" --raw-dims "$dims" --threshold "$threshold" --frames "$FRAMES" "${FLAGS[@]}" --json \
        | python3 -c 'import json, sys
for r in json.load(sys.stdin)["rows"]:
    print(r["mode"], r["threads"], r["ms_per_frame"])' \
        | sed "s/^/$name $build /" >>"$rows"
    done
  done
done
printf '%-12s %-12s %3s %9s %9s %8s\n' case mode thr new_ms old_ms old/new
awk '{ k = $1 " " $3 " " $4; v[k " " $2] = v[k " " $2] " " $5; keys[k] = 1 }
  function median(s,   a, n, i, j, t) { n = split(s, a, " ");
    for (i = 2; i <= n; i++) { t = a[i] + 0; for (j = i - 1; j >= 1 && a[j] + 0 > t; j--) a[j + 1] = a[j]; a[j + 1] = t }
    return a[int((n + 1) / 2)] }
  END { for (k in keys) { n = v[k " new"]; o = v[k " old"];
        split(k, p, " "); mn = median(n); mo = (o == "") ? "nan" : median(o);
        printf "%-12s %-12s %3s %9.2f %9s %8s\n", p[1], p[2], p[3], mn, mo, (o == "") ? "-" : sprintf("%.2f", mo / mn) } }' "$rows" | sort
