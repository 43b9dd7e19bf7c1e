#!/usr/bin/env bash
# volshade against VTK's CPU ray caster (vtkFixedPointVolumeRayCastMapper,
# VTK from PyPI, offscreen under Xvfb) on the same 8-bit data, the same
# views (volshade bench's), the same image size, the same opacity and
# lighting, 2 threads each, alternating in one run.
#
#   bash bench/peers/vtk.sh [ROUNDS] [FRAMES]
#
# Installs VTK and numpy into target/peers/venv (pip) and xvfb with apt-get
# when missing. Per case and round: volshade bench (surface: the sub-voxel
# and the paper's voxel surfaces, streaming and static; composite:
# pre-integrated and pre-classified, streaming and static), then VTK with
# an iso-surface (opacity 0 below the threshold, 1 from it) or the ramp.
# Prints each round and the medians, with VTK's time over each of
# volshade's (> 1: volshade faster). Nothing of VTK is part of volshade.
set -euo pipefail
cd "$(dirname "$0")/../.."
ROUNDS="${1:-3}"
FRAMES="${2:-10}"
DATA="${VOLSHADE_DATA:-$PWD/../shared/data}"
OUT="target/peers"
mkdir -p "$OUT"
if ! command -v xvfb-run >/dev/null; then
  export DEBIAN_FRONTEND=noninteractive
  apt-get install -y xvfb xauth >/dev/null || { apt-get update >/dev/null && apt-get install -y xvfb xauth >/dev/null; }
fi
if [ ! -x "$OUT/venv/bin/python" ]; then
  python3 -m venv "$OUT/venv"
  "$OUT/venv/bin/pip" install -q vtk numpy
fi
cargo build --release --locked -p volshade-cli >/dev/null 2>&1
VOLSHADE=target/release/volshade
PY="$OUT/venv/bin/python"

field() { sed -n "s/.*\"$1\": *\([0-9.e-]*\).*/\1/p" | head -1; }
ratio() { awk -v a="$1" -v b="$2" 'BEGIN { printf "%.2f", a / b }'; }
median() { sort -g | awk '{a[NR]=$1} END {print a[int((NR+1)/2)]}'; }
# The 2-thread row of MODE from a bench's JSON.
row() { sed 's/},{/}\n{/g' | grep "\"mode\":\"$1\"" | grep '"threads":2,' | field ms_per_frame; }

# name, file, convert flags, threshold, ramp LO:HI:A
CASES=(
  "ct-head|$DATA/ct-head/ct-head.nhdr|--window bone|40|10:255:0.3"
  "phantom-256|phantom:size=256||128|60:255:0.3"
)
SIZE=512x512
printf '%-12s %-9s %5s %9s %9s %9s %9s %9s | %9s %9s %9s %9s %9s\n' case blend round sub_strm sub_stat vox_stat vtk vtk/sub \
  int_strm int_stat cls_stat vtk vtk/int
SUMMARY=()
for c in "${CASES[@]}"; do
  IFS='|' read -r name file flags threshold ramp <<<"$c"
  raw="$OUT/$name.raw"
  # shellcheck disable=SC2086
  $VOLSHADE convert "$file" $flags --grey -o "$raw" >/dev/null
  info=$($VOLSHADE info "$file" $flags --json)
  dims=$(echo "$info" | sed -n 's/.*"dims": *\[\([0-9]*\), *\([0-9]*\), *\([0-9]*\).*/\1,\2,\3/p')
  spacing=$(echo "$info" | sed -n 's/.*"spacing": *\[\([0-9.e-]*\), *\([0-9.e-]*\), *\([0-9.e-]*\)\].*/\1,\2,\3/p')
  IFS=':' read -r lo hi a <<<"$ramp"
  common=(--raw-dims "$dims" --raw-spacing "$spacing" --size "$SIZE" --frames "$FRAMES" --mode both --json)
  light=(--threshold "$threshold")
  A=(); B=(); C=(); D=(); E=(); F=(); G=(); H=()
  for r in $(seq "$ROUNDS"); do
    s=$($VOLSHADE bench "$raw" "${common[@]}" "${light[@]}")
    sub_strm=$(echo "$s" | row "sub-voxel streaming"); sub_stat=$(echo "$s" | row "sub-voxel static"); vox_stat=$(echo "$s" | row static)
    vs=$(xvfb-run -a "$PY" bench/peers/vtk_peer.py "$raw" "$dims" "$spacing" "$SIZE" "$FRAMES" 2 "surface:$threshold" | field ms_per_frame)
    i=$($VOLSHADE bench "$raw" "${common[@]}" --blend composite --opacity "$lo:0,$hi:$a" --integration pre-integrated)
    k=$($VOLSHADE bench "$raw" "${common[@]}" --blend composite --opacity "$lo:0,$hi:$a" --integration pre-classified)
    int_strm=$(echo "$i" | row streaming); int_stat=$(echo "$i" | row static); cls_stat=$(echo "$k" | row static)
    vc=$(xvfb-run -a "$PY" bench/peers/vtk_peer.py "$raw" "$dims" "$spacing" "$SIZE" "$FRAMES" 2 "ramp:$lo:$hi:$a" | field ms_per_frame)
    A+=("$sub_strm"); B+=("$sub_stat"); C+=("$vox_stat"); D+=("$vs")
    E+=("$int_strm"); F+=("$int_stat"); G+=("$cls_stat"); H+=("$vc")
    printf '%-12s %-9s %5s %9.2f %9.2f %9.2f %9.2f %9s | %9.2f %9.2f %9.2f %9.2f %9s\n' "$name" both "$r" \
      "$sub_strm" "$sub_stat" "$vox_stat" "$vs" "$(ratio "$vs" "$sub_strm")" \
      "$int_strm" "$int_stat" "$cls_stat" "$vc" "$(ratio "$vc" "$int_strm")"
  done
  m() { printf '%s\n' "$@" | median; }
  a=$(m "${A[@]}"); b=$(m "${B[@]}"); c2=$(m "${C[@]}"); d=$(m "${D[@]}")
  e=$(m "${E[@]}"); f=$(m "${F[@]}"); g=$(m "${G[@]}"); h=$(m "${H[@]}")
  SUMMARY+=("$(printf '%-12s surface   sub-voxel streaming %.2f, static %.2f; voxel static %.2f; VTK %.2f ms: VTK/sub-voxel %s (streaming) %s (static), VTK/voxel %s' \
    "$name" "$a" "$b" "$c2" "$d" "$(ratio "$d" "$a")" "$(ratio "$d" "$b")" "$(ratio "$d" "$c2")")")
  SUMMARY+=("$(printf '%-12s composite pre-integrated streaming %.2f, static %.2f; pre-classified static %.2f; VTK %.2f ms: VTK/pre-integrated %s (streaming) %s (static), VTK/pre-classified %s' \
    "$name" "$e" "$f" "$g" "$h" "$(ratio "$h" "$e")" "$(ratio "$h" "$f")" "$(ratio "$h" "$g")")")
done
echo
echo "medians of $ROUNDS rounds, $FRAMES frames each, $SIZE, 2 threads (ms per frame; VTK/…: > 1 means volshade faster)"
printf '%s\n' "${SUMMARY[@]}"
