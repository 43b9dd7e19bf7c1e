"""Type stubs of the volshade package (see its module docstring)."""

import os
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import numpy.typing as npt

ESTIMATORS: List[str]

class ScanVolume:
    array: np.ndarray
    spacing: Tuple[float, float, float]
    affine: npt.NDArray[np.float64]
    path: str
    oriented: bool
    auto_window: Tuple[float, float]
    slope: float
    intercept: float
    format: str
    read_flags: Tuple[str, ...]
    assumed_orientation: Optional[str]
    colour: Optional[np.ndarray]
    notes: Tuple[str, ...]

Source = Union[np.ndarray, str, os.PathLike[str], ScanVolume]

def render(
    volume: Source,
    *,
    spacing: Optional[Sequence[float]] = ...,
    axes: str = ...,
    rotate: Optional[Sequence[float]] = ...,
    view: Optional[str] = ...,
    size: Tuple[int, int] = ...,
    estimator: Optional[str] = ...,
    threshold: Union[int, str] = ...,
    window: Union[str, Tuple[float, float]] = ...,
    light: Union[None, str, Sequence[float]] = ...,
    lights: Union[None, str, Sequence[str]] = ...,
    shadows: bool = ...,
    cut: Union[None, str, Sequence[str]] = ...,
    blend: str = ...,
    opacity: Union[None, str, Sequence[Tuple[float, float]]] = ...,
    colour: Union[None, str, Sequence[Tuple[float, str]]] = ...,
    threads: Optional[int] = ...,
    **flags: Any,
) -> npt.NDArray[np.uint8]: ...

class Renderer:
    def __init__(
        self,
        volume: Source,
        *,
        spacing: Optional[Sequence[float]] = ...,
        axes: str = ...,
        **options: Any,
    ) -> None: ...
    @property
    def prepared(self) -> str: ...
    def render(self, *, rotate: Optional[Sequence[float]] = ..., threads: Optional[int] = ..., **options: Any) -> npt.NDArray[np.uint8]: ...

def gradient(
    volume: Source,
    *,
    spacing: Optional[Sequence[float]] = ...,
    axes: str = ...,
    estimator: str = ...,
    window: Union[str, Tuple[float, float]] = ...,
    threads: Optional[int] = ...,
) -> npt.NDArray[np.int16]: ...

def read(path: Union[str, os.PathLike[str]], **options: Any) -> ScanVolume: ...

def experiment_sphere(
    size: int = ..., supersample: int = ..., lut_bits: int = ..., threads: Optional[int] = ...
) -> List[Dict[str, Any]]: ...
