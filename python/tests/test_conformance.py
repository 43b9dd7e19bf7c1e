"""Conformance with the reference readers, file by file.

Every file of nibabel's ``tests/data`` and pydicom's ``data/test_files``
that the reference library reads as an image volume must be read by
volshade with the reference's samples and geometry, or be refused (one
line, no crash) under a rule written here. Pairs, NIfTI-2 and colour files
that nibabel writes in the test from those volumes are held to the same.

The per-file table is docs/CONFORMANCE.md; set VOLSHADE_CONFORMANCE_TABLE
to a path to write it again.
"""

import os
from pathlib import Path

import numpy as np
import pytest

import volshade

nib = pytest.importorskip("nibabel", reason="nibabel is not installed (.ci/run installs it)")
pydicom = pytest.importorskip("pydicom", reason="pydicom is not installed (.ci/run installs it)")

NIBABEL_DATA = Path(nib.__file__).parent / "tests" / "data"
PYDICOM_DATA = Path(pydicom.__file__).parent / "data" / "test_files"

#: nibabel image classes volshade reads: the NIfTI family and Analyze.
NIFTI_FAMILY = (
    "Nifti1Image",
    "Nifti2Image",
    "Nifti1Pair",
    "Nifti2Pair",
    "AnalyzeImage",
    "Spm99AnalyzeImage",
    "Spm2AnalyzeImage",
)

#: Rules under which volshade refuses a file the reference reads.
RULES = {
    "other format": "a format volshade does not read (MINC, MGH, PAR/REC, AFNI, ECAT, GIFTI): refused in one line",
    "cifti": "CIFTI-2 (a NIfTI-2 file holding a matrix over brain ordinates, not a volume): refused in one line",
    "not 3-D": "more than 4 dimensions, or a 5-D vector image: refused in one line",
}

TABLE = []


def _record(suite, name, outcome, detail=""):
    TABLE.append((suite, name, outcome, detail))


def _refuses(path):
    """volshade refuses the file with a one-line error (not a crash)."""
    with pytest.raises((ValueError, OSError)) as e:
        volshade.read(path)
    message = str(e.value)
    assert "\n" not in message.strip(), message
    return message.replace(str(path), Path(path).name)[:70]


def _zyx(array):
    """nibabel's x, y, z[, t] order as volshade's [t,] z, y, x."""
    a = np.asarray(array)
    return a.transpose(tuple(range(a.ndim))[::-1]) if a.ndim <= 3 else a.transpose(3, 2, 1, 0)


def _compare_nibabel(path, img):
    """Samples (stored and scale) and affine equal nibabel's."""
    v = volshade.read(path)
    proxy = img.dataobj
    stored = proxy.get_unscaled() if hasattr(proxy, "get_unscaled") else np.asanyarray(proxy)
    stored = np.asarray(stored)
    if stored.ndim == 4 and stored.shape[3] == 1:
        stored = stored[..., 0]
    if stored.dtype.names:  # RGB24: a structured array of R, G, B
        rgb = np.stack([stored[n] for n in stored.dtype.names[:3]], axis=-1)
        want = rgb.transpose(2, 1, 0, 3)
        assert v.colour is not None and np.array_equal(v.colour, want), path
        y = np.round(want @ np.array([0.299, 0.587, 0.114]))
        assert np.array_equal(v.array, y.astype(v.array.dtype)), path
    else:
        assert v.array.shape == _zyx(stored).shape, (path, v.array.shape, stored.shape)
        assert np.array_equal(v.array, _zyx(stored), equal_nan=v.array.dtype.kind == "f"), path
        slope, inter = getattr(proxy, "slope", 1.0), getattr(proxy, "inter", 0.0)
        scaled_nib = _zyx(np.asarray(img.get_fdata()))
        scaled_vs = v.array.astype(np.float64) * v.slope + v.intercept
        assert np.allclose(scaled_vs, scaled_nib, rtol=1e-6, atol=1e-6 * abs(slope) + 1e-9, equal_nan=True), (
            path, slope, inter, v.slope, v.intercept)
    header = img.header
    stated = img.__class__.__name__.startswith(("Analyze", "Spm")) or any(
        int(header[k]) > 0 for k in ("qform_code", "sform_code") if k in header)
    if stated:
        assert np.allclose(v.affine, img.affine, atol=1e-4), (path, v.affine, img.affine)
        return "samples, scale and affine equal"
    # A NIfTI stating neither form: nibabel shows its Analyze-style
    # fallback; volshade reads no orientation and keeps the spacing.
    assert not v.oriented
    zooms = np.asarray(header.get_zooms()[:3], dtype=np.float64)
    assert np.allclose(np.abs(np.diag(v.affine)[:3]), zooms, rtol=1e-6)
    return "samples and scale equal; states no orientation (spacing equal)"


def _nibabel_cases():
    return sorted(p for p in NIBABEL_DATA.iterdir() if p.is_file() and not p.name.endswith((".py", ".m", ".rst", ".pyc")))


@pytest.mark.parametrize("path", _nibabel_cases(), ids=lambda p: p.name)
def test_every_nibabel_image_is_read_with_its_samples_and_affine_or_refused_by_rule(path):
    try:
        img = nib.load(str(path))
        np.asanyarray(img.dataobj)
    except Exception as e:  # not an image nibabel reads
        _record("nibabel", path.name, "nibabel does not read it as an image", type(e).__name__)
        return
    kind = img.__class__.__name__
    if kind == "Cifti2Image":
        _record("nibabel", path.name, "refused: " + RULES["cifti"], _refuses(path))
        return
    if kind not in NIFTI_FAMILY:
        _record("nibabel", path.name, "refused: " + RULES["other format"] + f" ({kind})", _refuses(path))
        return
    if len(img.shape) > 4 and any(n > 1 for n in img.shape[4:]):
        _record("nibabel", path.name, "refused: " + RULES["not 3-D"], _refuses(path))
        return
    _record("nibabel", path.name, _compare_nibabel(str(path), img), kind)


def _written_cases():
    sources = ["anatomical.nii", "example4d.nii.gz", "functional.nii", "standard.nii.gz",
               "example_nifti2.nii.gz", "reoriented_anat_moved.nii"]
    writers = [
        ("Nifti1Pair", ".hdr"), ("Nifti1Pair", ".img.gz"), ("Nifti2Pair", ".img"),
        ("Nifti2Image", ".nii"), ("Nifti2Image", ".nii.gz"), ("AnalyzeImage", ".hdr"),
        ("Nifti1Image", "-big.nii"),
    ]
    return [(s, w, e) for s in sources for (w, e) in writers]


@pytest.mark.parametrize("source,writer,ending", _written_cases(),
                         ids=lambda x: str(x))
def test_pairs_and_nifti2_files_nibabel_writes_read_as_nibabel_reads_them(tmp_path, source, writer, ending):
    img = nib.load(str(NIBABEL_DATA / source))
    data = np.asanyarray(img.dataobj.get_unscaled() if hasattr(img.dataobj, "get_unscaled") else img.dataobj)
    cls = getattr(nib, writer)
    if writer == "AnalyzeImage" and data.ndim > 3:
        data = data[..., 0]
    header = None
    label = writer
    if ending.startswith("-big"):
        label = writer + " (big-endian)"
        header = cls.header_class().as_byteswapped(">")
        ending = ending[len("-big"):]
    out = cls(data, img.affine, header)
    path = tmp_path / (Path(source).name.split(".")[0] + ending)
    nib.save(out, str(path))
    back = nib.load(str(path))
    _record("nibabel-written", f"{source} as {label} {path.name}", _compare_nibabel(str(path), back),
            back.__class__.__name__)


def test_an_rgb24_nifti_is_read_as_colour_with_its_luminance(tmp_path):
    rng = np.random.default_rng(7)
    rgb = rng.integers(0, 256, size=(6, 5, 4, 3), dtype=np.uint8)
    structured = rgb.copy().view(np.dtype([("R", "u1"), ("G", "u1"), ("B", "u1")])).reshape(6, 5, 4)
    img = nib.Nifti1Image(structured, np.diag([2.0, 3.0, 4.0, 1.0]))
    path = tmp_path / "rgb.nii.gz"
    nib.save(img, str(path))
    back = nib.load(str(path))
    _record("nibabel-written", "random RGB24 as Nifti1Image rgb.nii.gz", _compare_nibabel(str(path), back), "RGB24")
    v = volshade.read(path)
    assert any("colour" in n for n in v.notes)


# ---------------------------------------------------------------- pydicom

#: Every file pydicom 3.0 decodes (50 of its 78 test files) is read with
#: pydicom's samples exactly: lossy JPEG through libjpeg-turbo, the decoder
#: Pillow (pydicom's reference here) uses, and YBR_FULL turned into RGB as
#: pydicom computes it.
EXACT_AT_LEAST = 50


def _pydicom_cases():
    return sorted(p for p in PYDICOM_DATA.iterdir() if p.is_file())


def _pydicom_decoded(path):
    try:
        ds = pydicom.dcmread(str(path), force=True)
        return ds, ds.pixel_array
    except Exception:
        return None, None


def _geometry_matches(ds, v):
    """PixelSpacing, ImagePositionPatient and ImageOrientationPatient, where
    stated, equal volshade's affine (LPS → RAS)."""
    flip = np.array([-1.0, -1.0, 1.0])
    if "PixelSpacing" in ds:
        row, column = (float(x) for x in ds.PixelSpacing)
        assert np.isclose(np.linalg.norm(v.affine[:3, 0]), column)
        assert np.isclose(np.linalg.norm(v.affine[:3, 1]), row)
    if "ImageOrientationPatient" in ds and "PixelSpacing" in ds:
        o = np.array([float(x) for x in ds.ImageOrientationPatient])
        assert np.allclose(v.affine[:3, 0] / np.linalg.norm(v.affine[:3, 0]), flip * o[:3], atol=1e-4)
        assert np.allclose(v.affine[:3, 1] / np.linalg.norm(v.affine[:3, 1]), flip * o[3:], atol=1e-4)
    if "ImagePositionPatient" in ds and "ImageOrientationPatient" in ds:
        p = np.array([float(x) for x in ds.ImagePositionPatient])
        assert np.allclose(v.affine[:3, 3], flip * p, atol=1e-4)


def _compare_pydicom(path, ds, arr):
    v = volshade.read(path)
    samples = int(ds.get("SamplesPerPixel", 1))
    frames = int(ds.get("NumberOfFrames", 1) or 1)
    if samples == 3:
        want = arr.reshape(frames, int(ds.Rows), int(ds.Columns), 3)
        got = v.colour.reshape(want.shape)
    else:
        want = arr.reshape(frames, int(ds.Rows), int(ds.Columns))
        got = v.array.reshape(want.shape)
        if int(ds.BitsAllocated) == 1:
            want = want.astype(np.int64) * 255
            assert np.isclose(v.slope * 255, float(ds.get("RescaleSlope", 1.0)))
    diff = np.abs(got.astype(np.int64) - want.astype(np.int64))
    _geometry_matches(ds, v)
    assert diff.max() == 0, (path, diff.max(), np.mean(diff == 0))
    return "samples equal" + (" (RGB)" if samples == 3 else "")


#: Of the files pydicom decodes, how many volshade reads with equal samples.
DICOM_COUNTS = {"decoded": 0, "equal": 0}


@pytest.mark.parametrize("path", _pydicom_cases(), ids=lambda p: p.name)
def test_every_pydicom_image_is_read_with_its_samples_or_refused_by_rule(path):
    ds, arr = _pydicom_decoded(path)
    if arr is None:
        _record("pydicom", path.name, "pydicom does not decode it")
        return
    DICOM_COUNTS["decoded"] += 1
    outcome = _compare_pydicom(str(path), ds, arr)
    if outcome.startswith("samples equal"):
        DICOM_COUNTS["equal"] += 1
    _record("pydicom", path.name, outcome, f"{ds.file_meta.TransferSyntaxUID.name}, {ds.get('PhotometricInterpretation', '')}")


def test_zz_every_file_pydicom_decodes_is_read_and_most_with_equal_samples():
    if DICOM_COUNTS["decoded"] == 0:
        pytest.skip("the per-file pydicom tests did not run first")
    table = os.environ.get("VOLSHADE_CONFORMANCE_TABLE")
    if table:
        lines = [
            "# Conformance with nibabel and pydicom",
            "",
            f"Written by `python/tests/test_conformance.py` (nibabel {nib.__version__}, pydicom {pydicom.__version__}).",
            f"Of the {DICOM_COUNTS['decoded']} pydicom test files pydicom decodes, volshade reads "
            f"{DICOM_COUNTS['equal']} with equal samples and geometry. Every NIfTI-family",
            "file nibabel reads as an image, and every pair, NIfTI-2, Analyze and RGB24 file it writes",
            "in the test, is read with nibabel's samples, scale and affine.",
            "",
            "| suite | file | outcome | detail |",
            "|---|---|---|---|",
        ]
        for suite, name, outcome, detail in TABLE:
            lines.append(f"| {suite} | `{name}` | {outcome} | {str(detail).replace('|', '/')} |")
        Path(table).write_text("\n".join(lines) + "\n")
    assert DICOM_COUNTS["decoded"] >= 45
    assert DICOM_COUNTS["equal"] >= EXACT_AT_LEAST, DICOM_COUNTS
