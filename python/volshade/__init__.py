"""volshade from Python: shade volumes from numpy arrays or files.

The renderer is Doggett and Hellestrand's video-rate smooth-shading
architecture, in Rust. Every keyword of :func:`render` and :class:`Renderer`
is the ``volshade render`` flag of the same name (``_`` for ``-``), parsed
by the same parser, so a frame here is the command line's PNG byte for
byte and a bad value gets the command line's one-line message.

Arrays:

* ``axes="zyx"`` (the default) is numpy's, napari's and scikit-image's
  order: ``volume[z, y, x]``, ``spacing=(dz, dy, dx)``.
* ``axes="xyz"`` is nibabel's: ``volume[x, y, z]``, ``spacing=(dx, dy, dz)``.

Any of uint8, int8, uint16, int16, uint32, int32, float32 and float64, in any
memory order. An array is copied once while the call holds the GIL, so
writing into it from another thread never races with a render. Other arrays are windowed as a file's
samples are: the 0.5–99.5th percentiles, or ``window=(lo, hi)``.

An array states no orientation. Like an unoriented file, it is taken as
RAS (x to the patient's right, y anterior, z superior) and shown from the
front; ``orient="none"`` uses the stored axes.

The GIL is released while a frame renders, so renders on several Python
threads run at once.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _volshade

__all__ = [
    "ESTIMATORS",
    "Renderer",
    "ScanVolume",
    "experiment_sphere",
    "gradient",
    "read",
    "render",
]

#: The named gradient estimators (``weights:A,E,C`` and ``gaussian5:SIGMA``
#: are accepted too).
ESTIMATORS: List[str] = list(_volshade.ESTIMATORS)

_DTYPES = ("uint8", "int8", "uint16", "int16", "uint32", "int32", "float32", "float64")


@dataclass(frozen=True)
class ScanVolume:
    """A file as :func:`read` gives it.

    ``array`` holds the stored samples in ``zyx`` order (``tzyx`` for a 4-D
    file), ``spacing`` is ``(dz, dy, dx)`` in mm, ``affine`` maps voxel
    indices ``(i, j, k, 1)`` (i along x) to RAS millimetres, and ``path``
    is the file. Pass it to :func:`render` or :class:`Renderer` to render
    the file as the command line does: its orientation and window included.
    """

    array: np.ndarray
    spacing: Tuple[float, float, float]
    affine: np.ndarray
    path: str
    oriented: bool
    auto_window: Tuple[float, float]
    slope: float
    intercept: float
    format: str
    #: The reading flags :func:`read` was given (a raw file's layout), which
    #: rendering the file again needs.
    read_flags: Tuple[str, ...] = ()
    #: For a file that states no orientation, the one assumed (``"LPS"`` for
    #: NRRD, MetaImage and DICOM, ``"RAS"`` for NIfTI and raw), else None.
    assumed_orientation: Optional[str] = None
    #: A colour file's RGB (``array``'s shape and a last axis of 3, its
    #: type), of which ``array`` holds the luminance (ITU-R BT.601); else None.
    colour: Optional[np.ndarray] = None
    #: What the reader assumed where the file is silent, one line each.
    notes: Tuple[str, ...] = ()


def _flag(name: str, value: Any) -> List[str]:
    """One keyword as ``volshade render`` flags."""
    flag = "--" + name.replace("_", "-")
    if value is None or value is False:
        return []
    if value is True:
        return [flag]
    if name == "size":
        width, height = value
        return [flag, f"{int(width)}x{int(height)}"]
    if name == "window" and not isinstance(value, str):
        low, high = value
        return [flag, f"{low}:{high}"]
    if name == "cut" and not isinstance(value, str):
        return [part for cut in value for part in (flag, str(cut))]
    if name in ("opacity", "colour", "color", "opacity_gradient") and not isinstance(value, str):
        return [flag, ",".join(f"{v}:{a}" for v, a in value)]
    if name == "axis_lights" and not isinstance(value, str):
        return [flag, ",".join(str(v) for v in value)]
    if isinstance(value, (tuple, list, np.ndarray)):
        return [flag, ",".join(str(float(v)) if isinstance(v, float) else str(v) for v in value)]
    return [flag, str(value)]


def _flags(options: Dict[str, Any]) -> List[str]:
    out: List[str] = []
    for name, value in options.items():
        if name == "lights":
            name = "axis_lights"
        out.extend(_flag(name, value))
    return out


Source = Union[np.ndarray, str, os.PathLike, ScanVolume]


def _source(volume: Source, spacing: Optional[Sequence[float]], axes: str, max_bytes: Optional[int] = None):
    """(source, dims, spacing, flags) for the native module: a path or
    name, or a C-contiguous array in stream order with its dims and spacing
    in x, y, z order; and the reading flags a ScanVolume carries."""
    if isinstance(volume, ScanVolume):
        return os.fspath(volume.path), None, None, list(volume.read_flags)
    if isinstance(volume, (str, os.PathLike)):
        return os.fspath(volume), None, None, []
    if not isinstance(volume, np.ndarray):
        raise ValueError(
            f"volume: expected a numpy array, a path or a ScanVolume, not {type(volume).__name__}"
        )
    if axes not in ("zyx", "xyz"):
        raise ValueError(f"axes: {axes!r} is not one of 'zyx' (numpy, napari) or 'xyz' (nibabel)")
    if volume.ndim != 3:
        raise ValueError(f"volume: the array has {volume.ndim} dimensions; a volume has 3")
    if volume.size == 0:
        raise ValueError(f"volume: the array is empty (shape {volume.shape}); each dimension must be at least 1")
    if volume.dtype.name not in _DTYPES:
        raise ValueError(f"volume: dtype {volume.dtype} is not supported; valid: {', '.join(_DTYPES)}")
    # The limits a file meets, checked before anything is copied (a strided
    # or broadcast view may stand for far more bytes than it holds).
    if volume.size > _volshade.MAX_VOXELS:
        raise ValueError(f"volume: the array has {volume.size} voxels; at most {_volshade.MAX_VOXELS}")
    limit = _volshade.MAX_BYTES if max_bytes is None else int(max_bytes)
    if volume.size * volume.dtype.itemsize > limit:
        raise ValueError(
            f"volume: the array's samples are {volume.size * volume.dtype.itemsize} bytes; "
            f"at most {limit} (max_input_bytes=)"
        )
    if spacing is None:
        spacing = (1.0, 1.0, 1.0)
    spacing = tuple(float(s) for s in spacing)
    if len(spacing) != 3 or not all(np.isfinite(s) and s > 0 for s in spacing):
        raise ValueError(f"spacing: {spacing} must be three finite millimetres > 0, in the array's axis order")
    # Stream order is x fastest: a C-order zyx array, or the transpose of an xyz one.
    stream = volume if axes == "zyx" else volume.transpose(2, 1, 0)
    spacing_xyz = spacing[::-1] if axes == "zyx" else spacing
    if not stream.dtype.isnative:
        stream = stream.astype(stream.dtype.newbyteorder("="))
    stream = np.ascontiguousarray(stream)
    nz, ny, nx = stream.shape
    return stream, [nx, ny, nz], list(spacing_xyz), []


def render(
    volume: Source,
    *,
    spacing: Optional[Sequence[float]] = None,
    axes: str = "zyx",
    rotate: Optional[Sequence[float]] = None,
    view: Optional[str] = None,
    size: Tuple[int, int] = (512, 512),
    estimator: Optional[str] = None,
    threshold: Union[int, str] = "auto",
    window: Union[str, Tuple[float, float]] = "auto",
    light: Union[None, str, Sequence[float]] = None,
    lights: Union[None, str, Sequence[str]] = None,
    shadows: bool = False,
    cut: Union[None, str, Sequence[str]] = None,
    blend: Optional[str] = None,
    opacity: Union[None, str, Sequence[Tuple[float, float]]] = None,
    colour: Union[None, str, Sequence[Tuple[float, str]]] = None,
    threads: Optional[int] = None,
    **flags: Any,
) -> np.ndarray:
    """Render one frame of ``volume``: a ``(H, W)`` uint8 grey image, or
    ``(H, W, 3)`` for a colour map.

    ``volume`` is a numpy array (see the module's help for ``axes`` and
    ``spacing``), a file or directory path (any format ``volshade`` reads),
    a generated volume's name (``"sphere:size=64"``) or a :class:`ScanVolume`.
    ``size`` is ``(width, height)``; ``rotate`` degrees about x, then y,
    then z; ``view`` a named view (``"anterior"``, ``"left"``, …);
    ``lights`` the axis lights (``["+x", "-y"]`` or patient names);
    ``cut`` one or several ``box:…``/``halfspace:…`` specs; ``opacity``
    ``[(grey, alpha), …]``; ``colour`` a map name or ``[(grey, "#rrggbb"), …]``.
    ``blend`` is ``"surface"`` unless given (``"composite"`` with a
    ``preset``), or ``"composite"``, ``"mip"``, ``"minip"``, ``"average"``.
    Any other ``volshade render`` flag is a keyword too: ``zoom=2``,
    ``lut=15``, ``index="msb"``, ``preset="ct-bone"``, ``orient="none"``,
    ``surface="voxel"`` (the paper's voxel surfaces; sub-voxel is the default), …
    """
    source, dims, xyz, read_flags = _source(volume, spacing, axes, flags.get("max_input_bytes"))
    _refuse_file_options(dims, flags)
    options = dict(
        rotate=rotate, view=view, size=size, estimator=estimator, threshold=threshold,
        window=window, light=light, lights=lights, shadows=shadows, cut=cut, blend=blend,
        opacity=opacity, colour=colour, threads=threads,
    )
    options.update(flags)
    return _volshade.render(source, read_flags + _flags(options), dims, xyz)


# The options that decide how a volume is read and windowed: a Renderer's
# volume is read once, so a frame cannot change them.
_READ_OPTIONS = (
    "window", "orient", "assume_orientation", "time", "series", "raw_dims", "raw_type", "raw_endian",
    "raw_skip", "raw_spacing", "max_input_bytes", "follow_symlinks",
)


# The options that say how a file is read: an array has none of them.
_FILE_OPTIONS = (
    "time", "series", "raw_dims", "raw_type", "raw_endian", "raw_skip", "raw_spacing",
    "assume_orientation", "follow_symlinks",
)


def _refuse_file_options(dims: Optional[Sequence[int]], options: Dict[str, Any]) -> None:
    """An array (``dims`` known) refuses the options only files take,
    rather than ignore them."""
    if dims is None:
        return
    for name in _FILE_OPTIONS:
        if options.get(name) is not None:
            raise ValueError(
                f"{name}: only for a volume file; an array is read as it is "
                f"(spacing= and axes= say how)"
            )


class Renderer:
    """A volume prepared once (static mode) and rendered from many views:
    for turntables and widgets. ``Renderer(volume, **options)`` takes what
    :func:`render` takes; ``r.render(rotate=…)`` (or any other keyword,
    which overrides the prepared one) gives the frame :func:`render` gives
    for the same options."""

    def __init__(
        self,
        volume: Source,
        *,
        spacing: Optional[Sequence[float]] = None,
        axes: str = "zyx",
        **options: Any,
    ) -> None:
        source, dims, xyz, read_flags = _source(volume, spacing, axes, options.get("max_input_bytes"))
        _refuse_file_options(dims, options)
        if "lights" in options:
            options["axis_lights"] = options.pop("lights")
        self._native = _volshade.Renderer(source, read_flags + _flags(options), dims, xyz)

    @property
    def prepared(self) -> str:
        """``"surface"`` or ``"translucent"`` when frames come from the
        prepared structure, ``"streaming"`` otherwise (MIP, double precision)."""
        return self._native.prepared

    def render(self, *, rotate: Optional[Sequence[float]] = None, **options: Any) -> np.ndarray:
        """One frame; ``rotate`` and ``threads`` alone reuse the prepared
        settings, turned and on that many threads (no flags parsed, nothing
        recomputed); any other keyword re-derives the settings as
        :func:`render` does."""
        threads = options.get("threads")
        fast_threads = threads is None or (
            isinstance(threads, int) and not isinstance(threads, bool) and 1 <= threads <= 256
        )
        if set(options) <= {"threads"} and fast_threads:
            rotation = None if rotate is None else [float(r) for r in rotate]
            return self._native.render([], rotation, threads)
        for name in _READ_OPTIONS:
            if name in options:
                raise ValueError(
                    f"{name}: a Renderer reads its volume once, with the {name} it was made with; "
                    f"make a new Renderer for another {name}"
                )
        if rotate is not None:
            options["rotate"] = rotate
        return self._native.render(_flags(options), None)


def gradient(
    volume: Source,
    *,
    spacing: Optional[Sequence[float]] = None,
    axes: str = "zyx",
    estimator: str = "farid5",
    window: Union[str, Tuple[float, float]] = "auto",
    threads: Optional[int] = None,
) -> np.ndarray:
    """The integer gradient of every voxel of the windowed volume: an int16
    array of the array's shape plus a last axis of 3, the components along
    the array's own axes in its order (``zyx``: ``[..., 0]`` is G_z; ``xyz``:
    ``[..., 0]`` is G_x). The gradient points toward brighter voxels."""
    # The gradient's size, checked before the array is copied.
    if isinstance(volume, np.ndarray) and 6 * volume.size > _volshade.MAX_BYTES:
        raise ValueError(
            f"volume: its gradient would be {6 * volume.size} bytes (three int16 a voxel); "
            f"at most {_volshade.MAX_BYTES}"
        )
    source, dims, xyz, read_flags = _source(volume, spacing, axes)
    flags = read_flags + _flags(dict(window=window, threads=threads))
    g = _volshade.gradient(source, estimator, flags, dims, xyz)
    # Native: (nz, ny, nx, 3) with components (G_x, G_y, G_z).
    if axes == "xyz":
        return np.ascontiguousarray(g.transpose(2, 1, 0, 3))
    return np.ascontiguousarray(g[..., ::-1])


def read(path: Union[str, os.PathLike], **options: Any) -> ScanVolume:
    """Read a volume file (NIfTI, NRRD, MetaImage, DICOM file or directory,
    VolPack .den, or raw with ``raw_dims=(x, y, z), raw_type="i16"``) with
    the command line's readers and limits; errors are its messages
    (``OSError`` for a file that cannot be read, ``ValueError`` for one
    that is malformed)."""
    path = os.fspath(path)
    read_flags = _flags(options)
    d = _volshade.read(path, read_flags)
    nx, ny, nz = d["dims"]
    shape = (d["time_points"], nz, ny, nx) if d["time_points"] > 1 else (nz, ny, nx)
    dtype = np.dtype(d["dtype"]).newbyteorder("<")
    array = np.frombuffer(d["data"], dtype=dtype).reshape(shape)
    colour = None
    if d["colour"] is not None:
        colour = np.frombuffer(d["colour"], dtype=dtype).reshape(shape + (3,))
    sx, sy, sz = d["spacing"]
    return ScanVolume(
        array=array,
        spacing=(sz, sy, sx),
        affine=np.array(d["affine"], dtype=np.float64),
        path=path,
        oriented=bool(d["oriented"]),
        auto_window=tuple(d["auto_window"]),
        slope=d["slope"],
        intercept=d["intercept"],
        format=d["format"],
        read_flags=tuple(read_flags),
        assumed_orientation=d["assumed_orientation"],
        colour=colour,
        notes=tuple(d["notes"]),
    )


def experiment_sphere(
    size: int = 64, supersample: int = 16, lut_bits: int = 5, threads: Optional[int] = None
) -> List[Dict[str, Any]]:
    """The paper's Table 1: the voxelised sphere shaded by the grey-level
    gradient and by cubic shading, in double precision and through a table,
    against exact normals. One dict a row, with the paper's values."""
    return _volshade.experiment_sphere(size, supersample, lut_bits, threads)
