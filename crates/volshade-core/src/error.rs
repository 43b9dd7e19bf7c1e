//! The one error type of the core library.
//!
//! Every variant names the quantity that was wrong and the range it must lie
//! in, so that a command line can print it as a one-line message.

use std::fmt;

/// Everything the core library can refuse. Constructors and the render check
/// pass return these; the per-voxel loops never do.
#[derive(Clone, Debug, PartialEq)]
pub enum Error {
    /// A volume dimension was zero or larger than [`crate::volume::MAX_DIMENSION`].
    Dimension {
        axis: char,
        value: usize,
        max: usize,
    },
    /// The voxel count exceeds [`crate::volume::MAX_VOXELS`].
    TooManyVoxels { count: u128, max: u64 },
    /// The voxel buffer does not hold dims.x × dims.y × dims.z bytes.
    DataLength { expected: usize, actual: usize },
    /// A slab's planes are empty or reach past the grid's `nz` planes.
    Planes {
        planes: std::ops::Range<usize>,
        nz: usize,
    },
    /// A voxel spacing was not finite and positive.
    Spacing { axis: char, value: f64 },
    /// A named setting lies outside its valid range.
    OutOfRange {
        name: &'static str,
        value: String,
        range: &'static str,
    },
    /// A framing box (stored voxel indices, inclusive) that misses every
    /// voxel of a volume of `dims`.
    FramingOutside {
        low: [f64; 3],
        high: [f64; 3],
        dims: [usize; 3],
    },
    /// A generated-volume specification such as `sphere:radius=20` was malformed.
    ShapeSpec { spec: String, reason: String },
    /// A setting's text (a transfer function, a colour map, a cut, axis
    /// lights) was malformed; the caller names the flag.
    Spec { spec: String, reason: String },
    /// A name that is not one of the valid ones.
    UnknownName {
        what: &'static str,
        value: String,
        valid: &'static str,
    },
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Dimension { axis, value, max } => write!(
                f,
                "volume dimension {axis} is {value}; each dimension must be 1..={max}"
            ),
            Error::TooManyVoxels { count, max } => {
                write!(f, "volume has {count} voxels; at most {max}")
            }
            Error::DataLength { expected, actual } => write!(
                f,
                "voxel buffer holds {actual} bytes; the dimensions need {expected}"
            ),
            Error::Planes { planes, nz } => write!(
                f,
                "slab planes {}..{} are not a non-empty part of the volume's 0..{nz}",
                planes.start, planes.end
            ),
            Error::Spacing { axis, value } => write!(
                f,
                "voxel spacing {axis} is {value:e} mm; valid range 1e-6..=1e6 mm"
            ),
            Error::OutOfRange { name, value, range } => {
                write!(f, "{name} is {}; valid range {range}", shown(value))
            }
            Error::FramingOutside { low, high, dims } => {
                let v = |p: &[f64; 3]| p.map(number).join(",");
                write!(
                    f,
                    "framing box {}..{} holds no voxel of the volume; its indices run 0..={},0..={},0..={}",
                    v(low),
                    v(high),
                    dims[0] - 1,
                    dims[1] - 1,
                    dims[2] - 1
                )
            }
            Error::ShapeSpec { spec, reason } => write!(f, "'{}': {reason}", shown(spec)),
            Error::Spec { spec, reason } => write!(f, "'{}': {reason}", shown(spec)),
            Error::UnknownName { what, value, valid } => {
                write!(f, "{what} '{}' is not known; valid: {valid}", shown(value))
            }
        }
    }
}

impl std::error::Error for Error {}

/// A user's text as a message quotes it: at most 80 characters, so a long
/// argument is not echoed whole.
pub(crate) fn shown(text: &str) -> String {
    const MAX: usize = 80;
    match text.char_indices().nth(MAX) {
        None => text.to_string(),
        Some((at, _)) => format!("{}…", &text[..at]),
    }
}

/// A number as a message prints it: in scientific notation when its
/// decimal form would be long (`1e300`, not 301 digits).
pub fn number(x: f64) -> String {
    let a = x.abs();
    if x.is_finite() && a != 0.0 && !(1e-4..1e9).contains(&a) {
        format!("{x:e}")
    } else {
        format!("{x}")
    }
}

/// Shorthand for an [`Error::OutOfRange`].
pub(crate) fn out_of_range(
    name: &'static str,
    value: impl fmt::Display,
    range: &'static str,
) -> Error {
    Error::OutOfRange {
        name,
        value: value.to_string(),
        range,
    }
}
