//! OME-Zarr pyramids and plain Zarr arrays (v2 and v3: chunked, blosc,
//! zstd or gzip, sharded), read through the `zarrs` crate.
//!
//! ```text
//! DIR (.zgroup/.zattrs or zarr.json) ─▶ NGFF multiscales: axes, datasets (levels), scale and translation
//!   level k ─▶ the array's z planes the read asks for (a slab: only the chunks holding them) ─▶ ScalarVolume
//! DIR (.zarray or zarr.json of an array) ─▶ one level, spacing 1 mm
//! ```
//!
//! The NGFF axis order is (t, c, z, y, x): the last three axes are space,
//! x fastest, which is volshade's stream order. Space units become
//! millimetres; the first time point (or `--time`) and the first channel
//! are read. Without the `zarr` feature every entry point refuses in one
//! line.

use crate::error::FormatError;
use crate::scalar_volume::{Limits, ScalarVolume};
use crate::slab::SlabChoice;
use std::path::Path;

/// One level of a pyramid.
#[derive(Clone, Debug, PartialEq)]
pub struct Level {
    /// The array's path inside the Zarr folder.
    pub path: String,
    /// Voxels along x, y, z.
    pub dims: [usize; 3],
    /// Millimetres per voxel along x, y, z.
    pub spacing: [f64; 3],
    /// Where voxel (0, 0, 0) lies, in mm (the translation).
    pub origin: [f64; 3],
    /// Time points (1 without a time axis).
    pub time_points: usize,
}

/// A Zarr folder's levels, finest first.
#[derive(Clone, Debug, PartialEq)]
pub struct Pyramid {
    pub levels: Vec<Level>,
    /// Whether NGFF multiscales metadata described it (else one array).
    pub multiscales: bool,
    /// The arrays' time axis, if any.
    pub time_axis: Option<usize>,
}

/// Whether `path` is a Zarr folder (a group or an array, v2 or v3).
pub fn is_zarr(path: &Path) -> bool {
    path.is_dir()
        && ["zarr.json", ".zgroup", ".zarray", ".zattrs"]
            .iter()
            .any(|f| path.join(f).is_file())
}

/// Which level a frame reads: the coarsest whose voxels are no larger than
/// an output pixel of `pixel_mm` (every axis), else the finest.
pub fn level_for(pyramid: &Pyramid, pixel_mm: f64) -> usize {
    (0..pyramid.levels.len())
        .rev()
        .find(|&k| {
            pyramid.levels[k]
                .spacing
                .iter()
                .all(|&s| s <= pixel_mm * (1.0 + 1e-9))
        })
        .unwrap_or(0)
}

fn refused(path: &Path, reason: impl Into<String>) -> FormatError {
    FormatError::Refused {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

#[cfg(not(feature = "zarr"))]
mod reader {
    use super::*;

    const NOT_BUILT: &str =
        "is a Zarr folder; this build reads no Zarr (build volshade with the zarr feature, the default of the volshade program)";

    pub fn pyramid(path: &Path) -> Result<Pyramid, FormatError> {
        Err(refused(path, NOT_BUILT))
    }

    pub fn read(
        path: &Path,
        _level: Option<usize>,
        _limits: &Limits,
        _slab: Option<&SlabChoice>,
    ) -> Result<ScalarVolume, FormatError> {
        Err(refused(path, NOT_BUILT))
    }
}

#[cfg(feature = "zarr")]
mod reader {
    use super::*;
    use crate::scalar_volume::{Format, Part, Rescale, VoxelType, IDENTITY_DIRECTION};
    use serde_json::Value;
    use std::sync::Arc;
    use zarrs::array::data_type::{
        Float32DataType, Float64DataType, Int16DataType, Int32DataType, Int8DataType,
        UInt16DataType, UInt32DataType, UInt8DataType,
    };
    use zarrs::array::{Array, ArraySubset};
    use zarrs::filesystem::FilesystemStore;
    use zarrs::group::Group;
    use zarrs::storage::ReadableStorageTraits;

    type Store = Arc<dyn ReadableStorageTraits>;

    fn store(path: &Path) -> Result<Store, FormatError> {
        let s = FilesystemStore::new(path)
            .map_err(|e| refused(path, format!("cannot be opened as a Zarr store: {e}")))?;
        Ok(Arc::new(s))
    }

    /// Millimetres per unit of an NGFF space axis.
    fn millimetres(path: &Path, unit: Option<&str>) -> Result<f64, FormatError> {
        Ok(match unit {
            None | Some("millimeter") => 1.0,
            Some("micrometer") => 1e-3,
            Some("nanometer") => 1e-6,
            Some("angstrom") => 1e-7,
            Some("centimeter") => 10.0,
            Some("meter") => 1e3,
            Some(other) => {
                return Err(FormatError::header(
                    path,
                    "axes",
                    format!("space unit '{other}' is not one of angstrom, nanometer, micrometer, millimeter, centimeter, meter"),
                ))
            }
        })
    }

    /// The scale and translation of a `coordinateTransformations` list, of `n` axes.
    fn transforms(
        path: &Path,
        list: Option<&Value>,
        n: usize,
    ) -> Result<(Vec<f64>, Vec<f64>), FormatError> {
        let (mut scale, mut translation) = (vec![1.0; n], vec![0.0; n]);
        let bad =
            |what: &str| FormatError::header(path, "coordinateTransformations", what.to_string());
        for t in list.and_then(Value::as_array).into_iter().flatten() {
            let numbers = |key: &str| -> Result<Vec<f64>, FormatError> {
                let v: Option<Vec<f64>> = t
                    .get(key)
                    .and_then(Value::as_array)
                    .map(|a| a.iter().filter_map(Value::as_f64).collect());
                match v {
                    Some(v) if v.len() == n && v.iter().all(|x| x.is_finite()) => Ok(v),
                    _ => Err(bad(&format!(
                        "a {key} needs {n} finite numbers, one per axis"
                    ))),
                }
            };
            match t.get("type").and_then(Value::as_str) {
                Some("scale") => {
                    for (s, v) in scale.iter_mut().zip(numbers("scale")?) {
                        *s *= v;
                    }
                }
                Some("translation") => {
                    for (s, v) in translation.iter_mut().zip(numbers("translation")?) {
                        *s += v;
                    }
                }
                Some("identity") => {}
                _ => return Err(bad("each is of type scale, translation or identity")),
            }
        }
        Ok((scale, translation))
    }

    fn open_array(
        path: &Path,
        store: &Store,
        array_path: &str,
    ) -> Result<Array<dyn ReadableStorageTraits>, FormatError> {
        Array::open(store.clone(), array_path)
            .map_err(|e| refused(path, format!("array {array_path}: {e}")))
    }

    /// (dims x, y, z; time points) of an array of NGFF axis order.
    fn grid(
        path: &Path,
        shape: &[u64],
        time_axis: Option<usize>,
    ) -> Result<([usize; 3], usize), FormatError> {
        if shape.len() < 3 {
            return Err(FormatError::header(
                path,
                "shape",
                format!(
                    "{} dimensions; a volume needs three (z, y, x last)",
                    shape.len()
                ),
            ));
        }
        let n = shape.len();
        let dims = [shape[n - 1], shape[n - 2], shape[n - 3]].map(|d| d as usize);
        let time_points = time_axis.map_or(1, |t| shape[t] as usize);
        Ok((dims, time_points.max(1)))
    }

    pub fn pyramid(path: &Path) -> Result<Pyramid, FormatError> {
        let store = store(path)?;
        if let Ok(array) = Array::open(store.clone(), "/") {
            let (dims, time_points) = grid(path, array.shape(), None)?;
            return Ok(Pyramid {
                levels: vec![Level {
                    path: "/".into(),
                    dims,
                    spacing: [1.0; 3],
                    origin: [0.0; 3],
                    time_points,
                }],
                multiscales: false,
                time_axis: None,
            });
        }
        let group = Group::open(store.clone(), "/")
            .map_err(|e| refused(path, format!("is neither a Zarr array nor a group: {e}")))?;
        let attributes = group.attributes();
        let multiscales = attributes
            .get("ome")
            .and_then(|o| o.get("multiscales"))
            .or_else(|| attributes.get("multiscales"))
            .and_then(Value::as_array)
            .and_then(|m| m.first())
            .ok_or_else(|| FormatError::header(path, "multiscales", "no NGFF multiscales in the group's attributes (an OME-Zarr image, or a Zarr array)"))?;
        let axes: Vec<(String, String, Option<String>)> = multiscales
            .get("axes")
            .and_then(Value::as_array)
            .map(|axes| {
                axes.iter()
                    .map(|a| match a {
                        Value::String(name) => (name.clone(), String::new(), None),
                        _ => (
                            a.get("name")
                                .and_then(Value::as_str)
                                .unwrap_or("")
                                .to_string(),
                            a.get("type")
                                .and_then(Value::as_str)
                                .unwrap_or("")
                                .to_string(),
                            a.get("unit").and_then(Value::as_str).map(str::to_string),
                        ),
                    })
                    .collect()
            })
            .unwrap_or_else(|| {
                ["z", "y", "x"]
                    .map(|n| (n.to_string(), "space".into(), None))
                    .to_vec()
            });
        let n = axes.len();
        let is_space = |a: &(String, String, Option<String>)| {
            a.1 == "space" || (a.1.is_empty() && ["x", "y", "z"].contains(&a.0.as_str()))
        };
        if n < 3 || !axes[n - 3..].iter().all(is_space) || axes[..n - 3].iter().any(is_space) {
            return Err(FormatError::header(
                path,
                "axes",
                "a volume needs three space axes, last (z, y, x)",
            ));
        }
        let time_axis = axes
            .iter()
            .position(|a| a.1 == "time" || (a.1.is_empty() && a.0 == "t"));
        let mut unit = [1.0; 3];
        for (c, k) in [n - 1, n - 2, n - 3].into_iter().enumerate() {
            unit[c] = millimetres(path, axes[k].2.as_deref())?;
        }
        let (global_scale, global_translation) =
            transforms(path, multiscales.get("coordinateTransformations"), n)?;
        let datasets = multiscales
            .get("datasets")
            .and_then(Value::as_array)
            .filter(|d| !d.is_empty())
            .ok_or_else(|| FormatError::header(path, "multiscales", "no datasets (levels)"))?;
        let mut levels = Vec::with_capacity(datasets.len());
        for dataset in datasets {
            let level_path = dataset
                .get("path")
                .and_then(Value::as_str)
                .filter(|p| !p.is_empty() && !p.split('/').any(|c| c == ".." || c == "."))
                .ok_or_else(|| {
                    FormatError::header(path, "datasets", "each needs a path inside the folder")
                })?;
            let (scale, translation) =
                transforms(path, dataset.get("coordinateTransformations"), n)?;
            let array = open_array(path, &store, &format!("/{level_path}"))?;
            if array.shape().len() != n {
                return Err(FormatError::header(
                    path,
                    "datasets",
                    format!(
                        "level {level_path} has {} dimensions, the axes {n}",
                        array.shape().len()
                    ),
                ));
            }
            let (dims, time_points) = grid(path, array.shape(), time_axis)?;
            let axis = |k: usize, c: usize| {
                (
                    scale[k] * global_scale[k] * unit[c],
                    (translation[k] * global_scale[k] + global_translation[k]) * unit[c],
                )
            };
            let [x, y, z] = [(n - 1, 0), (n - 2, 1), (n - 3, 2)].map(|(k, c)| axis(k, c));
            levels.push(Level {
                path: level_path.to_string(),
                dims,
                spacing: [x.0, y.0, z.0],
                origin: [x.1, y.1, z.1],
                time_points,
            });
        }
        Ok(Pyramid {
            levels,
            multiscales: true,
            time_axis,
        })
    }

    pub fn read(
        path: &Path,
        level: Option<usize>,
        limits: &Limits,
        slab: Option<&SlabChoice>,
    ) -> Result<ScalarVolume, FormatError> {
        let pyramid = pyramid(path)?;
        let k = level.unwrap_or(0);
        let Some(chosen) = pyramid.levels.get(k) else {
            return Err(refused(
                path,
                format!(
                    "--level {k}: the pyramid has levels 0..={}",
                    pyramid.levels.len() - 1
                ),
            ));
        };
        let store = store(path)?;
        let array_path = if pyramid.multiscales {
            format!("/{}", chosen.path)
        } else {
            "/".into()
        };
        let array = open_array(path, &store, &array_path)?;
        let data_type = array.data_type();
        let voxel_type = if data_type.is::<UInt8DataType>() {
            VoxelType::U8
        } else if data_type.is::<Int8DataType>() {
            VoxelType::I8
        } else if data_type.is::<UInt16DataType>() {
            VoxelType::U16
        } else if data_type.is::<Int16DataType>() {
            VoxelType::I16
        } else if data_type.is::<UInt32DataType>() {
            VoxelType::U32
        } else if data_type.is::<Int32DataType>() {
            VoxelType::I32
        } else if data_type.is::<Float32DataType>() {
            VoxelType::F32
        } else if data_type.is::<Float64DataType>() {
            VoxelType::F64
        } else {
            return Err(FormatError::header(path, "data_type", format!("{data_type:?} is not one of uint8, int8, uint16, int16, uint32, int32, float32, float64")));
        };
        // A chunk (a shard, sharded) is decoded whole: its size is checked
        // before any is read, as the volume's is.
        let origin_chunk = vec![0u64; array.shape().len()];
        let chunk_voxels = array
            .chunk_shape(&origin_chunk)
            .map_err(|e| refused(path, format!("level {k}: {e}")))?
            .iter()
            .try_fold(1u64, |a, d| a.checked_mul(d.get()));
        if chunk_voxels
            .is_none_or(|v| v.saturating_mul(voxel_type.bytes() as u64) > limits.max_bytes)
        {
            return Err(FormatError::header(
                path,
                "chunks",
                format!(
                    "level {k}'s chunks are over the limit of {} bytes (--max-input-bytes)",
                    limits.max_bytes
                ),
            ));
        }
        let [nx, ny, nz] = chosen.dims;
        let time = slab.map_or(0, |s| s.time);
        let time_points = if slab.is_some() {
            1
        } else {
            chosen.time_points
        };
        if time >= chosen.time_points {
            return Err(FormatError::header(
                path,
                "time points",
                format!(
                    "--time {time} is out of range; the file has {} (0..={})",
                    chosen.time_points,
                    chosen.time_points - 1
                ),
            ));
        }
        let (part, planes) = match slab {
            None => (None, 0..nz),
            Some(choice) => {
                let (own, held) = if choice.first_plane_only {
                    (0..1, 0..1)
                } else {
                    if choice.elements == 0
                        || choice.elements > nz
                        || choice.rank >= choice.elements
                    {
                        return Err(FormatError::header(path, "dimensions", format!("{nz} planes cannot be split among {} processing elements (at most one per plane)", choice.elements)));
                    }
                    volshade_core::processing_elements::element_planes(
                        nz,
                        choice.elements,
                        choice.rank,
                        choice.ghosts,
                    )
                };
                (
                    Some(Part {
                        dims: chosen.dims,
                        held: held.clone(),
                        own,
                    }),
                    held,
                )
            }
        };
        limits.check(path, &[nx, ny, planes.len(), time_points], voxel_type)?;
        let shape = array.shape().to_vec();
        let n = shape.len();
        let mut data = Vec::new();
        for t in if slab.is_some() {
            time..time + 1
        } else {
            0..time_points
        } {
            let ranges: Vec<std::ops::Range<u64>> = (0..n)
                .map(|d| match d {
                    _ if d == n - 3 => planes.start as u64..planes.end as u64,
                    _ if d + 2 >= n => 0..shape[d],
                    _ if Some(d) == pyramid.time_axis => t as u64..t as u64 + 1,
                    _ => 0..1,
                })
                .collect();
            let subset = ArraySubset::new_with_ranges(&ranges);
            let chunk = |e: zarrs::array::ArrayError| {
                refused(
                    path,
                    format!(
                        "level {k} ({}): a chunk cannot be read or decoded: {e}",
                        chosen.path
                    ),
                )
            };
            macro_rules! typed {
                ($t:ty) => {{
                    let values: Vec<$t> = array.retrieve_array_subset(&subset).map_err(chunk)?;
                    data.reserve(values.len() * std::mem::size_of::<$t>());
                    for v in values {
                        data.extend_from_slice(&v.to_le_bytes());
                    }
                }};
            }
            match voxel_type {
                VoxelType::U8 => {
                    let values: Vec<u8> = array.retrieve_array_subset(&subset).map_err(chunk)?;
                    data.extend_from_slice(&values);
                }
                VoxelType::I8 => typed!(i8),
                VoxelType::U16 => typed!(u16),
                VoxelType::I16 => typed!(i16),
                VoxelType::U32 => typed!(u32),
                VoxelType::I32 => typed!(i32),
                VoxelType::F32 => typed!(f32),
                VoxelType::F64 => typed!(f64),
            }
        }
        let volume = ScalarVolume {
            notes: Vec::new(),
            dims: [nx, ny, planes.len()],
            time_points,
            spacing: chosen.spacing,
            voxel_type,
            data,
            rescale: Rescale::IDENTITY,
            direction: IDENTITY_DIRECTION,
            origin: chosen.origin,
            oriented: false,
            format: Format::Zarr,
            sources: Vec::new(),
            nifti: None,
            colour: None,
            part,
        };
        Ok(volume)
    }
}

pub use reader::{pyramid, read};
