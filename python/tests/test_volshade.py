"""The Python package against the command line and against itself.

Run by .ci/run in a fresh virtual environment after `pip install .`. The
command line's binary is VOLSHADE_BIN, else target/debug or target/release
in the repository. Tests of the real scans need VOLSHADE_DATA (they say
they skipped without it, and fail if it is set and the data is missing).
"""

import os
import resource
import struct
import subprocess
import threading
import time
import zlib
from pathlib import Path

import numpy as np
import pytest

import volshade

ROOT = Path(__file__).resolve().parents[2]


def cli():
    candidates = [os.environ.get("VOLSHADE_BIN"), ROOT / "target/debug/volshade", ROOT / "target/release/volshade"]
    for c in candidates:
        if c and Path(c).is_file():
            return str(c)
    pytest.fail("no volshade binary: build it (cargo build -p volshade-cli) or set VOLSHADE_BIN")


def read_png(path):
    """Decode an 8-bit grey or RGB PNG (what volshade writes) into an array."""
    data = Path(path).read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    at, idat, header = 8, b"", None
    while at < len(data):
        (length,) = struct.unpack(">I", data[at : at + 4])
        kind = data[at + 4 : at + 8]
        body = data[at + 8 : at + 8 + length]
        if kind == b"IHDR":
            header = struct.unpack(">IIBBBBB", body)
        elif kind == b"IDAT":
            idat += body
        at += 12 + length
    width, height, depth, colour, _, _, interlace = header
    assert depth == 8 and interlace == 0 and colour in (0, 2)
    channels = 1 if colour == 0 else 3
    raw = zlib.decompress(idat)
    stride = width * channels
    out = np.zeros((height, stride), dtype=np.uint8)
    previous = np.zeros(stride, dtype=np.int32)
    for y in range(height):
        f = raw[y * (stride + 1)]
        line = np.frombuffer(raw, dtype=np.uint8, count=stride, offset=y * (stride + 1) + 1).astype(np.int32)
        row = np.zeros(stride, dtype=np.int32)
        for x in range(stride):
            a = row[x - channels] if x >= channels else 0
            b = previous[x]
            c = previous[x - channels] if x >= channels else 0
            if f == 0:
                p = 0
            elif f == 1:
                p = a
            elif f == 2:
                p = b
            elif f == 3:
                p = (a + b) // 2
            else:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            row[x] = (line[x] + p) & 0xFF
        out[y] = row
        previous = row
    return out.reshape(height, width) if channels == 1 else out.reshape(height, width, 3)


def ball(n=48, dtype=np.uint8, scale=255):
    z, y, x = np.mgrid[:n, : n - 4, : n - 8]
    r = np.sqrt((x - (n - 9) / 2) ** 2 + (y - (n - 5) / 2) ** 2 + (z - (n - 1) / 2) ** 2)
    # A smooth edge, so that every dtype and window keeps a surface.
    return (np.clip(n / 3 - r + 0.5, 0, 1) * scale).astype(dtype)


def cli_render(tmp_path, array, spacing_xyz, args, raw_type="u8"):
    raw = tmp_path / "volume.raw"
    raw.write_bytes(np.ascontiguousarray(array).tobytes())
    nz, ny, nx = array.shape
    out = tmp_path / "cli.png"
    command = [cli(), "render", str(raw), "--raw-dims", f"{nx},{ny},{nz}", "--raw-type", raw_type,
               "--raw-spacing", ",".join(str(s) for s in spacing_xyz), "-o", str(out)] + args
    subprocess.run(command, check=True, capture_output=True)
    return read_png(out)


def test_render_of_a_numpy_sphere_is_the_clis_png_byte_for_byte(tmp_path):
    v = ball()
    spacing = (1.5, 1.0, 0.8)  # (dz, dy, dx)
    for kwargs, args in [
        (dict(), []),
        (dict(rotate=(20, -35, 10), size=(160, 120)), ["--rotate", "20,-35,10", "--size", "160x120"]),
        (dict(estimator="cubic", lut=15, index="msb", size=(96, 96)), ["--estimator", "cubic", "--lut", "15", "--index", "msb", "--size", "96x96"]),
        (dict(lights=["+x", "-y"], shadows=True, cut="box:0,0,0,20,20,20", size=(128, 128)),
         ["--axis-lights", "+x,-y", "--shadows", "--cut", "box:0,0,0,20,20,20", "--size", "128x128"]),
        (dict(blend="composite", opacity=[(30, 0), (255, 0.6)], colour="viridis", size=(80, 64)),
         ["--blend", "composite", "--opacity", "30:0,255:0.6", "--colour", "viridis", "--size", "80x64"]),
        (dict(blend="mip", view="left", size=(64, 64)), ["--blend", "mip", "--view", "left", "--size", "64x64"]),
    ]:
        image = volshade.render(v, spacing=spacing, **kwargs)
        want = cli_render(tmp_path, v, spacing[::-1], args)
        assert image.dtype == np.uint8 and image.shape == want.shape, kwargs
        assert np.array_equal(image, want), kwargs
    # Typed samples are windowed as the CLI windows a file's.
    v16 = ball(dtype=np.uint16, scale=3000)
    assert np.array_equal(volshade.render(v16, size=(96, 96)), cli_render(tmp_path, v16, (1, 1, 1), ["--size", "96x96"], "u16"))


def test_zyx_and_xyz_arrays_of_one_volume_give_one_image():
    v = ball()
    spacing_zyx = (2.0, 1.0, 0.5)
    a = volshade.render(v, spacing=spacing_zyx, rotate=(10, 40, 0), size=(128, 128))
    xyz = np.asfortranarray(v.transpose(2, 1, 0))  # nibabel's order and memory layout
    b = volshade.render(xyz, spacing=spacing_zyx[::-1], axes="xyz", rotate=(10, 40, 0), size=(128, 128))
    assert np.array_equal(a, b)
    assert a.max() > 0


def test_fortran_ordered_and_strided_arrays_render_like_contiguous_ones():
    big = ball(64)
    strided = big[::2, ::2, ::2]
    assert not strided.flags.c_contiguous
    fortran = np.asfortranarray(strided)
    contiguous = np.ascontiguousarray(strided)
    images = [volshade.render(a, size=(96, 96)) for a in (strided, fortran, contiguous)]
    assert all(np.array_equal(images[0], i) for i in images[1:])
    assert images[0].max() > 0


def test_every_dtype_the_readers_take_renders_and_equal_values_give_equal_images():
    base = ball(40).astype(np.float64) / 255.0
    images = {}
    for dtype, scale in [("uint8", 255), ("int8", 127), ("uint16", 4000), ("int16", 4000), ("uint32", 10**6),
                         ("int32", 10**6), ("float32", 1.0), ("float64", 1.0)]:
        v = np.round(base * scale).astype(dtype) if "int" in dtype else (base * scale).astype(dtype)
        image = volshade.render(v, size=(80, 80), threshold=128)
        assert image.shape == (80, 80) and image.max() > 0, dtype
        images[dtype] = image
    # The same values in a wider integer type are windowed to the same greys.
    assert np.array_equal(images["uint16"], images["int16"])
    assert np.array_equal(images["uint32"], images["int32"])
    assert np.array_equal(images["float32"], images["float64"])
    # A big-endian array is read by value, not by bytes.
    big_endian = ball(40, np.uint16, 4000).astype(">u2")
    assert np.array_equal(volshade.render(big_endian, size=(64, 64)), volshade.render(big_endian.astype("<u2"), size=(64, 64)))


def test_a_window_in_the_arrays_units_and_a_uint8_array():
    v = ball()
    # The automatic window of uint8 is the identity, so (0, 255) is the same frame.
    assert np.array_equal(volshade.render(v, size=(64, 64)), volshade.render(v, window=(0, 255), size=(64, 64)))
    narrow = volshade.render(v, window=(0, 128), size=(64, 64), threshold=200)
    assert not np.array_equal(narrow, volshade.render(v, size=(64, 64), threshold=200))


def test_issue37_16_a_preset_takes_the_composite_blend_and_a_renderer_refuses_read_options(tmp_path):
    v = ball(40)
    # The wrapper used to send --blend surface always, so a preset was refused.
    image = volshade.render(v, preset="ct-bone", size=(64, 64))
    assert np.array_equal(image, cli_render(tmp_path, v, (1, 1, 1), ["--preset", "ct-bone", "--size", "64x64"]))
    assert np.array_equal(volshade.render(v, blend="average", size=(48, 48)),
                          cli_render(tmp_path, v, (1, 1, 1), ["--blend", "average", "--size", "48x48"]))
    # A Renderer read its volume once: overriding how it is read is refused, not ignored.
    r = volshade.Renderer(v, size=(64, 64))
    for name, value in [("window", (0, 100)), ("orient", "none"), ("time", 1)]:
        with pytest.raises(ValueError, match=name) as e:
            r.render(**{name: value})
        assert "\n" not in str(e.value)


def test_issue37_10_an_arrays_size_is_checked_before_anything_is_copied():
    # Broadcast views hold one sample but stand for gigabytes: refused at
    # once, by the limits a file meets, before any copy.
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB
    too_many_bytes = np.broadcast_to(np.float64(1), (1500, 1024, 1024))  # 12.6 GB
    with pytest.raises(ValueError, match="bytes; at most") as e:
        volshade.render(too_many_bytes)
    assert "\n" not in str(e.value)
    too_many_voxels = np.broadcast_to(np.uint8(1), (10500, 10500, 10500))  # past 2^40
    with pytest.raises(ValueError, match="voxels; at most 1099511627776"):
        volshade.render(too_many_voxels)
    gradient_too_big = np.broadcast_to(np.uint8(1), (1400, 1024, 1024))  # its gradient: 8.8 GB
    with pytest.raises(ValueError, match="gradient would be"):
        volshade.gradient(gradient_too_big)
    # A copy of any of them would raise the peak by 1.4 GB and more.
    grown = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - peak
    assert grown < 200 << 10, f"refused without copying (the peak grew {grown} KiB)"


def test_renderer_frames_equal_render_frames():
    v = ball(56)
    for options in [dict(size=(128, 96)), dict(size=(96, 96), estimator="sobel", lut=15),
                    dict(size=(96, 96), blend="composite", opacity=[(40, 0), (255, 0.5)], lut=21)]:
        r = volshade.Renderer(v, spacing=(1.2, 1.0, 1.0), **options)
        assert r.prepared in ("surface", "translucent"), options
        for rotate in [(0, 0, 0), (30, 45, 0), (-20, 200, 15)]:
            a = r.render(rotate=rotate)
            b = volshade.render(v, spacing=(1.2, 1.0, 1.0), rotate=rotate, **options)
            assert np.array_equal(a, b), (options, rotate)
    # Another option than the rotation overrides the prepared one.
    r = volshade.Renderer(v, size=(64, 64))
    assert np.array_equal(r.render(view="left", zoom=1.5), volshade.render(v, size=(64, 64), view="left", zoom=1.5))
    # The thread count alone keeps the prepared settings: the same bytes for
    # any count; a count out of range is the CLI's one-line error.
    for threads in (1, 2, 7):
        assert np.array_equal(r.render(rotate=(10, 20, 30), threads=threads),
                              volshade.render(v, size=(64, 64), rotate=(10, 20, 30), threads=1))
    for bad in (0, 257, True, 2**70):
        with pytest.raises(ValueError, match="threads") as e:
            r.render(threads=bad)
        assert "\n" not in str(e.value)
    mip = volshade.Renderer(v, blend="mip", size=(64, 64))
    assert mip.prepared == "streaming"
    assert np.array_equal(mip.render(rotate=(0, 90, 0)), volshade.render(v, blend="mip", size=(64, 64), rotate=(0, 90, 0)))


def test_renders_on_two_python_threads_are_correct_and_run_at_once():
    spec = "phantom:size=160"
    one = volshade.render(spec, size=(384, 384), threads=1)
    results = {}

    def work(k):
        results[k] = volshade.render(spec, size=(384, 384), threads=1, rotate=(0, 0, 0))

    threads = [threading.Thread(target=work, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert all(np.array_equal(results[k], one) for k in range(2))

    # The GIL is released while a frame renders: this thread keeps running
    # Python through the middle of another thread's render. (Held, it could
    # run only at the render's edges, within one switch interval.) No
    # timing ratio: the order of events is what is asserted.
    span = {}

    def timed_render():
        span["start"] = time.perf_counter()
        volshade.render(spec, size=(384, 384), threads=1)
        span["end"] = time.perf_counter()

    ticks = []
    worker = threading.Thread(target=timed_render)
    worker.start()
    while worker.is_alive():
        ticks.append(time.perf_counter())
    worker.join()
    start, end = span["start"], span["end"]
    middle = (start + 0.3 * (end - start), end - 0.3 * (end - start))
    inside = [t for t in ticks if middle[0] < t < middle[1]]
    assert len(inside) > 100, (len(inside), len(ticks), end - start)


@pytest.mark.parametrize(
    "call, error, words",
    [
        (lambda: volshade.render(np.zeros((4, 4), np.uint8)), ValueError, "2 dimensions"),
        (lambda: volshade.render(np.zeros((0, 4, 4), np.uint8)), ValueError, "empty"),
        (lambda: volshade.render(np.zeros((4, 4, 4), np.uint8), spacing=(1, float("nan"), 1)), ValueError, "spacing"),
        (lambda: volshade.render(np.zeros((4, 4, 4), np.uint8), spacing=(1, 0, 1)), ValueError, "spacing"),
        (lambda: volshade.render(np.zeros((4, 4, 4), np.complex64)), ValueError, "dtype"),
        (lambda: volshade.render(np.zeros((4, 4, 4), np.uint8), axes="yxz"), ValueError, "axes"),
        (lambda: volshade.render(ball(), nonsense=3), ValueError, "--nonsense"),
        (lambda: volshade.render(ball(), estimator="foo"), ValueError, "farid5"),
        (lambda: volshade.render(ball(), size=(0, 10)), ValueError, "--size"),
        (lambda: volshade.render(ball(), threshold=300), ValueError, "0..=255"),
        (lambda: volshade.render(ball(), window=(5, 5)), ValueError, "window"),
        (lambda: volshade.render("/no/such/file.nii"), OSError, "no such file"),
        (lambda: volshade.read("/no/such/file.nii"), OSError, "no such file"),
        (lambda: volshade.render(42), ValueError, "numpy array"),
        (lambda: volshade.gradient(ball(), estimator="gaussian5:9"), ValueError, "0.5..=2"),
    ],
)
def test_bad_input_raises_the_right_exception_with_one_line(call, error, words):
    with pytest.raises(error) as e:
        call()
    message = str(e.value)
    assert "\n" not in message and words in message, message


def test_the_gradient_follows_the_arrays_axes():
    v = np.zeros((9, 10, 11), np.uint8)
    v[:, :, 6:] = 200  # brighter toward +x
    g = volshade.gradient(v, estimator="central")
    assert g.shape == (9, 10, 11, 3) and g.dtype == np.int16
    # zyx: the last component is G_x.
    assert g[4, 5, 5, 2] == 200 and g[4, 5, 5, 0] == 0 and g[4, 5, 5, 1] == 0
    gx = volshade.gradient(np.asfortranarray(v.transpose(2, 1, 0)), axes="xyz", estimator="central")
    assert gx.shape == (11, 10, 9, 3)
    assert np.array_equal(gx, g.transpose(2, 1, 0, 3)[..., ::-1])
    assert "farid5" in volshade.ESTIMATORS


def test_the_papers_table_1_as_rows():
    rows = volshade.experiment_sphere(size=32, supersample=4)
    assert [r["method"] for r in rows] == ["gradient", "cubic", "gradient", "cubic"]
    assert rows[2]["lut_index_bits"] == 15 and rows[0]["lut_index_bits"] is None
    # The paper's qualitative result: cubic's mean square below the gradient's.
    assert rows[1]["mean_square"] < rows[0]["mean_square"]
    assert rows[0]["paper"] == (-7.6, 214.6, 272.1)


def data_dir():
    d = os.environ.get("VOLSHADE_DATA")
    if not d:
        pytest.skip("skipped: VOLSHADE_DATA is not set")
    return Path(d)


def test_a_scan_read_and_rendered_as_the_cli_renders_it(tmp_path):
    path = data_dir() / "ct-head" / "ct-head.nhdr"
    assert path.is_file(), f"VOLSHADE_DATA is set but {path} is missing"
    scan = volshade.read(path)
    assert scan.array.shape == (108, 256, 256) and scan.array.dtype == np.int16
    assert scan.spacing[0] == pytest.approx(1.5)
    assert scan.affine.shape == (4, 4) and scan.affine[3, 3] == 1
    image = volshade.render(scan, window="bone", view="left", size=(160, 160))
    out = tmp_path / "ct.png"
    subprocess.run([cli(), "render", str(path), "--window", "bone", "--view", "left", "--size", "160x160", "-o", str(out)],
                   check=True, capture_output=True)
    assert np.array_equal(image, read_png(out))
    # Its samples as an array, with the file's window, are the same picture
    # but for the orientation the file states; the stored axes agree.
    by_array = volshade.render(scan.array, spacing=scan.spacing, window="bone", orient="none", size=(160, 160))
    by_file = volshade.render(scan, window="bone", orient="none", size=(160, 160))
    assert np.array_equal(by_array, by_file)
    # The NRRD states no orientation: taken as LPS unless told otherwise.
    assert scan.assumed_orientation == "LPS" and not scan.oriented
    ras = volshade.read(path, assume_orientation="RAS")
    assert ras.assumed_orientation == "RAS"
    assert not np.array_equal(ras.affine, scan.affine)


def test_an_array_refuses_the_options_only_files_take():
    array = np.zeros((8, 8, 8), np.uint8)
    array[2:6, 2:6, 2:6] = 200
    for name, value in [("time", 1), ("raw_dims", (8, 8, 8)), ("series", "1.2.3"),
                        ("assume_orientation", "LPS")]:
        with pytest.raises(ValueError, match=f"^{name}: only for a volume file"):
            volshade.render(array, **{name: value})
        with pytest.raises(ValueError, match=f"^{name}: only for a volume file"):
            volshade.Renderer(array, **{name: value})
    # The defaults pass.
    assert volshade.render(array, size=(16, 16)).shape == (16, 16)
