//! From stored values to the 8-bit grey values the pipeline shades, and to
//! the display orientation.
//!
//! # Windowing
//! A window LO:HI maps physical values (after the file's rescale) linearly
//! onto 0..=255: LO and below to 0, HI and above to 255, rounding to nearest.
//! Defaults, by stored type:
//! * u8 with no rescale: as is (the window 0:255);
//! * everything else: the 0.5th to the 99.5th percentile of the time point's
//!   finite values (taken over at most 2²¹ evenly strided samples, so it is
//!   deterministic and cheap).
//!
//! Named presets for CT in Hounsfield units: `bone` (300:1500), `skin`
//! (−200:200), `soft` (−160:240). The render threshold (default 128) then
//! selects the iso-value in the middle of the window: 900 HU, 0 HU and 40 HU.
//!
//! # Orientation
//! `patient_frame::PatientFrame::display` turns a file's direction matrix
//! into the rotation that makes rotation 0 an upright frontal view: the viewer in front of the
//! face, the patient's left on the image's right (as a person facing the
//! patient sees it), superior up; [`crate::patient_frame`] says how, and
//! how a file without an orientation is placed.

use crate::error::FormatError;
use crate::scalar_volume::{Rescale, ScalarVolume, VoxelType};
use std::path::Path;
use volshade_core::Volume;

/// How stored values become grey values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Window {
    /// The default for the type (see the module docs).
    Auto,
    /// Explicit physical values LO < HI.
    Range { low: f64, high: f64 },
}

/// Named windows: (name, low, high).
pub const PRESETS: [(&str, f64, f64); 3] = [
    ("bone", 300.0, 1500.0),
    ("skin", -200.0, 200.0),
    ("soft", -160.0, 240.0),
];

impl Window {
    /// Parse `LO:HI`, a preset name or `auto`.
    pub fn parse(text: &str) -> Result<Self, String> {
        if text == "auto" {
            return Ok(Window::Auto);
        }
        if let Some((_, low, high)) = PRESETS.iter().find(|(n, _, _)| *n == text) {
            return Ok(Window::Range {
                low: *low,
                high: *high,
            });
        }
        let names: Vec<&str> = PRESETS.iter().map(|p| p.0).collect();
        let err = || {
            format!(
                "expected LO:HI with LO < HI (finite, with a finite width HI-LO), auto, or one of {}",
                names.join(", ")
            )
        };
        let (l, h) = text.rsplit_once(':').ok_or_else(err)?;
        let (low, high) = (
            l.trim().parse::<f64>().map_err(|_| err())?,
            h.trim().parse::<f64>().map_err(|_| err())?,
        );
        let width = high - low;
        let usable = low.is_finite()
            && high.is_finite()
            && width > 0.0
            && width.is_finite()
            && (255.0 / width).is_finite();
        if !usable {
            return Err(err());
        }
        Ok(Window::Range { low, high })
    }
}

/// The window `Auto` resolves to for time point t: the 0.5th and 99.5th
/// percentiles of the physical values, for every sample type (an 8-bit
/// scan whose values end at 130 is stretched to the full grey range, as
/// any other).
pub fn auto_window(volume: &ScalarVolume, t: usize) -> [f64; 2] {
    auto_window_of(auto_window_samples(volume, t))
}

/// The values of time point t the automatic window samples: every
/// `auto_window_stride`-th of the whole volume's, by stream index. Of a
/// slab (`volume.part`), those of its own planes alone, so that the
/// samples of slabs that tile the volume, pooled, are the whole volume's.
pub fn auto_window_samples(volume: &ScalarVolume, t: usize) -> Vec<f64> {
    let Some(part) = &volume.part else {
        let stride = auto_window_stride(volume.voxels_per_time_point());
        return volume.physical_values(t).step_by(stride).collect();
    };
    let plane = part.dims[0] * part.dims[1];
    let stride = auto_window_stride(plane * part.dims[2]);
    // The own planes' stream indices that are multiples of the stride,
    // each decoded where it lies in the slab's samples.
    let [first, end] = [part.own.start, part.own.end].map(|z| z * plane);
    let held_start = part.held.start * plane;
    let Rescale { slope, intercept } = volume.rescale;
    let size = volume.voxel_type.bytes();
    (first.next_multiple_of(stride)..end)
        .step_by(stride)
        .map(|i| {
            let at = (i - held_start) * size;
            slope * volume.voxel_type.decode_le(&volume.data[at..at + size]) + intercept
        })
        .collect()
}

/// The window a CT preset assumes, for data whose automatic window says
/// Hounsfield units (below −500 and above 500), else the automatic window:
/// one rule for every front end, on the window every process computes
/// alike.
pub fn preset_or_auto(auto: [f64; 2], preset: Option<[f64; 2]>) -> [f64; 2] {
    match preset {
        Some(window) if auto[0] < -500.0 && auto[1] > 500.0 => window,
        _ => auto,
    }
}

/// The automatic window samples every `stride`-th value (by stream index)
/// of a time point of `voxels` values: about two million of them.
pub fn auto_window_stride(voxels: usize) -> usize {
    voxels.div_ceil(1 << 21).max(1)
}

/// The automatic window of the sampled values: their 0.5th and 99.5th
/// percentiles (non-finite values left out). The order of the values does
/// not matter, so processing elements that each sampled their own planes
/// at the whole volume's stride and pooled the samples get the one window.
pub fn auto_window_of(values: Vec<f64>) -> [f64; 2] {
    let mut values: Vec<f64> = values.into_iter().filter(|v| v.is_finite()).collect();
    if values.is_empty() {
        return [0.0, 1.0];
    }
    let mut pick = |q: f64| {
        let k = ((values.len() - 1) as f64 * q).round() as usize;
        *values.select_nth_unstable_by(k, f64::total_cmp).1
    };
    let (low, high) = (pick(0.005), pick(0.995));
    if high > low {
        [low, high]
    } else {
        [low, low + 1.0]
    }
}

/// Time point t of `volume` windowed to 8 bits, with the window used.
pub fn to_grey(
    path: &Path,
    volume: &ScalarVolume,
    t: usize,
    window: Window,
) -> Result<(Volume, [f64; 2]), FormatError> {
    if t >= volume.time_points {
        return Err(FormatError::header(
            path,
            "time points",
            format!(
                "--time {t} is out of range; the file has {} (0..={})",
                volume.time_points,
                volume.time_points - 1
            ),
        ));
    }
    let [low, high] = match window {
        Window::Auto => auto_window(volume, t),
        Window::Range { low, high } => [low, high],
    };
    let width = usable_width(path, low, high)?;
    let grey = grey_values(volume, t, low, width);
    let mut v = grey_volume(path, volume, grey)?;
    if let Some(rgb) = &volume.colour {
        // Each channel through the same window: a grey voxel's channels
        // are its grey value.
        let b = volume.voxel_type.bytes();
        let per_point = volume.dims.iter().product::<usize>() * 3 * b;
        let point = &rgb[t * per_point..(t + 1) * per_point];
        let channel = |k: usize| {
            let data: Vec<u8> = point
                .chunks_exact(3 * b)
                .flat_map(|px| px[k * b..(k + 1) * b].iter().copied())
                .collect();
            let one = ScalarVolume {
                data,
                time_points: 1,
                colour: None,
                notes: Vec::new(),
                sources: Vec::new(),
                ..volume.clone_header()
            };
            grey_values(&one, 0, low, width)
        };
        v = v
            .with_colour([channel(0), channel(1), channel(2)])
            .map_err(|e| FormatError::header(path, "dimensions", e.to_string()))?;
    }
    Ok((v, [low, high]))
}

/// The width of the window `low:high`, if it can map values to grey.
fn usable_width(path: &Path, low: f64, high: f64) -> Result<f64, FormatError> {
    let width = high - low;
    if !(width > 0.0 && width.is_finite() && (255.0 / width).is_finite()) {
        return Err(FormatError::header(
            path,
            "window",
            format!(
                "{low:e}:{high:e} has no usable width; give --window LO:HI with a finite HI-LO > 0"
            ),
        ));
    }
    Ok(width)
}

/// The grey values of `volume`'s samples as a volume of its grid (a
/// slab's planes keep their places in the whole grid).
fn grey_volume(path: &Path, volume: &ScalarVolume, grey: Vec<u8>) -> Result<Volume, FormatError> {
    match &volume.part {
        Some(p) => Volume::slab(p.dims, volume.spacing, p.held.clone(), grey),
        None => Volume::new(volume.dims, volume.spacing, grey),
    }
    .map_err(|e| FormatError::header(path, "dimensions", e.to_string()))
}

/// [`to_grey`] with the window `[low, high]` of a volume no longer needed
/// as stored: one time point of 8- or 16-bit grey samples is windowed in
/// its own buffer (no second copy of 8-bit voxels, none at all when the
/// window maps each value to itself), on up to `threads` threads. The same
/// bytes as `to_grey`.
pub fn into_grey(
    path: &Path,
    mut volume: ScalarVolume,
    [low, high]: [f64; 2],
    threads: usize,
) -> Result<Volume, FormatError> {
    use volshade_core::processing_elements::for_each;
    const CHUNK: usize = 1 << 20;
    let bytes = volume.voxel_type.bytes();
    if volume.time_points != 1 || volume.colour.is_some() || bytes > 2 {
        return Ok(to_grey(path, &volume, 0, Window::Range { low, high })?.0);
    }
    let width = usable_width(path, low, high)?;
    let table = grey_table(&volume, low, width);
    let mut data = std::mem::take(&mut volume.data);
    let n = volume.voxels_per_time_point();
    data.truncate(n * bytes);
    if bytes == 1 {
        if !table.iter().enumerate().all(|(i, &g)| g as usize == i) {
            let table: &[u8; 256] = table[..256].try_into().expect("a table of 256");
            for_each(threads, data.chunks_mut(CHUNK).collect(), |chunk| {
                for b in chunk {
                    *b = table[*b as usize];
                }
            });
        }
        grey_volume(path, &volume, data)
    } else {
        let table: &[u8; 1 << 16] = table[..].try_into().expect("a table of 65536");
        let mut grey = crate::source::buffer(n);
        let jobs: Vec<_> = grey.chunks_mut(CHUNK).zip(data.chunks(2 * CHUNK)).collect();
        for_each(threads, jobs, |(out, samples)| {
            for (g, b) in out.iter_mut().zip(samples.chunks_exact(2)) {
                *g = table[u16::from_le_bytes([b[0], b[1]]) as usize];
            }
        });
        crate::source::recycle(data);
        grey_volume(path, &volume, grey)
    }
}

/// The grey value of every stored value of an 8- or 16-bit volume, by the
/// arithmetic of [`grey_values`].
fn grey_table(volume: &ScalarVolume, low: f64, width: f64) -> Vec<u8> {
    let Rescale { slope, intercept } = volume.rescale;
    let vt = volume.voxel_type;
    let grey = |stored: &[u8]| grey_of(slope * vt.decode_le(stored) + intercept, low, width);
    match vt.bytes() {
        1 => (0..=255u8).map(|b| grey(&[b])).collect(),
        _ => (0..=u16::MAX).map(|w| grey(&w.to_le_bytes())).collect(),
    }
}

/// A physical value's grey value in the window from `low`, `width` wide.
fn grey_of(v: f64, low: f64, width: f64) -> u8 {
    if v.is_nan() {
        0
    } else {
        ((v - low) * 255.0 / width).round().clamp(0.0, 255.0) as u8
    }
}

/// The grey value of each sample of time point t, the window from `low`
/// `width` wide. 8- and 16-bit samples go through a table of every stored
/// value's grey value, made by the same arithmetic (so the same bytes),
/// instead of converting each voxel through f64.
fn grey_values(volume: &ScalarVolume, t: usize, low: f64, width: f64) -> Vec<u8> {
    let bytes = volume.time_point_bytes(t);
    match volume.voxel_type.bytes() {
        1 if bytes.len() > 256 => {
            let table = grey_table(volume, low, width);
            bytes.iter().map(|&b| table[b as usize]).collect()
        }
        2 if bytes.len() > 2 << 16 => {
            let table = grey_table(volume, low, width);
            bytes
                .chunks_exact(2)
                .map(|b| table[u16::from_le_bytes([b[0], b[1]]) as usize])
                .collect()
        }
        _ => volume
            .physical_values(t)
            .map(|v| grey_of(v, low, width))
            .collect(),
    }
}

/// A copy whose rescale is baked into the samples (f32, or f64 for f64
/// data), for formats that store no slope and intercept. Identity rescale:
/// an unchanged copy.
pub fn bake_rescale(volume: &ScalarVolume) -> std::borrow::Cow<'_, ScalarVolume> {
    if volume.rescale.is_identity() {
        return std::borrow::Cow::Borrowed(volume);
    }
    let wide = volume.voxel_type == VoxelType::F64;
    let mut data = Vec::with_capacity(
        volume.data.len()
            * if wide {
                1
            } else {
                4 / volume.voxel_type.bytes().min(4)
            },
    );
    for t in 0..volume.time_points {
        for v in volume.physical_values(t) {
            if wide {
                data.extend_from_slice(&v.to_le_bytes());
            } else {
                data.extend_from_slice(&(v as f32).to_le_bytes());
            }
        }
    }
    std::borrow::Cow::Owned(ScalarVolume {
        voxel_type: if wide { VoxelType::F64 } else { VoxelType::F32 },
        data,
        rescale: Rescale::IDENTITY,
        ..volume.clone()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scalar_volume::{Format, IDENTITY_DIRECTION};

    fn volume(voxel_type: VoxelType, values: &[f64]) -> ScalarVolume {
        let data = values
            .iter()
            .flat_map(|&v| match voxel_type {
                VoxelType::I16 => (v as i16).to_le_bytes().to_vec(),
                VoxelType::U8 => vec![v as u8],
                _ => (v as f32).to_le_bytes().to_vec(),
            })
            .collect();
        ScalarVolume {
            notes: Vec::new(),
            dims: [values.len(), 1, 1],
            time_points: 1,
            spacing: [1.0; 3],
            voxel_type,
            data,
            rescale: Rescale::IDENTITY,
            direction: IDENTITY_DIRECTION,
            origin: [0.0; 3],
            oriented: false,
            format: Format::Raw,
            sources: Vec::new(),
            nifti: None,
            colour: None,
            part: None,
        }
    }

    #[test]
    fn windows_map_linearly_and_clamp() {
        let v = volume(VoxelType::I16, &[-1000.0, -200.0, 0.0, 200.0, 3000.0]);
        let (g, w) = to_grey(Path::new("x"), &v, 0, Window::parse("skin").unwrap()).unwrap();
        assert_eq!(w, [-200.0, 200.0]);
        assert_eq!(g.voxels(), &[0, 0, 128, 255, 255]);
        let u = volume(VoxelType::U8, &[0.0, 7.0, 255.0]);
        assert_eq!(
            to_grey(Path::new("x"), &u, 0, Window::Auto)
                .unwrap()
                .0
                .voxels(),
            &[0, 7, 255]
        );
        assert!(to_grey(Path::new("x"), &u, 1, Window::Auto).is_err());
    }

    #[test]
    fn the_tables_of_8_and_16_bit_samples_give_each_voxels_own_grey_value() {
        // Enough voxels for the table paths, every stored value of the
        // 8-bit types and a spread of the 16-bit ones, under a rescale.
        let mut rng = 0x9E37_79B9_7F4A_7C15u64;
        for vt in [VoxelType::U8, VoxelType::I8, VoxelType::U16, VoxelType::I16] {
            let n = 200_000;
            let data: Vec<u8> = (0..n * vt.bytes())
                .map(|_| {
                    rng ^= rng << 13;
                    rng ^= rng >> 7;
                    rng ^= rng << 17;
                    rng as u8
                })
                .collect();
            let mut v = volume(VoxelType::U8, &[0.0]);
            (v.dims, v.voxel_type, v.data) = ([500, n / 500, 1], vt, data);
            v.rescale = Rescale {
                slope: 0.73,
                intercept: -41.5,
            };
            for (low, high) in [(-300.0, 900.0), (0.0, 255.0), (10.25, 11.0)] {
                let window = Window::Range { low, high };
                let (g, _) = to_grey(Path::new("x"), &v, 0, window).unwrap();
                let width = high - low;
                let want: Vec<u8> = v
                    .physical_values(0)
                    .map(|p| ((p - low) * 255.0 / width).round().clamp(0.0, 255.0) as u8)
                    .collect();
                assert!(g.voxels() == &want[..], "{vt:?} {low}:{high}");
            }
        }
    }

    #[test]
    fn window_parsing() {
        assert_eq!(
            Window::parse("-100:300"),
            Ok(Window::Range {
                low: -100.0,
                high: 300.0
            })
        );
        assert_eq!(Window::parse("auto"), Ok(Window::Auto));
        for bad in ["5:5", "9:1", "x", "1:nan", "1"] {
            assert!(Window::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn auto_window_takes_percentiles_for_every_type() {
        let values: Vec<f64> = (0..1000).map(|i| i as f64).collect();
        let v = volume(VoxelType::I16, &values);
        let [low, high] = auto_window(&v, 0);
        assert_eq!((low, high), (5.0, 994.0));
        // An 8-bit scan whose values end at 130 is stretched, not shown dim.
        let values: Vec<f64> = (0..1000).map(|i| (i % 131) as f64).collect();
        let [low, high] = auto_window(&volume(VoxelType::U8, &values), 0);
        assert!(
            low <= 1.0 && (128.0..=130.0).contains(&high),
            "{low}:{high}"
        );
    }

    #[test]
    fn frontal_orientation_puts_superior_up_and_left_right() {
        // An axial RAS-stored NIfTI head: i → R... in LPS the columns are
        // i → −L (right), j → −P (anterior), k → S.
        let mut v = volume(VoxelType::U8, &[0.0]);
        v.oriented = true;
        v.direction = [[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
        let m = crate::patient_frame::PatientFrame::of(&v).display();
        // Index axis k (superior) goes to view −y (up).
        assert_eq!([m[0][2], m[1][2], m[2][2]], [0.0, -1.0, 0.0]);
        // Index axis i (toward the patient's right) goes to view −x (left).
        assert_eq!([m[0][0], m[1][0], m[2][0]], [-1.0, 0.0, 0.0]);
        // Index axis j (anterior) comes toward the viewer: −depth.
        assert_eq!([m[0][1], m[1][1], m[2][1]], [0.0, 0.0, -1.0]);
    }

    #[test]
    fn into_grey_gives_to_greys_bytes() {
        // Enough samples for the tables (and several chunks of threads).
        let n: usize = 3 << 20;
        let values: Vec<f64> = (0..n)
            .map(|i| ((i * 7919) % 4001) as f64 - 1000.0)
            .collect();
        let small: Vec<f64> = values[..300].to_vec();
        for (voxel_type, values) in [
            (VoxelType::I16, &values),
            (VoxelType::U8, &values),
            (VoxelType::F32, &small),
            (VoxelType::I16, &small),
        ] {
            for window in [[0.0, 255.0], [-200.0, 1500.0], [37.5, 90.0]] {
                for rescale in [
                    Rescale::IDENTITY,
                    Rescale {
                        slope: -0.5,
                        intercept: 20.0,
                    },
                ] {
                    let mut v = volume(voxel_type, values);
                    v.rescale = rescale;
                    v.dims = [100, values.len() / 100, 1];
                    let range = Window::Range {
                        low: window[0],
                        high: window[1],
                    };
                    let (expected, _) = to_grey(Path::new("v"), &v, 0, range).unwrap();
                    for threads in [1, 3] {
                        let got = into_grey(Path::new("v"), v.clone(), window, threads).unwrap();
                        assert_eq!(got, expected, "{voxel_type:?} {window:?} {rescale:?}");
                    }
                }
            }
        }
        let e = into_grey(
            Path::new("v.nii"),
            volume(VoxelType::U8, &small),
            [5.0, 5.0],
            1,
        )
        .unwrap_err();
        assert!(e.to_string().contains("no usable width"), "{e}");
    }
}
