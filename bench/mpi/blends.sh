#!/usr/bin/env bash
# volshade-mpi on 1 and 2 ranks (one thread each), alternating, for each
# blend: the 256³ noisy phantom to 512², nine views. One JSON line a run.
#
#   bash bench/mpi/blends.sh [ROUNDS] > blends.jsonl
set -euo pipefail
cd "$(dirname "$0")/../.."
ROUNDS="${1:-2}"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
cargo build --release --quiet --manifest-path crates/volshade-mpi/Cargo.toml
MPI=crates/volshade-mpi/target/release/volshade-mpi
for round in $(seq "$ROUNDS"); do
  for blend in "--blend surface" "--blend composite --opacity 60:0,200:0.3" "--blend mip"; do
    for ranks in 1 2; do
      # shellcheck disable=SC2086
      mpirun --oversubscribe -np "$ranks" "$MPI" bench phantom:size=256 --frames 9 \
        --size 512x512 --threads 1 $blend | sed "s/^{/{\"blend\":\"${blend#--blend }\",\"round\":$round,/"
    done
  done
done
