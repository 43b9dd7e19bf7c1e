//! `volshade._volshade`: the Python binding's native module.
//!
//! A thin layer over the front ends' shared schema (`volshade_settings`): the
//! Python package turns keyword arguments into the `render` flags of the
//! same names, and this module parses them with the same parser, reads and
//! windows the input with the same code and makes the frame with the same
//! settings, so a Python frame is the CLI's PNG byte for byte and its
//! errors are the CLI's one-line messages. Arrays arrive C-contiguous in
//! stream order (x fastest) from the Python side, which does the axis and
//! order handling with numpy; a uint8 array is copied once (with the GIL
//! held, so no Rust slice points into memory Python may write while a frame
//! renders), every other dtype is windowed like a file. The GIL is released
//! while a frame renders. No `unsafe` code.

#![forbid(unsafe_code)]

use clap::Parser;
use numpy::{PyArray1, PyArrayMethods, PyUntypedArray, PyUntypedArrayMethods};
use pyo3::exceptions::{PyOSError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use volshade_core::render::{render as render_frame, Frame, RenderSettings};
use volshade_core::{GradientEstimator, GradientField, StaticVolume, Volume};
use volshade_formats::VoxelType;
use volshade_settings::flags::{one_line, FileArgs, RenderFlags};
use volshade_settings::input::{self, Input, Samples};

/// The flags a binding call takes: the input's (`--window`, `--orient`,
/// `--time`, the raw layout), `--threads` and every `render` flag. A flag
/// given twice takes the later value (a `Renderer`'s overrides).
#[derive(Parser, Debug, Clone)]
#[command(name = "volshade", no_binary_name = true, args_override_self = true)]
struct BindingFlags {
    #[command(flatten)]
    file: FileArgs,
    /// Threads, 1..=256.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=256))]
    threads: Option<u32>,
    #[command(flatten)]
    render: RenderFlags,
}

impl BindingFlags {
    fn parse(flags: &[String]) -> PyResult<Self> {
        let parsed = BindingFlags::try_parse_from(flags)
            .map_err(|e| PyValueError::new_err(one_line(&e.render().to_string())))?;
        volshade_settings::settings::check_flags(&parsed.render).map_err(error)?;
        Ok(parsed)
    }

    fn threads(&self) -> usize {
        self.threads
            .map(|t| t as usize)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
    }
}

/// An error as Python sees it: `OSError` when a file could not be read,
/// `ValueError` otherwise, with the CLI's one-line message.
fn error(e: anyhow::Error) -> PyErr {
    let message = format!("{e:#}");
    let io = e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>().is_some()
            || matches!(
                c.downcast_ref::<volshade_formats::FormatError>(),
                Some(volshade_formats::FormatError::Read { .. })
            )
    });
    let not_found = message.contains("no such file or directory");
    if io || not_found {
        PyOSError::new_err(message)
    } else {
        PyValueError::new_err(message)
    }
}

fn core_error(e: volshade_core::Error) -> PyErr {
    PyValueError::new_err(e.to_string())
}

/// numpy's name of each sample type the readers take.
const NUMPY_NAMES: [(VoxelType, &str); 8] = [
    (VoxelType::U8, "uint8"),
    (VoxelType::I8, "int8"),
    (VoxelType::U16, "uint16"),
    (VoxelType::I16, "int16"),
    (VoxelType::U32, "uint32"),
    (VoxelType::I32, "int32"),
    (VoxelType::F32, "float32"),
    (VoxelType::F64, "float64"),
];

fn voxel_type(name: &str) -> PyResult<VoxelType> {
    NUMPY_NAMES
        .iter()
        .find(|(_, n)| *n == name)
        .map(|(t, _)| *t)
        .ok_or_else(|| {
            PyValueError::new_err(format!(
                "volume: dtype {name} is not supported; valid: uint8, int8, uint16, int16, uint32, int32, float32, float64"
            ))
        })
}

fn numpy_name(t: VoxelType) -> &'static str {
    NUMPY_NAMES
        .iter()
        .find(|(k, _)| *k == t)
        .map(|(_, n)| *n)
        .expect("every sample type has a numpy name")
}

/// The little-endian bytes of a C-contiguous array of a supported dtype.
fn typed_bytes(array: &Bound<'_, PyUntypedArray>, t: VoxelType) -> PyResult<Vec<u8>> {
    fn bytes<'py, T: numpy::Element + Copy, const N: usize>(
        array: &Bound<'py, PyUntypedArray>,
        le: impl Fn(T) -> [u8; N],
    ) -> PyResult<Vec<u8>> {
        let typed = array.cast::<numpy::PyArrayDyn<T>>()?;
        let read = typed.readonly();
        let slice = read
            .as_slice()
            .map_err(|_| PyValueError::new_err("volume: the array must be C-contiguous"))?;
        Ok(slice.iter().flat_map(|&v| le(v)).collect())
    }
    match t {
        VoxelType::U8 => bytes::<u8, 1>(array, |v| [v]),
        VoxelType::I8 => bytes::<i8, 1>(array, i8::to_le_bytes),
        VoxelType::U16 => bytes::<u16, 2>(array, u16::to_le_bytes),
        VoxelType::I16 => bytes::<i16, 2>(array, i16::to_le_bytes),
        VoxelType::U32 => bytes::<u32, 4>(array, u32::to_le_bytes),
        VoxelType::I32 => bytes::<i32, 4>(array, i32::to_le_bytes),
        VoxelType::F32 => bytes::<f32, 4>(array, f32::to_le_bytes),
        VoxelType::F64 => bytes::<f64, 8>(array, f64::to_le_bytes),
    }
}

/// The input a call names: a path or generated-volume name, or an array
/// (C-contiguous, stream order) with its dims and spacing in x, y, z order.
fn load(
    py: Python<'_>,
    source: &Bound<'_, PyAny>,
    dims: Option<[usize; 3]>,
    spacing: Option<[f64; 3]>,
    flags: &BindingFlags,
) -> PyResult<Input> {
    let threads = flags.threads();
    if let Ok(spec) = source.extract::<String>() {
        let file = volshade_settings::settings::file_args_for(&flags.render.blend, &flags.file);
        return py
            .detach(move || input::load(Some(&spec), &file, threads))
            .map_err(error);
    }
    let array = source.cast::<PyUntypedArray>().map_err(|_| {
        PyValueError::new_err("volume: expected a numpy array, a path or a generated volume's name")
    })?;
    let (Some(dims), Some(spacing)) = (dims, spacing) else {
        return Err(PyValueError::new_err(
            "volume: an array needs its dims and spacing",
        ));
    };
    if !array.is_c_contiguous() {
        return Err(PyValueError::new_err(
            "volume: the array must be C-contiguous",
        ));
    }
    let t = voxel_type(&array.dtype().to_string())?;
    // The limits a file's declared size meets, before any byte is copied.
    volshade_settings::input::read_options(&flags.file)
        .limits
        .check(std::path::Path::new("the array"), &dims, t)
        .map_err(|e| PyValueError::new_err(format!("volume: {e}")))?;
    let automatic = matches!(flags.file.window, volshade_formats::Window::Auto);
    let samples = if t == VoxelType::U8 && automatic {
        volshade_core::volume::check_dimensions(dims).map_err(core_error)?;
        // Copied, with the GIL held: Python may write into the array (or
        // another view of its buffer) at any time, so no `&[u8]` may point
        // into it while the GIL is released for the frame.
        let typed = array.cast::<numpy::PyArrayDyn<u8>>()?;
        let read = typed.readonly();
        let bytes = read
            .as_slice()
            .map_err(|_| PyValueError::new_err("volume: the array must be C-contiguous"))?
            .to_vec();
        let volume = Volume::new(dims, spacing, bytes).map_err(core_error)?;
        Samples::Grey(volume)
    } else {
        Samples::Typed {
            voxel_type: t,
            data: typed_bytes(array, t)?,
        }
    };
    let (window, orient) = (flags.file.window, flags.file.orient);
    py.detach(move || input::from_memory("volume", dims, spacing, samples, window, orient))
        .map_err(error)
}

/// A frame as a numpy array: (H, W) grey or (H, W, 3) RGB, uint8.
fn image<'py>(py: Python<'py>, frame: Frame) -> PyResult<Bound<'py, PyAny>> {
    let (w, h) = (frame.image.width, frame.image.height);
    match frame.colour {
        Some(rgb) => {
            let flat: Vec<u8> = rgb.into_iter().flatten().collect();
            Ok(PyArray1::from_vec(py, flat).reshape([h, w, 3])?.into_any())
        }
        None => Ok(PyArray1::from_vec(py, frame.image.pixels)
            .reshape([h, w])?
            .into_any()),
    }
}

/// Render one frame: `flags` are `render`'s.
#[pyfunction]
#[pyo3(signature = (source, flags, dims=None, spacing=None))]
fn render<'py>(
    py: Python<'py>,
    source: &Bound<'py, PyAny>,
    flags: Vec<String>,
    dims: Option<[usize; 3]>,
    spacing: Option<[f64; 3]>,
) -> PyResult<Bound<'py, PyAny>> {
    let parsed = BindingFlags::parse(&flags)?;
    let input = load(py, source, dims, spacing, &parsed)?;
    let threads = parsed.threads();
    let frame = py
        .detach(|| -> anyhow::Result<Frame> {
            let settings = volshade_settings::settings::settings(&parsed.render, &input, threads)?;
            Ok(render_frame(&input.volume, &settings)?)
        })
        .map_err(error)?;
    image(py, frame)
}

/// A volume prepared once (static mode) for many views.
#[pyclass(module = "volshade._volshade", frozen)]
struct Renderer {
    input: Input,
    flags: Vec<String>,
    settings: RenderSettings,
    /// Static mode, as the core chooses it (`None`: frames stream).
    prepared: Option<StaticVolume>,
    /// The last frame's milliseconds inside the library (f64 bits), so a
    /// benchmark can tell the binding's own time from the frame's.
    last_ms: std::sync::atomic::AtomicU64,
}

#[pymethods]
impl Renderer {
    #[new]
    #[pyo3(signature = (source, flags, dims=None, spacing=None))]
    fn new(
        py: Python<'_>,
        source: &Bound<'_, PyAny>,
        flags: Vec<String>,
        dims: Option<[usize; 3]>,
        spacing: Option<[f64; 3]>,
    ) -> PyResult<Self> {
        let parsed = BindingFlags::parse(&flags)?;
        let input = load(py, source, dims, spacing, &parsed)?;
        let threads = parsed.threads();
        let (settings, prepared) = py
            .detach(
                || -> anyhow::Result<(RenderSettings, Option<StaticVolume>)> {
                    let s = volshade_settings::settings::settings(&parsed.render, &input, threads)?;
                    let prepared = StaticVolume::prepare(&input.volume, &s)?;
                    Ok((s, prepared))
                },
            )
            .map_err(error)?;
        Ok(Renderer {
            input,
            flags,
            settings,
            prepared,
            last_ms: std::sync::atomic::AtomicU64::new(0),
        })
    }

    /// One frame: the prepared flags, then `flags` (later ones win). With
    /// no flags, only `rotation` (degrees) and `threads`, the prepared
    /// settings are reused as they are, turned and on that many threads.
    #[pyo3(signature = (flags, rotation=None, threads=None))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        flags: Vec<String>,
        rotation: Option<[f64; 3]>,
        threads: Option<i64>,
    ) -> PyResult<Bound<'py, PyAny>> {
        let settings = if flags.is_empty() {
            let threads = match threads {
                None => self.settings.threads,
                Some(t @ 1..=256) => t as usize,
                Some(t) => {
                    return Err(PyValueError::new_err(format!(
                        "--threads: {t} is not in 1..=256"
                    )))
                }
            };
            RenderSettings {
                rotation_degrees: rotation.unwrap_or(self.settings.rotation_degrees),
                threads,
                ..self.settings
            }
        } else {
            let all: Vec<String> = self.flags.iter().chain(&flags).cloned().collect();
            let parsed = BindingFlags::parse(&all)?;
            let threads = parsed.threads();
            volshade_settings::settings::settings(&parsed.render, &self.input, threads)
                .map_err(error)?
        };
        let started = std::time::Instant::now();
        let frame = py
            .detach(|| match &self.prepared {
                Some(prepared) => prepared.render(&settings),
                None => render_frame(&self.input.volume, &settings),
            })
            .map_err(core_error)?;
        let ms = started.elapsed().as_secs_f64() * 1e3;
        self.last_ms
            .store(ms.to_bits(), std::sync::atomic::Ordering::Relaxed);
        image(py, frame)
    }

    /// Milliseconds the last frame took inside the library (GIL released).
    #[getter]
    fn last_frame_ms(&self) -> f64 {
        f64::from_bits(self.last_ms.load(std::sync::atomic::Ordering::Relaxed))
    }

    /// Whether frames are drawn from a prepared structure (static mode).
    #[getter]
    fn prepared(&self) -> &'static str {
        match self.prepared {
            Some(StaticVolume::Surface(_)) => "surface",
            Some(StaticVolume::Translucent(_)) => "translucent",
            None => "streaming",
        }
    }

    /// The volume's dims (x, y, z) and spacing.
    #[getter]
    fn dims(&self) -> [usize; 3] {
        self.input.volume.dims()
    }
}

/// The integer gradient of every voxel: (nz, ny, nx, 3) int16, (G_x, G_y,
/// G_z) along the volume's x, y, z.
#[pyfunction]
#[pyo3(signature = (source, estimator, flags, dims=None, spacing=None))]
fn gradient<'py>(
    py: Python<'py>,
    source: &Bound<'py, PyAny>,
    estimator: &str,
    flags: Vec<String>,
    dims: Option<[usize; 3]>,
    spacing: Option<[f64; 3]>,
) -> PyResult<Bound<'py, PyAny>> {
    let estimator = GradientEstimator::parse(estimator)
        .map_err(|e| PyValueError::new_err(format!("estimator: {e}")))?;
    let parsed = BindingFlags::parse(&flags)?;
    let input = load(py, source, dims, spacing, &parsed)?;
    let threads = parsed.threads();
    let field = py.detach(|| GradientField::compute(&input.volume, estimator, threads));
    let [nx, ny, nz] = field.dims;
    let [gx, gy, gz] = &field.components;
    let mut interleaved = Vec::with_capacity(3 * gx.len());
    for i in 0..gx.len() {
        interleaved.extend_from_slice(&[gx[i], gy[i], gz[i]]);
    }
    Ok(PyArray1::from_vec(py, interleaved)
        .reshape([nz, ny, nx, 3])?
        .into_any())
}

/// A file read as the CLI reads it: (samples as stored, z-y-x order, the
/// first time point or all of a 4-D file; spacing x, y, z; the 4×4 affine
/// from (i, j, k) indices to RAS millimetres; the window `auto` gives).
#[pyfunction]
#[pyo3(signature = (path, flags))]
fn read<'py>(py: Python<'py>, path: &str, flags: Vec<String>) -> PyResult<Bound<'py, PyDict>> {
    let parsed = BindingFlags::parse(&flags)?;
    let options = input::read_options(&parsed.file);
    let p = std::path::PathBuf::from(path);
    if !p.exists() {
        return Err(PyOSError::new_err(format!(
            "{path}: no such file or directory"
        )));
    }
    let scalar = py
        .detach(|| volshade_formats::open(&p, &options))
        .map_err(|e| error(e.into()))?;
    volshade_settings::input::check_assumption(&p, &scalar, &parsed.file).map_err(error)?;
    let frame = volshade_formats::patient_frame::PatientFrame::of_assuming(
        &scalar,
        parsed.file.assume_orientation,
    );
    // The file's own affine (LPS → RAS), sheared or not; the frame's
    // (orthogonal) for a file that states none.
    let mut affine = [[0.0f64; 4]; 4];
    for r in 0..3 {
        let flip = if r < 2 { -1.0 } else { 1.0 };
        for c in 0..3 {
            affine[r][c] = match scalar.oriented {
                true => flip * scalar.direction[r][c] * scalar.spacing[c],
                false => frame.axes[c][r] * frame.spacing[c],
            };
        }
        affine[r][3] = match scalar.oriented {
            true => flip * scalar.origin[r],
            false => frame.origin[r],
        };
    }
    affine[3][3] = 1.0;
    let window = volshade_formats::window::auto_window(&scalar, 0);
    let out = PyDict::new(py);
    out.set_item("dtype", numpy_name(scalar.voxel_type))?;
    out.set_item("dims", scalar.dims)?;
    out.set_item("time_points", scalar.time_points)?;
    out.set_item("spacing", scalar.spacing)?;
    out.set_item("affine", affine.to_vec())?;
    out.set_item("oriented", scalar.oriented)?;
    out.set_item(
        "assumed_orientation",
        frame.assumed_code().map(|c| c.name()),
    )?;
    out.set_item("auto_window", window)?;
    out.set_item("slope", scalar.rescale.slope)?;
    out.set_item("intercept", scalar.rescale.intercept)?;
    out.set_item("format", scalar.format.name())?;
    out.set_item("data", pyo3::types::PyBytes::new(py, &scalar.data))?;
    out.set_item(
        "colour",
        scalar
            .colour
            .as_deref()
            .map(|rgb| pyo3::types::PyBytes::new(py, rgb)),
    )?;
    out.set_item("notes", scalar.notes.clone())?;
    Ok(out)
}

/// Table 1: the paper's sphere experiment, one dict a row.
#[pyfunction]
#[pyo3(signature = (size=64, supersample=16, lut_bits=5, threads=None))]
fn experiment_sphere<'py>(
    py: Python<'py>,
    size: usize,
    supersample: u32,
    lut_bits: u32,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyList>> {
    use volshade_core::quantitative_analysis::{
        sphere_experiment, SphereExperiment, PAPER_TABLE_1,
    };
    let e = SphereExperiment {
        size,
        supersample,
        lut_bits,
        threads: threads.unwrap_or(1),
        ..SphereExperiment::default()
    };
    let result = py.detach(|| sphere_experiment(&e)).map_err(core_error)?;
    let rows = PyList::empty(py);
    for (row, paper) in result.rows.iter().zip(PAPER_TABLE_1) {
        let d = PyDict::new(py);
        d.set_item(
            "method",
            if row.estimator == GradientEstimator::Central {
                "gradient"
            } else {
                "cubic"
            },
        )?;
        d.set_item("estimator", row.estimator.name())?;
        d.set_item("lut_index_bits", row.lut_index_bits)?;
        d.set_item("mean", row.statistics.mean)?;
        d.set_item("variance", row.statistics.variance)?;
        d.set_item("mean_square", row.statistics.mean_square)?;
        d.set_item("pixels", row.statistics.pixels)?;
        d.set_item("paper", (paper.0, paper.1, paper.2))?;
        rows.append(d)?;
    }
    Ok(rows)
}

#[pymodule]
fn _volshade(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(render, m)?)?;
    m.add_function(wrap_pyfunction!(gradient, m)?)?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(experiment_sphere, m)?)?;
    m.add_class::<Renderer>()?;
    let limits = volshade_formats::Limits::default();
    m.add("MAX_VOXELS", limits.max_voxels)?;
    m.add("MAX_BYTES", limits.max_bytes)?;
    m.add(
        "ESTIMATORS",
        GradientEstimator::ALL.map(|e| e.name()).to_vec(),
    )?;
    Ok(())
}
