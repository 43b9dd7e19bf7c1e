"""The Python binding's overhead: `Renderer.render` per frame against the
CLI's `volshade bench --mode static` on the same volume, views, image and
threads, alternating rounds in one run.

    python bench/python_binding.py [ROUNDS] [FRAMES]      # after `pip install .`

VOLSHADE_BIN names the CLI (default target/release/volshade). The CT head is
included when VOLSHADE_DATA is set. Prints ms per frame (median of the
rounds' medians) and the ratio Python / CLI (the goal: within 1.10).
"""

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import volshade

ROOT = Path(__file__).resolve().parents[1]
BIN = os.environ.get("VOLSHADE_BIN", str(ROOT / "target/release/volshade"))
ROUNDS = int(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1] != "--child" else 5
FRAMES = int(sys.argv[2]) if len(sys.argv) > 2 and sys.argv[1] != "--child" else 30
THREADS = 2
SIZE = (512, 512)


def view(k):
    """`volshade bench`'s view of frame k."""
    return (17.0 + 7.0 * k, 29.0 + 11.0 * k, 3.0 * k)


def cli_ms(spec):
    out = subprocess.run(
        # bench's own table is 15-bit; render's (and so the binding's) is
        # 21-bit: the same table on both sides, or the frames differ.
        [BIN, "bench", spec, "--size", f"{SIZE[0]}x{SIZE[1]}", "--mode", "static", "--frames", str(FRAMES),
         "--lut", "21", "--estimator", "farid5", "--json"],
        check=True, capture_output=True, text=True,
    ).stdout
    rows = json.loads(out)["rows"]
    return next(r["ms_per_frame"] for r in rows if r["mode"] == "static" and r["threads"] == THREADS)


def python_ms(spec):
    """A fresh Python process, as the CLI's is: prepare, one warm-up frame,
    the timed frames. (Timed in this process instead, right after a CLI
    run, the first hundred frames ran 1.4-1.6x slower than later ones on
    this virtual machine, whatever the warm-up: the two would not be timed
    alike.)"""
    out = subprocess.run([sys.executable, __file__, "--child", spec, str(FRAMES)],
                         check=True, capture_output=True, text=True).stdout
    return float(out)


def child(spec):
    renderer = volshade.Renderer(spec, size=SIZE, framing="volume", index="block-float", threads=THREADS)
    renderer.render(rotate=view(0))  # warm-up, as bench does
    times = []
    for k in range(FRAMES):
        # bench times its 1-thread row's frame of each view just before the
        # 2-thread one (rows interleaved); so does this, untimed.
        renderer.render(rotate=view(k), threads=1)
        start = time.perf_counter()
        renderer.render(rotate=view(k))
        times.append((time.perf_counter() - start) * 1e3)
    print(statistics.median(times))


if sys.argv[1:2] == ["--child"]:
    FRAMES = int(sys.argv[3])
    child(sys.argv[2])
    sys.exit(0)


cases = ["phantom:size=256"]
data = os.environ.get("VOLSHADE_DATA")
if data:
    cases.append(str(Path(data) / "ct-head" / "ct-head.nhdr"))
print(f"{ROUNDS} rounds of {FRAMES} frames, {SIZE[0]}x{SIZE[1]}, {THREADS} threads (ms per frame)")
print(f"{'volume':<24} {'cli static':>10} {'python':>10} {'python/cli':>10} {'paired':>10}")
for spec in cases:
    # bench's settings: the whole volume framed, block-float table, its threshold.
    cli, py = [], []
    for k in range(ROUNDS):
        # Alternate which goes first, so neither always follows the other.
        if k % 2 == 0:
            cli.append(cli_ms(spec))
            py.append(python_ms(spec))
        else:
            py.append(python_ms(spec))
            cli.append(cli_ms(spec))
    c, p = statistics.median(cli), statistics.median(py)
    # Each round's pair ran back to back; their ratio is less exposed to the
    # machine's drift over the run than the ratio of the medians.
    paired = statistics.median(b / a for a, b in zip(cli, py))
    print(f"{Path(spec).name:<24} {c:>10.2f} {p:>10.2f} {p / c:>10.2f} {paired:>10.2f}")
