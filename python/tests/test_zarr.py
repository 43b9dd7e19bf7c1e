"""OME-Zarr and Zarr input, against files written by the reference writers.

Pyramids are written in the test by the ``ome-zarr`` package (NGFF 0.5,
Zarr v3, its default compression) and plain arrays by ``zarr`` (v2 with
blosc, v3 sharded with zstd); the same samples are written as ``.nii`` by
nibabel. Level 0 must render to the bytes of the ``.nii``; the level the
zoom chooses is reported; broken metadata and a truncated chunk are
refused in one line. The command line's binary is VOLSHADE_BIN, else
target/debug/volshade.
"""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

zarr = pytest.importorskip("zarr", reason="zarr is not installed (.ci/run installs it)")
ome_zarr_writer = pytest.importorskip("ome_zarr.writer", reason="ome-zarr is not installed (.ci/run installs it)")
nib = pytest.importorskip("nibabel", reason="nibabel is not installed (.ci/run installs it)")
import numcodecs  # noqa: E402  (zarr's own dependency)
from ome_zarr.io import parse_url  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


def cli():
    for c in [os.environ.get("VOLSHADE_BIN"), ROOT / "target/debug/volshade"]:
        if c and Path(c).is_file():
            return str(c)
    pytest.fail("no volshade binary: build it (cargo build -p volshade-cli) or set VOLSHADE_BIN")


def render(*args):
    return subprocess.run([cli(), "render", *map(str, args)], capture_output=True, text=True)


def ct_like(shape, dtype):
    """A (z, y, x) volume: a shell and a core over a ramp, off-centre."""
    z, y, x = np.indices(shape, dtype=np.float64)
    r = np.sqrt(((x - shape[2] * 0.45) / shape[2]) ** 2 + ((y - shape[1] * 0.5) / shape[1]) ** 2 + ((z - shape[0] * 0.55) / shape[0]) ** 2)
    v = np.where(r < 0.18, 1800.0, np.where(r < 0.33, 900.0, 100.0)) + 40.0 * np.sin(x * 0.7 + y * 0.3) + 3.0 * z
    return v.astype(dtype)


def nifti(path, volume_zyx, spacing_xyz):
    affine = np.diag([*spacing_xyz, 1.0])
    nib.save(nib.Nifti1Image(np.ascontiguousarray(volume_zyx.transpose(2, 1, 0)), affine), str(path))


FLAGS = [
    [],
    ["--surface", "voxel", "--rotate", "30,-40,10"],
    ["--blend", "mip", "--view", "left"],
    ["--preset", "ct-bone", "--window", "0:2000"],
]


def test_an_ome_zarr_pyramid_renders_level_0_as_its_nifti(tmp_path):
    volume = ct_like((30, 44, 52), np.uint16)
    spacing = (0.75, 0.75, 1.5)  # x, y, z in mm, exact in the NIfTI header's f32
    nifti(tmp_path / "v.nii", volume, spacing)
    store = parse_url(str(tmp_path / "v.ome.zarr"), mode="w").store
    root = zarr.group(store=store)
    ome_zarr_writer.write_image(
        image=volume,
        group=root,
        axes="zyx",
        scale={"z": spacing[2], "y": spacing[1], "x": spacing[0]},
        axes_units={"z": "millimeter", "y": "millimeter", "x": "millimeter"},
        scale_factors=(2, 4),
        storage_options=dict(chunks=(8, 16, 16)),
    )
    for flags in FLAGS:
        for extra in [["--level", "0"], ["--level", "0", "--slabs", "3"]]:
            nii, zr = tmp_path / "n.png", tmp_path / "z.png"
            a = render(tmp_path / "v.nii", *flags, *extra[2:], "-o", nii)
            b = render(tmp_path / "v.ome.zarr", *flags, *extra, "-o", zr, "--json")
            assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
            assert nii.read_bytes() == zr.read_bytes(), f"{flags} {extra}"
            line = json.loads(b.stdout)
            assert line["level"] == {"chosen": 0, "levels": 3}
            assert line["volume"] == [52, 44, 30]
            assert line["spacing"] == [0.75, 0.75, 1.5]
    # Zoomed out, the coarsest level whose voxels are no larger than a pixel.
    for zoom, level, dims in [(1.0, 0, [52, 44, 30]), (0.3, 1, [26, 22, 30]), (0.1, 2, [13, 11, 30])]:
        out = render(tmp_path / "v.ome.zarr", "--zoom", zoom, "-o", tmp_path / "l.png", "--json")
        assert out.returncode == 0, out.stderr
        line = json.loads(out.stdout)
        assert line["level"]["chosen"] == level, zoom
        assert line["volume"] == dims
    out = render(tmp_path / "v.ome.zarr", "--level", "3", "-o", tmp_path / "bad.png")
    assert out.returncode != 0 and "--level 3" in out.stderr and "levels 0..=2" in out.stderr, out.stderr
    assert not (tmp_path / "bad.png").exists()


def test_plain_zarr_arrays_v2_blosc_and_v3_sharded_render_as_their_nifti(tmp_path):
    volume = ct_like((24, 36, 40), np.int16)
    nifti(tmp_path / "v.nii", volume, (1.0, 1.0, 1.0))
    v2 = zarr.create_array(store=str(tmp_path / "v2.zarr"), shape=volume.shape, chunks=(5, 9, 11), dtype="int16", zarr_format=2, compressors=numcodecs.Blosc(cname="lz4", clevel=5, shuffle=numcodecs.Blosc.SHUFFLE))
    v2[:] = volume
    v3 = zarr.create_array(store=str(tmp_path / "v3.zarr"), shape=volume.shape, chunks=(4, 12, 8), shards=(8, 36, 40), dtype="int16", compressors=zarr.codecs.ZstdCodec(level=3))
    v3[:] = volume
    for name in ["v2.zarr", "v3.zarr"]:
        for flags in FLAGS:
            a = render(tmp_path / "v.nii", *flags, "-o", tmp_path / "n.png")
            b = render(tmp_path / name, *flags, "-o", tmp_path / "z.png")
            assert a.returncode == 0 and b.returncode == 0, a.stderr + b.stderr
            assert (tmp_path / "n.png").read_bytes() == (tmp_path / "z.png").read_bytes(), f"{name} {flags}"


def test_broken_metadata_and_a_truncated_chunk_are_refused_in_one_line(tmp_path):
    volume = ct_like((16, 20, 24), np.uint8)
    store = parse_url(str(tmp_path / "p.ome.zarr"), mode="w").store
    ome_zarr_writer.write_image(image=volume, group=zarr.group(store=store), axes="zyx", scale_factors=(2,), storage_options=dict(chunks=(4, 10, 12)))
    v2 = zarr.create_array(store=str(tmp_path / "a.zarr"), shape=volume.shape, chunks=(4, 10, 12), dtype="uint8", zarr_format=2)
    v2[:] = volume
    cases = []
    # Metadata cut short, or of the wrong kind.
    broken = tmp_path / "cut.ome.zarr"
    subprocess.run(["cp", "-r", str(tmp_path / "p.ome.zarr"), str(broken)], check=True)
    text = (broken / "zarr.json").read_text()
    (broken / "zarr.json").write_text(text[: len(text) // 2])
    cases.append(broken)
    bad_array = tmp_path / "bad.zarr"
    subprocess.run(["cp", "-r", str(tmp_path / "a.zarr"), str(bad_array)], check=True)
    (bad_array / ".zarray").write_text('{"zarr_format": 2, "shape": [16, 20], "chunks": "no"}')
    cases.append(bad_array)
    # Chunks declared far larger than any memory (decoded whole if read).
    huge = tmp_path / "huge.zarr"
    subprocess.run(["cp", "-r", str(tmp_path / "a.zarr"), str(huge)], check=True)
    meta = json.loads((huge / ".zarray").read_text())
    meta["chunks"] = [1 << 20, 1 << 20, 1 << 20]
    (huge / ".zarray").write_text(json.dumps(meta))
    cases.append(huge)
    # A chunk of level 0 truncated to half its bytes.
    truncated = tmp_path / "short.ome.zarr"
    subprocess.run(["cp", "-r", str(tmp_path / "p.ome.zarr"), str(truncated)], check=True)
    chunks = sorted(p for p in (truncated / "s0").rglob("*") if p.is_file() and p.name != "zarr.json")
    assert chunks, "level 0 has chunk files"
    chunks[0].write_bytes(chunks[0].read_bytes()[: max(1, chunks[0].stat().st_size // 2)])
    cases.append(truncated)
    for case in cases:
        out = render(case, "--level", "0", "-o", tmp_path / "o.png")
        lines = out.stderr.strip().splitlines()
        assert out.returncode != 0, case
        assert len(lines) == 1 and lines[0].startswith("error:") and case.name in lines[0], out.stderr
        assert "panicked" not in out.stderr
        assert not (tmp_path / "o.png").exists()
