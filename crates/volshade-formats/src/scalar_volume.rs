//! The volume as a file holds it: typed scalars, geometry, time points.
//!
//! Readers produce a [`ScalarVolume`]; [`crate::window`] turns one time point
//! of it into the 8-bit `volshade_core::Volume` the pipeline shades; writers
//! store it back. Samples are kept in their stored type, as little-endian
//! bytes, so a conversion round trip preserves every bit.
//!
//! Geometry uses the DICOM/ITK patient frame LPS (+x toward the patient's
//! Left, +y Posterior, +z Superior): `direction` holds, as columns, the unit
//! LPS vectors of the index axes i, j, k; `origin` is the LPS position of
//! voxel (0, 0, 0) in mm. NIfTI and NRRD files in RAS are converted on read
//! and back on write.

use crate::error::FormatError;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// A stored sample type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum VoxelType {
    U8,
    I8,
    U16,
    I16,
    U32,
    I32,
    F32,
    F64,
}

impl VoxelType {
    pub const ALL: [VoxelType; 8] = [
        VoxelType::U8,
        VoxelType::I8,
        VoxelType::U16,
        VoxelType::I16,
        VoxelType::U32,
        VoxelType::I32,
        VoxelType::F32,
        VoxelType::F64,
    ];

    /// Bytes per sample.
    pub fn bytes(self) -> usize {
        match self {
            VoxelType::U8 | VoxelType::I8 => 1,
            VoxelType::U16 | VoxelType::I16 => 2,
            VoxelType::U32 | VoxelType::I32 | VoxelType::F32 => 4,
            VoxelType::F64 => 8,
        }
    }

    /// Short name: u8, i16, f32, …
    pub fn name(self) -> &'static str {
        match self {
            VoxelType::U8 => "u8",
            VoxelType::I8 => "i8",
            VoxelType::U16 => "u16",
            VoxelType::I16 => "i16",
            VoxelType::U32 => "u32",
            VoxelType::I32 => "i32",
            VoxelType::F32 => "f32",
            VoxelType::F64 => "f64",
        }
    }

    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Whether it is a floating-point type.
    pub fn is_float(self) -> bool {
        matches!(self, VoxelType::F32 | VoxelType::F64)
    }

    /// Sample value from its little-endian bytes. Precondition: `b.len() == bytes()`.
    #[inline]
    pub fn decode_le(self, b: &[u8]) -> f64 {
        match self {
            VoxelType::U8 => b[0] as f64,
            VoxelType::I8 => b[0] as i8 as f64,
            VoxelType::U16 => u16::from_le_bytes([b[0], b[1]]) as f64,
            VoxelType::I16 => i16::from_le_bytes([b[0], b[1]]) as f64,
            VoxelType::U32 => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            VoxelType::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            VoxelType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
            VoxelType::F64 => f64::from_le_bytes(b[..8].try_into().expect("eight bytes")),
        }
    }
}

/// Stored-to-physical value mapping: `physical = slope · stored + intercept`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rescale {
    pub slope: f64,
    pub intercept: f64,
}

impl Rescale {
    pub const IDENTITY: Rescale = Rescale {
        slope: 1.0,
        intercept: 0.0,
    };

    pub fn is_identity(&self) -> bool {
        *self == Self::IDENTITY
    }
}

/// Which reader produced a volume.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Nifti,
    Nrrd,
    MetaImage,
    Dicom,
    Raw,
    VolPackDen,
    /// A Zarr array or OME-Zarr pyramid (a folder).
    Zarr,
    /// Made by volshade's voxeliser, not read from a file.
    Generated,
}

impl Format {
    pub fn name(self) -> &'static str {
        match self {
            Format::Nifti => "nifti",
            Format::Nrrd => "nrrd",
            Format::MetaImage => "metaimage",
            Format::Dicom => "dicom",
            Format::Raw => "raw",
            Format::VolPackDen => "volpack-den",
            Format::Zarr => "zarr",
            Format::Generated => "generated",
        }
    }
}

/// A volume as stored: 3-D, with `time_points` volumes one after another.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalarVolume {
    pub dims: [usize; 3],
    pub time_points: usize,
    /// mm per voxel along i, j, k.
    pub spacing: [f64; 3],
    pub voxel_type: VoxelType,
    /// Samples, little-endian, i fastest, then j, k, t.
    pub data: Vec<u8>,
    pub rescale: Rescale,
    /// Columns: LPS unit vectors of the index axes.
    pub direction: [[f64; 3]; 3],
    /// LPS position of voxel (0, 0, 0), mm.
    pub origin: [f64; 3],
    /// Whether the file stated an orientation (else `direction` is identity).
    pub oriented: bool,
    pub format: Format,
    /// The files it was read from (header, detached data file, DICOM
    /// slices), which no output may replace; empty if generated.
    pub sources: Vec<PathBuf>,
    /// A NIfTI or Analyze source's header version and codes, which a NIfTI
    /// writer keeps. `None` for other formats.
    pub nifti: Option<NiftiSource>,
    /// A colour file's RGB, interleaved per voxel in `voxel_type` (all time
    /// points), when `data` holds its luminance (ITU-R BT.601).
    pub colour: Option<Vec<u8>>,
    /// Set when only a slab of the planes was read
    /// ([`ReadOptions::slab`](crate::ReadOptions)): which, of what.
    pub part: Option<Part>,
    /// What the reader assumed where the file is silent, one line each (e.g.
    /// 1 mm pixels where a DICOM file states no PixelSpacing); the front
    /// ends print them as notes.
    pub notes: Vec<String>,
}

/// Which header of the NIfTI family a file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NiftiVersion {
    Analyze,
    One,
    Two,
}

impl NiftiVersion {
    /// Bytes of the header.
    pub fn header_bytes(self) -> usize {
        match self {
            NiftiVersion::Analyze | NiftiVersion::One => 348,
            NiftiVersion::Two => 540,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            NiftiVersion::Analyze => "Analyze 7.5",
            NiftiVersion::One => "NIfTI-1",
            NiftiVersion::Two => "NIfTI-2",
        }
    }
}

/// What a NIfTI-family header said that a NIfTI writer keeps: its version
/// and (qform_code, sform_code), what its coordinates meant (1 scanner, 2
/// aligned, 3 Talairach, 4 MNI-152).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NiftiSource {
    pub version: NiftiVersion,
    pub qform_code: i16,
    pub sform_code: i16,
}

/// The identity direction matrix.
pub const IDENTITY_DIRECTION: [[f64; 3]; 3] = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];

/// Where a header puts the samples in the patient frame (LPS): the index
/// axes' unit directions, the first sample's position, and whether the
/// header stated them at all.
pub(crate) struct Placement {
    pub direction: [[f64; 3]; 3],
    pub origin: [f64; 3],
    pub oriented: bool,
}

impl Placement {
    /// A header that states no orientation.
    pub const UNSTATED: Placement = Placement {
        direction: IDENTITY_DIRECTION,
        origin: [0.0; 3],
        oriented: false,
    };
}

/// Caps a reader checks before it allocates: a hostile header cannot ask
/// for more than this.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limits {
    /// Most voxels in one file (all time points).
    pub max_voxels: u64,
    /// Most bytes of samples in one file.
    pub max_bytes: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            // The bytes bound a file first: a voxel is at least one.
            max_voxels: volshade_core::volume::MAX_VOXELS,
            max_bytes: 8 << 30,
        }
    }
}

impl Limits {
    /// Check declared dimensions and type; returns the byte count of the samples.
    pub fn check(
        &self,
        path: &Path,
        dims: &[usize],
        voxel_type: VoxelType,
    ) -> Result<usize, FormatError> {
        for (axis, &d) in dims.iter().enumerate() {
            if d == 0 {
                return Err(FormatError::header(
                    path,
                    "dimensions",
                    format!("dimension {axis} is 0; each must be at least 1"),
                ));
            }
            if d > volshade_core::volume::MAX_DIMENSION && axis < 3 {
                return Err(FormatError::header(
                    path,
                    "dimensions",
                    format!(
                        "dimension {axis} is {d}; at most {}",
                        volshade_core::volume::MAX_DIMENSION
                    ),
                ));
            }
        }
        let voxels = dims
            .iter()
            .try_fold(1u64, |acc, &d| acc.checked_mul(d as u64));
        let voxels = match voxels {
            Some(v) if v <= self.max_voxels => v,
            _ => {
                return Err(FormatError::header(
                    path,
                    "dimensions",
                    format!(
                        "{} is more than the limit of {} voxels",
                        crate::error::dims_text(dims),
                        self.max_voxels
                    ),
                ))
            }
        };
        let bytes = voxels * voxel_type.bytes() as u64;
        if bytes > self.max_bytes {
            return Err(FormatError::header(
                path,
                "dimensions",
                format!(
                    "{bytes} bytes of samples is more than the limit of {}",
                    self.max_bytes
                ),
            ));
        }
        Ok(bytes as usize)
    }
}

impl ScalarVolume {
    /// The volume's header alone (no samples, no colour), to build another
    /// on: `ScalarVolume { data, ..v.clone_header() }`.
    pub fn clone_header(&self) -> ScalarVolume {
        ScalarVolume {
            data: Vec::new(),
            colour: None,
            notes: self.notes.clone(),
            sources: self.sources.clone(),
            part: self.part.clone(),
            ..*self
        }
    }

    /// Voxels in one time point.
    pub fn voxels_per_time_point(&self) -> usize {
        self.dims[0] * self.dims[1] * self.dims[2]
    }

    /// The stored bytes of time point t. Precondition: t < time_points.
    pub fn time_point_bytes(&self, t: usize) -> &[u8] {
        let n = self.voxels_per_time_point() * self.voxel_type.bytes();
        &self.data[t * n..(t + 1) * n]
    }

    /// Physical values (after rescale) of time point t, in stream order.
    pub fn physical_values(&self, t: usize) -> impl Iterator<Item = f64> + '_ {
        let size = self.voxel_type.bytes();
        let Rescale { slope, intercept } = self.rescale;
        let vt = self.voxel_type;
        self.time_point_bytes(t)
            .chunks_exact(size)
            .map(move |b| slope * vt.decode_le(b) + intercept)
    }

    /// The minimum and maximum physical value over all time points
    /// (non-finite values skipped); `None` if there are none.
    pub fn value_range(&self) -> Option<[f64; 2]> {
        let mut range: Option<[f64; 2]> = None;
        for t in 0..self.time_points {
            for v in self.physical_values(t).filter(|v| v.is_finite()) {
                range = Some(match range {
                    None => [v, v],
                    Some([lo, hi]) => [lo.min(v), hi.max(v)],
                });
            }
        }
        range
    }

    /// The three-letter code of the anatomical direction each index axis
    /// increases toward (for example "LPS" or "RAS"); "???" if unoriented.
    pub fn orientation_code(&self) -> String {
        if !self.oriented {
            return "???".into();
        }
        (0..3)
            .map(|axis| {
                let column = [
                    self.direction[0][axis],
                    self.direction[1][axis],
                    self.direction[2][axis],
                ];
                let (k, v) = column
                    .iter()
                    .enumerate()
                    .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
                    .expect("three entries");
                match (k, *v > 0.0) {
                    (0, true) => 'L',
                    (0, false) => 'R',
                    (1, true) => 'P',
                    (1, false) => 'A',
                    (2, true) => 'S',
                    _ => 'I',
                }
            })
            .collect()
    }
}

/// Convert between RAS and LPS (negate the first two world axes).
pub fn flip_ras_lps(direction: &mut [[f64; 3]; 3], origin: &mut [f64; 3]) {
    for row in direction.iter_mut().take(2) {
        for v in row.iter_mut() {
            *v = -*v;
        }
    }
    origin[0] = -origin[0];
    origin[1] = -origin[1];
}

/// Normalise the columns of a matrix whose columns are spacing-scaled
/// directions; returns (unit directions, column lengths). A zero or
/// non-finite column is an error naming `field`.
pub fn split_direction(
    path: &Path,
    field: &'static str,
    scaled: [[f64; 3]; 3],
) -> Result<([[f64; 3]; 3], [f64; 3]), FormatError> {
    let mut direction = [[0.0; 3]; 3];
    let mut lengths = [0.0; 3];
    for axis in 0..3 {
        let l = (0..3).map(|r| scaled[r][axis].powi(2)).sum::<f64>().sqrt();
        if !(l.is_finite() && l > 0.0) {
            return Err(FormatError::header(
                path,
                field,
                format!("axis {axis} has no direction"),
            ));
        }
        lengths[axis] = l;
        for r in 0..3 {
            direction[r][axis] = scaled[r][axis] / l;
        }
    }
    Ok((direction, lengths))
}

/// Check a spacing triple read from a file: each finite and within
/// [`volshade_core::volume::SPACING_RANGE`] (mm).
pub fn check_spacing(
    path: &Path,
    field: &'static str,
    spacing: [f64; 3],
) -> Result<[f64; 3], FormatError> {
    let range = volshade_core::volume::SPACING_RANGE;
    for (axis, s) in spacing.iter().enumerate() {
        if !range.contains(s) {
            return Err(FormatError::header(
                path,
                field,
                format!(
                    "spacing {axis} is {s:e} mm; valid range {:e}..={:e} mm",
                    range.start(),
                    range.end()
                ),
            ));
        }
    }
    Ok(spacing)
}

impl ScalarVolume {
    /// The geometry check every reader's volume passes before it is used:
    /// spacings in range, axis directions finite unit vectors that span
    /// space (|det| ≥ 1e-3, so no two are parallel), origin finite.
    pub fn check_geometry(&self, path: &Path) -> Result<(), FormatError> {
        check_spacing(path, "spacing", self.spacing)?;
        let d = &self.direction;
        for axis in 0..3 {
            let column = [d[0][axis], d[1][axis], d[2][axis]];
            let length = column.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !(length.is_finite() && (length - 1.0).abs() < 1e-3) {
                return Err(FormatError::header(
                    path,
                    "orientation",
                    format!("axis {axis} has no direction (length {length})"),
                ));
            }
        }
        let det = d[0][0] * (d[1][1] * d[2][2] - d[1][2] * d[2][1])
            - d[0][1] * (d[1][0] * d[2][2] - d[1][2] * d[2][0])
            + d[0][2] * (d[1][0] * d[2][1] - d[1][1] * d[2][0]);
        if det.abs() < 1e-3 {
            return Err(FormatError::header(
                path,
                "orientation",
                format!("the axis directions are degenerate (determinant {det:.3e}): two axes point the same way"),
            ));
        }
        if self.origin.iter().any(|o| !o.is_finite()) {
            return Err(FormatError::header(
                path,
                "origin",
                format!(
                    "{} is not finite",
                    self.origin.map(|x| x.to_string()).join(", ")
                ),
            ));
        }
        Ok(())
    }
}
/// What a slab read (`crate::slab`) holds: planes `held` (its own, `own`, and the ghosts)
/// of a volume of `dims` voxels. The `ScalarVolume` read is those planes
/// alone (its `dims[2]` is `held.len()`, one time point: the chosen one), with
/// the whole volume's spacing, direction and origin (voxel (0, 0, 0) of
/// the whole).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Part {
    pub dims: [usize; 3],
    pub held: Range<usize>,
    pub own: Range<usize>,
}
