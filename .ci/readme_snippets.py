"""Run the README's optional snippets as written (CI, from the repository root).

    python3 .ci/readme_snippets.py mpi              # README.md's MPI lines, by bash
    python3 .ci/readme_snippets.py python PYTHON    # every ```python block of README.md,
                                                    # python/README.md and docs/REFERENCE.md, by PYTHON

The MPI lines' frame is compared with `volshade render --surface voxel`
(target/debug/volshade), as their comment says. Standard library only.
"""

import os
import re
import subprocess
import sys
import tempfile


def blocks(path: str, language: str) -> list:
    with open(path, encoding="utf-8") as f:
        return re.findall(r"```" + language + r"\n(.*?)```", f.read(), re.S)


def run_mpi() -> None:
    [lines] = [b for b in blocks("README.md", "sh") if "mpirun" in b]
    print("README.md's MPI lines:\n" + lines, flush=True)
    subprocess.run(["bash", "-euo", "pipefail", "-c", lines], check=True)
    expected = os.path.join(tempfile.mkdtemp(), "expected.png")
    subprocess.run(
        ["target/debug/volshade", "render", "phantom:size=512", "--surface", "voxel", "-o", expected],
        check=True,
    )
    with open("phantom.png", "rb") as a, open(expected, "rb") as b:
        same = a.read() == b.read()
    os.remove("phantom.png")
    if not same:
        sys.exit("README.md's mpirun frame differs from volshade render --surface voxel")


def run_python(python: str) -> None:
    for path in ("README.md", "python/README.md", "docs/REFERENCE.md"):
        for code in blocks(path, "python"):
            print(f"{path}'s Python block:\n{code}", flush=True)
            subprocess.run([python, "-c", code], check=True)


if __name__ == "__main__":
    if sys.argv[1:2] == ["mpi"]:
        run_mpi()
    elif sys.argv[1:2] == ["python"] and len(sys.argv) == 3:
        run_python(sys.argv[2])
    else:
        sys.exit(__doc__)
