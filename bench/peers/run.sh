#!/usr/bin/env bash
# volshade against VolPack (shear-warp, vpRenderClassifiedVolume) on the same
# 8-bit data, the same views and the same image sizes, alternating in one run.
#
#   bash bench/peers/run.sh [ROUNDS] [FRAMES]
#   PEER_SURFACE=0 bash bench/peers/run.sh ...   # only the translucent cases
#   VOLSHADE_BASELINE=/path/to/older/volshade bash bench/peers/run.sh ...
#   PEER_INTEGRATION=pre-integrated bash bench/peers/run.sh ...   # volshade's default composite
#                                   # (default here: pre-classified, VolPack's own order)
#
# With VOLSHADE_BASELINE set, an older build's static mode (2 threads) runs
# in the same rounds too (column base2), so a change is measured against
# its predecessor in one run.
#
# Installs libvolpack1-dev with apt-get when its header is missing, builds
# volpack_peer.c and volshade (release), converts each scan to 8-bit raw with
# `volshade convert --grey` so both programs read identical voxels, and then,
# ROUNDS times (default 5), runs volshade's static mode (1 thread and all)
# and VolPack back to back. Prints each round's times and the medians with
# the ratios. Nothing of VolPack is part of volshade.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROUNDS="${1:-5}"
FRAMES="${2:-30}"
DATA="${VOLSHADE_DATA:-$PWD/../shared/data}"
OUT="target/peers"
mkdir -p "$OUT"

if [ ! -f /usr/include/volpack.h ]; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y libvolpack1-dev >/dev/null || { apt-get update >/dev/null && apt-get install -y libvolpack1-dev >/dev/null; }
fi
gcc -O2 -o "$OUT/volpack_peer" bench/peers/volpack_peer.c -lvolpack -lm
cargo build --release --locked -p volshade-cli >/dev/null 2>&1
VOLSHADE=target/release/volshade

# name, file, extra convert flags, image size, threshold (empty: Otsu's)
CASES=(
  "mrbrain-small|$DATA/mrbrain-small/brainsmall.den||256x256|"
  "ct-head|$DATA/ct-head/ct-head.nhdr|--window bone|512x512|"
  "phantom-256|phantom:size=256||512x512|128"
  "sphere-256|sphere:size=256,supersample=1||512x512|128"
)
BASELINE="${VOLSHADE_BASELINE:-}"
INTEGRATION="${PEER_INTEGRATION:-pre-classified}"

field() { sed -n "s/.*\"$1\": *\([0-9.e-]*\).*/\1/p" | head -1; }
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.3f", a / b }'; }
median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }

printf '%-18s %-9s %6s %10s %10s %10s %10s %8s %8s %8s\n' case image round vs1_ms vs2_ms base2_ms volpack_ms "vp/vs1" "vp/vs2" "base/vs2"
SUMMARY=()
[ "${PEER_SURFACE:-1}" = 0 ] && CASES=()
for c in "${CASES[@]}"; do
  IFS='|' read -r name file flags size fixed <<<"$c"
  raw="$OUT/$name.raw"
  # shellcheck disable=SC2086
  $VOLSHADE convert "$file" $flags --grey -o "$raw" >/dev/null
  dims=$($VOLSHADE info "$file" $flags --json | sed -n 's/.*"dims": *\[\([0-9]*\), *\([0-9]*\), *\([0-9]*\).*/\1,\2,\3/p')
  IFS=',' read -r nx ny nz <<<"$dims"
  threshold=${fixed:-$($VOLSHADE render "$raw" --raw-dims "$dims" --size 8x8 -o "$OUT/t.png" --json | field threshold)}
  w=${size%x*}; h=${size#*x}
  vs1=(); vs2=(); vp=(); base=()
  for r in $(seq "$ROUNDS"); do
    json=$($VOLSHADE bench "$raw" --raw-dims "$dims" --size "$size" --mode static --frames "$FRAMES" --threshold "$threshold" --json)
    rows=$(echo "$json" | sed 's/},{/}\n{/g')
    a=$(echo "$rows" | grep '"mode":"static"' | grep '"threads":1,' | field ms_per_frame)
    b=$(echo "$rows" | grep '"mode":"static"' | grep '"threads":2,' | field ms_per_frame)
    p=$("$OUT/volpack_peer" "$raw" "$nx" "$ny" "$nz" "$w" "$h" "$FRAMES" "$threshold" | field ms_per_frame)
    q=nan
    if [ -n "$BASELINE" ]; then
      q=$("$BASELINE" bench "$raw" --raw-dims "$dims" --size "$size" --mode static --frames "$FRAMES" --threshold "$threshold" --json \
        | sed 's/},{/}\n{/g' | grep '"mode":"static"' | grep '"threads":2,' | field ms_per_frame)
    fi
    vs1+=("$a"); vs2+=("${b:-$a}"); vp+=("$p"); base+=("${q:-nan}")
    printf '%-18s %-9s %6s %10.3f %10.3f %10.3f %10.3f %8.2f %8.2f %8.2f\n' "$name" "$size" "$r" "$a" "${b:-$a}" "${q:-nan}" "$p" \
      "$(ratio "$p" "$a")" "$(ratio "$p" "${b:-$a}")" "$(ratio "${q:-nan}" "${b:-$a}")"
  done
  m1=$(printf '%s\n' "${vs1[@]}" | median); m2=$(printf '%s\n' "${vs2[@]}" | median); mp=$(printf '%s\n' "${vp[@]}" | median)
  mb=$(printf '%s\n' "${base[@]}" | median)
  SUMMARY+=("$(printf '%-18s %-9s %-6s %10.3f %10.3f %10.3f %10.3f %8.2f %8.2f %8.2f' "$name" "$size" median "$m1" "$m2" "$mb" "$mp" "$(ratio "$mp" "$m1")" "$(ratio "$mp" "$m2")" "$(ratio "$mb" "$m2")")")
done
echo
echo "medians of $ROUNDS rounds, $FRAMES frames each (ms per frame; ratio > 1: volshade faster)"
printf '%-18s %-9s %-6s %10s %10s %10s %10s %8s %8s %8s\n' case image "" volshade1 volshade2 baseline2 volpack "vp/vs1" "vp/vs2" "base/vs2"
printf '%s\n' "${SUMMARY[@]}"

# Translucent: volshade's composite (static: classified once, TranslucentVolume;
# streaming: everything every frame) against VolPack's vpRenderClassifiedVolume
# with the same opacity ramp (0 up to LO, linear to A at HI, held), and
# volshade's MIP beside its streaming composite. Streaming runs twice: with
# volshade's default estimator (Farid's 5×5×5) and with VolPack's own, the
# central difference (vpClassifyScalars' normals), column strmC. Classification times
# are printed beside each other once.
# name, file, extra convert flags, image size, LO, HI, A
TCASES=(
  "ct-head|$DATA/ct-head/ct-head.nhdr|--window bone|512x512|10|255|0.3"
  "phantom-256|phantom:size=256||512x512|60|255|0.3"
)
echo
echo "translucent (ms per frame; vs_static/vs_stream: volshade composite at 2 threads; mip: volshade MIP streaming, 2 threads)"
printf '%-14s %6s %10s %10s %10s %10s %10s %9s %9s %9s %9s\n' case round vs_static vs_stream vs_strmC mip volpack "vp/stat" "vp/strm" "vp/strmC" "strm/mip"
TSUMMARY=()
for c in "${TCASES[@]}"; do
  IFS='|' read -r name file flags size lo hi a <<<"$c"
  raw="$OUT/$name.raw"
  # shellcheck disable=SC2086
  $VOLSHADE convert "$file" $flags --grey -o "$raw" >/dev/null
  dims=$($VOLSHADE info "$file" $flags --json | sed -n 's/.*"dims": *\[\([0-9]*\), *\([0-9]*\), *\([0-9]*\).*/\1,\2,\3/p')
  IFS=',' read -r nx ny nz <<<"$dims"
  w=${size%x*}; h=${size#*x}
  st=(); sm=(); sc=(); mp=(); vp=()
  for r in $(seq "$ROUNDS"); do
    json=$($VOLSHADE bench "$raw" --raw-dims "$dims" --size "$size" --mode both --frames "$FRAMES" \
      --blend composite --opacity "$lo:0,$hi:$a" --integration "$INTEGRATION" --json)
    rows=$(echo "$json" | sed 's/{"blend"/\n{"blend"/g; s/{"cpu"/\n{"cpu"/g')
    s2=$(echo "$rows" | grep '"mode":"static"' | grep '"threads":2,' | field ms_per_frame)
    t2=$(echo "$rows" | grep '"mode":"streaming"' | grep '"threads":2,' | field ms_per_frame)
    prep=$(echo "$json" | sed -n 's/.*"prepare_ms": *\([0-9.e-]*\).*/\1/p' | head -1)
    m2=$($VOLSHADE bench "$raw" --raw-dims "$dims" --size "$size" --mode streaming --frames "$FRAMES" --blend mip --json \
      | sed 's/{"blend"/\n{"blend"/g; s/{"cpu"/\n{"cpu"/g' | grep '"mode":"streaming"' | grep '"threads":2,' | field ms_per_frame)
    c2=$($VOLSHADE bench "$raw" --raw-dims "$dims" --size "$size" --mode streaming --frames "$FRAMES" \
      --blend composite --opacity "$lo:0,$hi:$a" --integration "$INTEGRATION" --estimator central --json \
      | sed 's/{"blend"/\n{"blend"/g; s/{"cpu"/\n{"cpu"/g' | grep '"mode":"streaming"' | grep '"threads":2,' | field ms_per_frame)
    pj=$("$OUT/volpack_peer" "$raw" "$nx" "$ny" "$nz" "$w" "$h" "$FRAMES" "ramp:$lo:$hi:$a")
    p=$(echo "$pj" | field ms_per_frame)
    pprep=$(echo "$pj" | field prepare_ms)
    st+=("${s2:-nan}"); sm+=("${t2:-nan}"); sc+=("${c2:-nan}"); mp+=("${m2:-nan}"); vp+=("$p")
    printf '%-14s %6s %10.3f %10.3f %10.3f %10.3f %10.3f %9.2f %9.2f %9.2f %9.2f\n' "$name" "$r" "${s2:-nan}" "${t2:-nan}" "${c2:-nan}" "${m2:-nan}" "$p" \
      "$(ratio "$p" "${s2:-nan}")" "$(ratio "$p" "${t2:-nan}")" "$(ratio "$p" "${c2:-nan}")" "$(ratio "${t2:-nan}" "${m2:-nan}")"
  done
  a1=$(printf '%s\n' "${st[@]}" | median); a2=$(printf '%s\n' "${sm[@]}" | median)
  a3=$(printf '%s\n' "${mp[@]}" | median); a4=$(printf '%s\n' "${vp[@]}" | median)
  a5=$(printf '%s\n' "${sc[@]}" | median)
  TSUMMARY+=("$(printf '%-14s %-6s %10.3f %10.3f %10.3f %10.3f %10.3f %9.2f %9.2f %9.2f %9.2f   classify: volshade %s ms, volpack %s ms' "$name" median "$a1" "$a2" "$a5" "$a3" "$a4" \
    "$(ratio "$a4" "$a1")" "$(ratio "$a4" "$a2")" "$(ratio "$a4" "$a5")" "$(ratio "$a2" "$a3")" "${prep:-nan}" "${pprep:-nan}")")
done
echo
echo "translucent medians of $ROUNDS rounds, $FRAMES frames each (vp/…: > 1 means volshade faster)"
printf '%s\n' "${TSUMMARY[@]}"
