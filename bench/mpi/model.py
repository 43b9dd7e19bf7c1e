#!/usr/bin/env python3
"""A model of volshade-mpi on 8-256 nodes, calibrated from bench/mpi/scaling.sh.

    python3 bench/mpi/model.py scaling.jsonl

Reads the JSON lines of `volshade-mpi bench` (1, 2 and 4 ranks on one
machine, one thread a rank) and prints, as Markdown:

1. the measured runs, with each stage's time and the speed-up over one rank;
2. the calibrated constants: the element's cost a voxel (one core), the
   merge's cost a pixel, the parallel efficiency of two ranks on two cores;
3. the model's frame time for 1024^3 and 4096^3 volumes to 1024^2 images on
   N = 8..256 nodes of C cores on a 10 or 100 Gbit/s network:

   t_visibility = tau * V / (N * C * e)
   t_shading    = sigma * P_covered / (k * C), k between N (visible surface
                  spread over the slabs) and 1 (one front slab hides the rest)
   t_exchange   = (8 + 1 + 1 + 2) * (N-1)/N * P / B + 3 * (N-1) * alpha
                  (keys, won masks, shades by direct-send; shade and coverage
                  gathered on rank 0; three all-to-alls of N-1 messages)
   t_merge      = mu * P / C
   t_frame      = the sum (the stages run one after another)

Standard library only: this is a documentation tool, not part of volshade.
"""
import json
import sys

PIXELS = 1024 * 1024
CORES = 32  # cores a node in the model (this machine has 2)
LATENCY = {10: 20e-6, 100: 3e-6}  # alpha a message, s: TCP on 10 GbE; RDMA on 100 Gbit/s


def main(path):
    rows = [json.loads(line) for line in open(path) if line.strip()]
    by = {}
    for r in rows:
        by[(r["input"], r["ranks"])] = r
    print("| volume | ranks | frame ms | element ms (slowest, fastest rank) | exchange | merge | gather | finish | speed-up | load s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        one = by[(r["input"], 1)]
        print(
            f"| {r['input']} | {r['ranks']} | {r['frame_ms']:.1f} | {r['element_ms_max']:.1f}, {r['element_ms_min']:.1f} "
            f"| {r['exchange_ms']:.2f} | {r['merge_ms']:.2f} | {r['gather_ms']:.2f} | {r['finish_ms']:.2f} "
            f"| {one['frame_ms'] / r['frame_ms']:.2f} | {r['load_ms'] / 1e3:.2f} |"
        )
    print()

    # Calibration from the largest volume: the visibility pass's cost a
    # voxel (one rank, one thread), its efficiency on two ranks of two
    # cores, the shading's cost a covered pixel, the merge's a base pixel.
    big = max((r for r in rows if r["ranks"] == 1), key=lambda r: r["volume"][0] ** 3)
    voxels = big["volume"][0] * big["volume"][1] * big["volume"][2]
    tau = big["visibility_ms_max"] * 1e-3 / voxels
    two = by.get((big["input"], 2))
    efficiency = big["visibility_ms_max"] / (2 * two["visibility_ms_max"]) if two else 1.0
    sigma = big["shading_ms_max"] * 1e-3 / max(big["pixels_covered_median"], 1)
    multi = [r for r in rows if r["ranks"] == 2]
    mu = sum(r["merge_ms"] / r["base_pixels"] for r in multi) / len(multi) * 1e-3
    loopback = sum(10 * r["base_pixels"] / 2 / (r["all_to_all_ms"] * 1e-3) for r in multi) / len(multi)
    print(f"Calibration ({big['input']}): visibility {tau * 1e9:.3f} ns a voxel on one core, "
          f"{efficiency:.2f} efficient on two ranks; shading {sigma * 1e9:.0f} ns a covered pixel; "
          f"merge {mu * 1e9:.2f} ns a base pixel; this machine's all-to-all {loopback / 1e9:.1f} GB/s a rank.")
    print()

    covered = 0.75 * PIXELS  # a volume framed to fill the image
    print(f"| volume | nodes ({CORES} cores) | network | visibility ms | shading ms (spread, one slab) | exchange + gather ms | merge ms | frames/s (spread, one slab) | voxels a node |")
    print("|---|---|---|---|---|---|---|---|---|")
    for edge in (1024, 4096):
        volume = edge ** 3
        for gbit in (10, 100):
            bandwidth = gbit * 1e9 / 8
            for nodes in (8, 16, 32, 64, 128, 256):
                visibility = tau * volume / (nodes * CORES * efficiency)
                spread, front = sigma * covered / (nodes * CORES), sigma * covered / CORES
                share = (nodes - 1) / nodes
                comm = (10 + 2) * share * PIXELS / bandwidth + 3 * (nodes - 1) * LATENCY[gbit]
                merge = mu * PIXELS / CORES
                fast = visibility + spread + comm + merge
                slow = visibility + front + comm + merge
                print(
                    f"| {edge}³ | {nodes} | {gbit} Gbit/s | {visibility * 1e3:.1f} | {spread * 1e3:.2f}, {front * 1e3:.1f} "
                    f"| {comm * 1e3:.2f} | {merge * 1e3:.2f} | {1 / fast:.0f}, {1 / slow:.0f} | {volume / nodes / 2**30:.2f} GiB |"
                )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "/dev/stdin")
