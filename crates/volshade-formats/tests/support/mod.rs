//! Test helpers: scratch folders, sample volumes, and a tiny DICOM writer.
#![allow(dead_code)]

use std::path::PathBuf;
use volshade_formats::scalar_volume::IDENTITY_DIRECTION;
use volshade_formats::{Format, Rescale, ScalarVolume, VoxelType};

pub fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("volshade-formats-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub use volshade_core::test_support::SplitMix64 as Rng;

/// A volume of the given type with varied (finite) samples, oriented by a
/// non-trivial rotation.
pub fn sample_volume(
    voxel_type: VoxelType,
    dims: [usize; 3],
    time_points: usize,
    seed: u64,
) -> ScalarVolume {
    let mut rng = Rng(seed);
    let n = dims.iter().product::<usize>() * time_points;
    let mut data = Vec::with_capacity(n * voxel_type.bytes());
    for _ in 0..n {
        let r = rng.next_u64();
        match voxel_type {
            VoxelType::F32 => {
                data.extend_from_slice(&((r % 100_000) as f32 / 7.0 - 5000.0).to_le_bytes())
            }
            VoxelType::F64 => {
                data.extend_from_slice(&((r % 1_000_000) as f64 / 13.0 - 30000.0).to_le_bytes())
            }
            _ => data.extend_from_slice(&r.to_le_bytes()[..voxel_type.bytes()]),
        }
    }
    // A rotation about z by 30°, then a flip of k: an oblique, left-handed frame.
    let (s, c) = (30f64.to_radians().sin(), 30f64.to_radians().cos());
    ScalarVolume {
        notes: Vec::new(),
        dims,
        time_points,
        spacing: [0.75, 1.25, 2.5],
        voxel_type,
        data,
        rescale: Rescale::IDENTITY,
        direction: [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, -1.0]],
        origin: [-12.5, 30.25, 7.0],
        oriented: true,
        format: Format::Raw,
        sources: Vec::new(),
        nifti: None,
        colour: None,
        part: None,
    }
}

pub fn unoriented(mut v: ScalarVolume) -> ScalarVolume {
    v.direction = IDENTITY_DIRECTION;
    v.origin = [0.0; 3];
    v.oriented = false;
    v
}

/// One slice of a synthetic DICOM series.
pub struct DicomSlice {
    pub rows: u16,
    pub columns: u16,
    pub position: Option<[f64; 3]>,
    pub instance: Option<i32>,
    pub pixels: Vec<i16>,
    pub transfer_syntax: &'static str,
    pub slope: f64,
    pub intercept: f64,
    pub series_uid: &'static str,
    pub orientation: [f64; 6],
    /// Zero bytes of a private OB element just before the pixel data.
    pub private_padding: usize,
    /// PixelSpacing (row, column), if stated.
    pub pixel_spacing: Option<[f64; 2]>,
}

impl Default for DicomSlice {
    fn default() -> Self {
        DicomSlice {
            rows: 3,
            columns: 4,
            position: None,
            instance: None,
            pixels: (0..12).collect(),
            transfer_syntax: "1.2.840.10008.1.2.1",
            slope: 1.0,
            intercept: 0.0,
            series_uid: "1.2.3.4",
            orientation: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            private_padding: 0,
            pixel_spacing: Some([0.5, 0.25]),
        }
    }
}

/// The deflated explicit VR little endian transfer syntax.
pub const DEFLATED: &str = "1.2.840.10008.1.2.1.99";

fn element(out: &mut Vec<u8>, group: u16, elem: u16, vr: &[u8; 2], value: &[u8]) {
    let mut v = value.to_vec();
    if v.len() % 2 == 1 {
        v.push(if vr == b"UI" || vr == b"OB" { 0 } else { b' ' });
    }
    out.extend_from_slice(&group.to_le_bytes());
    out.extend_from_slice(&elem.to_le_bytes());
    out.extend_from_slice(vr);
    if matches!(vr, b"OB" | b"OW" | b"SQ" | b"UN" | b"UT") {
        out.extend_from_slice(&[0, 0]);
        out.extend_from_slice(&(v.len() as u32).to_le_bytes());
    } else {
        out.extend_from_slice(&(v.len() as u16).to_le_bytes());
    }
    out.extend_from_slice(&v);
}

/// An explicit-VR-little-endian DICOM file (meta group always explicit LE).
pub fn dicom_bytes(s: &DicomSlice) -> Vec<u8> {
    let mut meta = Vec::new();
    element(&mut meta, 0x0002, 0x0001, b"OB", &[0, 1]);
    element(
        &mut meta,
        0x0002,
        0x0002,
        b"UI",
        b"1.2.840.10008.5.1.4.1.1.4",
    );
    element(
        &mut meta,
        0x0002,
        0x0003,
        b"UI",
        b"1.2.826.0.1.3680043.2.1125.1",
    );
    element(
        &mut meta,
        0x0002,
        0x0010,
        b"UI",
        s.transfer_syntax.as_bytes(),
    );
    element(
        &mut meta,
        0x0002,
        0x0012,
        b"UI",
        b"1.2.826.0.1.3680043.2.1125.2",
    );
    let mut head = vec![0u8; 128];
    head.extend_from_slice(b"DICM");
    let mut out = head;
    element(
        &mut out,
        0x0002,
        0x0000,
        b"UL",
        &(meta.len() as u32).to_le_bytes(),
    );
    out.extend_from_slice(&meta);
    let meta_end = out.len();
    let ds = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x}"))
            .collect::<Vec<_>>()
            .join("\\")
            .into_bytes()
    };
    element(
        &mut out,
        0x0008,
        0x0016,
        b"UI",
        b"1.2.840.10008.5.1.4.1.1.4",
    );
    element(&mut out, 0x0008, 0x0060, b"CS", b"MR");
    element(&mut out, 0x0018, 0x0050, b"DS", b"3");
    element(&mut out, 0x0020, 0x000E, b"UI", s.series_uid.as_bytes());
    if let Some(i) = s.instance {
        element(&mut out, 0x0020, 0x0013, b"IS", i.to_string().as_bytes());
    }
    if let Some(p) = s.position {
        element(&mut out, 0x0020, 0x0032, b"DS", &ds(&p));
    }
    element(&mut out, 0x0020, 0x0037, b"DS", &ds(&s.orientation));
    element(&mut out, 0x0028, 0x0002, b"US", &1u16.to_le_bytes());
    element(&mut out, 0x0028, 0x0004, b"CS", b"MONOCHROME2");
    element(&mut out, 0x0028, 0x0010, b"US", &s.rows.to_le_bytes());
    element(&mut out, 0x0028, 0x0011, b"US", &s.columns.to_le_bytes());
    if let Some(spacing) = s.pixel_spacing {
        element(&mut out, 0x0028, 0x0030, b"DS", &ds(&spacing));
    }
    element(&mut out, 0x0028, 0x0100, b"US", &16u16.to_le_bytes());
    element(&mut out, 0x0028, 0x0101, b"US", &16u16.to_le_bytes());
    element(&mut out, 0x0028, 0x0102, b"US", &15u16.to_le_bytes());
    element(&mut out, 0x0028, 0x0103, b"US", &1u16.to_le_bytes());
    element(&mut out, 0x0028, 0x1052, b"DS", &ds(&[s.intercept]));
    element(&mut out, 0x0028, 0x1053, b"DS", &ds(&[s.slope]));
    if s.private_padding > 0 {
        element(&mut out, 0x0029, 0x0010, b"LO", b"VOLSHADE TEST");
        element(
            &mut out,
            0x0029,
            0x1000,
            b"OB",
            &vec![0u8; s.private_padding],
        );
    }
    let pixels: Vec<u8> = s.pixels.iter().flat_map(|p| p.to_le_bytes()).collect();
    element(&mut out, 0x7FE0, 0x0010, b"OW", &pixels);
    if s.transfer_syntax == DEFLATED {
        use std::io::Write;
        let mut e = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::best());
        e.write_all(&out[meta_end..]).unwrap();
        let deflated = e.finish().unwrap();
        out.truncate(meta_end);
        out.extend_from_slice(&deflated);
    }
    out
}
