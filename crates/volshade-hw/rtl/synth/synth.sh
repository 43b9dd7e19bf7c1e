#!/usr/bin/env bash
# Synthesis and timing of the RTL with yosys and nextpnr-ice40.
#
#   bash crates/volshade-hw/rtl/synth/synth.sh [OUT_DIR] [--no-pnr] [--ice40-only]
#
# 1. iCE40 HX8K: volshade_fpga_top with 64 x 64 planes and a 12-bit table
#    (synth_ice40), then place and route with nextpnr-ice40 at a 125 MHz
#    target (the paper's 8 ns): LUTs, flip-flops, RAM blocks, carry cells,
#    Fmax and the critical path.
# 2. iCE40 HX8K: the 5x5x5 gradient calculator alone (binomial5 weights,
#    32 x 32 planes: four planes of delay line fill the RAM blocks), with
#    place and route.
# 3. Generic: volshade_pe with 256 x 256 planes and a 15-bit table, and the
#    5x5x5 gradient calculator (binomial5 and farid5 weights) with 256 x 256
#    planes, yosys `synth` mapped to two-input gates by abc (memories kept
#    as memories): cells by type and the longest path in gates (ltp).
# The table ROM is the one volshade builds (hwsim --write-table). Reports go
# to OUT_DIR (default target/rtl-synth); a summary is printed at the end.
# Any yosys error fails the script (CI runs it with --no-pnr).
set -euo pipefail
here=$(cd "$(dirname "$0")/.." && pwd)
root=$(cd "$here/../../.." && pwd)
out=$root/target/rtl-synth
pnr=1
generic=1
for arg in "$@"; do
  case "$arg" in
    --no-pnr) pnr=0 ;;
    --ice40-only) generic=0 ;;
    -*) echo "synth.sh: unknown option $arg (--no-pnr, --ice40-only)" >&2; exit 2 ;;
    *) out=$arg ;;
  esac
done
mkdir -p "$out"
out=$(cd "$out" && pwd)
command -v yosys >/dev/null || { echo "synth.sh: yosys is not installed (apt-get install yosys)" >&2; exit 1; }
bin=$root/target/release/volshade
[ -x "$bin" ] || (cd "$root" && cargo build --release -p volshade-cli >/dev/null)
sources="$here/plane_buffer.v $here/gradient_calculator.v $here/shading_table.v $here/axonometric_projection.v $here/control_unit.v $here/volshade_pe.v"

# The tables: 12-bit for the iCE40, 15-bit for the generic netlist.
"$bin" hwsim sphere:size=64 --lut-bits 4 --index block-float --write-table "$out/lut12.hex" >/dev/null
"$bin" hwsim sphere:size=64 --lut-bits 5 --index block-float --write-table "$out/lut15.hex" >/dev/null

echo "== iCE40 HX8K, 64 x 64 planes, 12-bit table"
start=$(date +%s)
# The ROM reads lut.hex (LUT_FILE's default) from yosys's working folder.
cp "$out/lut12.hex" "$out/lut.hex"
(cd "$out" && yosys -q -l "$out/ice40.log" -p "read_verilog -defer $sources $here/fpga_top.v;
  hierarchy -top volshade_fpga_top -chparam MAX_NX 64 -chparam MAX_NY 64 -chparam B 4;
  synth_ice40 -top volshade_fpga_top -json $out/ice40.json; tee -o $out/ice40-stat.txt stat")
echo "yosys synth_ice40: $(( $(date +%s) - start )) s"
grep -E "Number of cells|SB_LUT4|SB_DFF|SB_RAM40|SB_CARRY" "$out/ice40-stat.txt" | sed 's/^ */  /'

if [ $pnr = 1 ] && command -v nextpnr-ice40 >/dev/null; then
  start=$(date +%s)
  nextpnr-ice40 --hx8k --package ct256 --json "$out/ice40.json" --freq 125 \
    --pcf-allow-unconstrained --timing-allow-fail --asc "$out/ice40.asc" --log "$out/nextpnr.log" --seed 1 >/dev/null 2>&1 || true
  echo "nextpnr-ice40: $(( $(date +%s) - start )) s"
  grep -E "Max frequency for clock|ICESTORM_LC|ICESTORM_RAM|SB_IO" "$out/nextpnr.log" | tail -5 | sed 's/^Info: */  /'
  # The critical path: its first and last lines.
  awk '/Critical path report for clock/{p=1} p&&/Info: *[0-9.]+ +[0-9.]+ +(Source|Sink)/{print "  " $0} /^Info: *$/{if(p)c++} c>2{exit}' "$out/nextpnr.log" | sed 's/Info: *//' | head -4
elif [ $pnr = 1 ]; then
  echo "nextpnr-ice40 is not installed: no place and route (apt-get install nextpnr-ice40 fpga-icestorm)"
fi

wide_sources="$here/plane_buffer.v $here/gradient_calculator.v $here/wide_gradient_calculator.v"
echo "== iCE40 HX8K, the 5x5x5 gradient calculator (binomial5), 32 x 32 planes"
start=$(date +%s)
(cd "$out" && yosys -q -l "$out/wide-ice40.log" -p "read_verilog -defer $wide_sources;
  hierarchy -top wide_gradient_calculator -chparam MAX_NX 32 -chparam MAX_NY 32;
  synth_ice40 -top wide_gradient_calculator -json $out/wide-ice40.json; tee -o $out/wide-ice40-stat.txt stat")
echo "yosys synth_ice40: $(( $(date +%s) - start )) s"
grep -E "Number of cells|SB_LUT4|SB_DFF|SB_RAM40|SB_CARRY" "$out/wide-ice40-stat.txt" | sed 's/^ */  /'
if [ $pnr = 1 ] && command -v nextpnr-ice40 >/dev/null; then
  nextpnr-ice40 --hx8k --package ct256 --json "$out/wide-ice40.json" --freq 125 \
    --pcf-allow-unconstrained --timing-allow-fail --log "$out/wide-nextpnr.log" --seed 1 >/dev/null 2>&1 || true
  grep -E "Max frequency for clock|ICESTORM_LC|ICESTORM_RAM" "$out/wide-nextpnr.log" | tail -3 | sed 's/^Info: */  /'
fi

[ $generic = 1 ] || exit 0
echo "== generic, 256 x 256 planes, 15-bit table"
start=$(date +%s)
cp "$out/lut15.hex" "$out/lut.hex"
(cd "$out" && yosys -q -l "$out/generic.log" -p "read_verilog -defer $sources;
  hierarchy -top volshade_pe -chparam MAX_NX 256 -chparam MAX_NY 256 -chparam B 5;
  synth -flatten -top volshade_pe -run begin:fine; opt -fast; techmap; opt -fast;
  abc -g AND,NAND,OR,NOR,XOR,XNOR,ANDNOT,ORNOT,MUX; opt_clean;
  tee -o $out/generic-stat.txt stat; tee -o $out/generic-ltp.txt ltp -noff")
echo "yosys synth (generic gates, memories kept): $(( $(date +%s) - start )) s"
grep -E "Number of cells|\\\$_|mem_v2" "$out/generic-stat.txt" | sed 's/^ */  /'
grep -E "Longest topological path" "$out/generic-ltp.txt" | sed 's/^ */  /'

for weights in "binomial5 D1=2 D2=1 S0=6 S1=4 S2=1 SHIFT=3" "farid5 D1=32 D2=13 S0=32 S1=19 S2=3 SHIFT=11"; do
  set -- $weights
  name=$1; shift
  chparams=""
  for a in "$@"; do chparams="$chparams -chparam ${a%=*} ${a#*=}"; done
  echo "== generic, the 5x5x5 gradient calculator ($name), 256 x 256 planes"
  start=$(date +%s)
  (cd "$out" && yosys -q -l "$out/wide-$name.log" -p "read_verilog -defer $wide_sources;
    hierarchy -top wide_gradient_calculator $chparams;
    synth -flatten -top wide_gradient_calculator -run begin:fine; opt -fast; techmap; opt -fast;
    abc -g AND,NAND,OR,NOR,XOR,XNOR,ANDNOT,ORNOT,MUX; opt_clean;
    tee -o $out/wide-$name-stat.txt stat; tee -o $out/wide-$name-ltp.txt ltp -noff")
  echo "yosys synth (generic gates, memories kept): $(( $(date +%s) - start )) s"
  grep -E "Number of cells|mem_v2" "$out/wide-$name-stat.txt" | sed 's/^ */  /'
  grep -E "Longest topological path" "$out/wide-$name-ltp.txt" | sed 's/^ */  /'
done
