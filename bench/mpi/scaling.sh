#!/usr/bin/env bash
# The scaling study of volshade-mpi on one machine: 1, 2 and 4 ranks (one
# thread each; 4 ranks oversubscribe a 2-core machine), sort-last to
# 1024², one JSON line per run (volshade-mpi bench). The model of 8–256
# nodes (bench/mpi/model.py) is calibrated from these lines.
#
#   bash bench/mpi/scaling.sh [FRAMES] > scaling.jsonl
set -euo pipefail
cd "$(dirname "$0")/../.."
FRAMES="${1:-5}"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
cargo build --release --quiet --manifest-path crates/volshade-mpi/Cargo.toml
MPI=crates/volshade-mpi/target/release/volshade-mpi
for input in sphere:size=512 phantom:size=256 sphere:size=1024; do
  for ranks in 1 2 4; do
    mpirun --oversubscribe -np "$ranks" "$MPI" bench "$input" --frames "$FRAMES" \
      --size 1024x1024 --zoom 1 --threads 1 --rotate 20,0,10
  done
done
