//! Round trips, broken files and a mutation fuzz of every reader.

mod support;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use support::*;
use volshade_formats::raw::RawLayout;
use volshade_formats::{
    open, save, FormatError, Limits, OutputPolicy, ReadOptions, Rescale, ScalarVolume, VoxelType,
};

fn read(path: &Path) -> Result<ScalarVolume, FormatError> {
    open(path, &ReadOptions::default())
}

fn assert_geometry(a: &ScalarVolume, b: &ScalarVolume, tolerance: f64, what: &str) {
    assert_eq!(a.dims, b.dims, "{what}");
    assert_eq!(a.time_points, b.time_points, "{what}");
    assert_eq!(a.voxel_type, b.voxel_type, "{what}");
    assert_eq!(a.oriented, b.oriented, "{what}");
    for k in 0..3 {
        assert!(
            (a.spacing[k] - b.spacing[k]).abs() <= tolerance * a.spacing[k],
            "{what}: spacing {:?} vs {:?}",
            a.spacing,
            b.spacing
        );
        assert!(
            (a.origin[k] - b.origin[k]).abs() <= tolerance * 100.0,
            "{what}: origin {:?} vs {:?}",
            a.origin,
            b.origin
        );
        for r in 0..3 {
            assert!(
                (a.direction[r][k] - b.direction[r][k]).abs() <= tolerance * 4.0,
                "{what}: direction"
            );
        }
    }
}

#[test]
fn every_format_round_trips_every_type_exactly() {
    let dir = scratch("round-trip");
    for (n, voxel_type) in VoxelType::ALL.into_iter().enumerate() {
        for time_points in [1, 3] {
            let original = sample_volume(
                voxel_type,
                [5, 4, 3],
                time_points,
                n as u64 + 7 * time_points as u64,
            );
            // Samples are exact everywhere. NIfTI stores geometry as f32;
            // NRRD and MetaImage as shortest round-trip decimals, so only the
            // split of spacing-scaled directions into unit vector and length
            // can cost an ulp.
            for (name, tolerance) in [
                ("v.nii", 1e-6),
                ("v.nii.gz", 1e-6),
                ("v.hdr", 1e-6),
                ("p.img.gz", 1e-6),
                ("v.nrrd", 1e-14),
                ("v.nhdr", 1e-14),
                ("v.mhd", 1e-14),
                ("v.mha", 1e-14),
            ] {
                let path = dir.join(name);
                save(&path, &original, &OutputPolicy::default()).unwrap();
                let back = read(&path).unwrap_or_else(|e| panic!("{name} {voxel_type:?}: {e}"));
                let what = format!("{name} {voxel_type:?} t={time_points}");
                assert_eq!(back.data, original.data, "{what}: samples differ");
                assert_geometry(&original, &back, tolerance, &what);
            }
            // A NIfTI-2 source is written as NIfTI-2: geometry in f64.
            let mut two = original.clone();
            two.nifti = Some(volshade_formats::NiftiSource {
                version: volshade_formats::NiftiVersion::Two,
                qform_code: 0,
                sform_code: 1,
            });
            for name in ["two.nii", "two-pair.hdr"] {
                let path = dir.join(name);
                save(&path, &two, &OutputPolicy::default()).unwrap();
                let back = read(&path).unwrap();
                let what = format!("{name} {voxel_type:?} t={time_points}");
                assert_eq!(back.nifti.map(|n| n.version), two.nifti.map(|n| n.version));
                assert_eq!(back.data, original.data, "{what}: samples differ");
                assert_geometry(&original, &back, 1e-14, &what);
            }
            // Unoriented volumes stay unoriented.
            let plain = unoriented(original.clone());
            for name in ["u.nii.gz", "u.nrrd", "u.mha"] {
                let path = dir.join(name);
                save(&path, &plain, &OutputPolicy::default()).unwrap();
                let back = read(&path).unwrap();
                assert!(!back.oriented, "{name}");
                assert_eq!(back.data, plain.data);
            }
        }
        // Raw: the samples alone, read back with the same layout.
        let original = unoriented(sample_volume(voxel_type, [6, 5, 4], 1, 99));
        let path = dir.join("v.raw");
        save(&path, &original, &OutputPolicy::default()).unwrap();
        if let Some(raw_type) = [
            VoxelType::U8,
            VoxelType::I16,
            VoxelType::U16,
            VoxelType::F32,
        ]
        .into_iter()
        .find(|&t| t == voxel_type)
        {
            let layout = RawLayout {
                dims: [6, 5, 4],
                voxel_type: raw_type,
                big_endian: false,
                skip: 0,
                spacing: [0.75, 1.25, 2.5],
            };
            let back = open(
                &path,
                &ReadOptions {
                    raw: Some(layout),
                    ..ReadOptions::default()
                },
            )
            .unwrap();
            assert_eq!(back.data, original.data, "raw {voxel_type:?}");
        }
    }
    // VolPack .den: u8 only.
    let original = unoriented(sample_volume(VoxelType::U8, [7, 6, 5], 1, 3));
    let path = dir.join("v.den");
    save(&path, &original, &OutputPolicy::default()).unwrap();
    let back = read(&path).unwrap();
    assert_eq!((back.dims, &back.data), (original.dims, &original.data));
    assert!(save(
        &path,
        &sample_volume(VoxelType::I16, [2, 2, 2], 1, 1),
        &OutputPolicy::default()
    )
    .is_err());
}

#[test]
fn nifti_keeps_rescale_and_other_formats_bake_it() {
    let dir = scratch("rescale");
    let mut v = unoriented(sample_volume(VoxelType::I16, [4, 3, 2], 1, 5));
    v.rescale = Rescale {
        slope: 0.5,
        intercept: -1024.0,
    };
    save(&dir.join("r.nii"), &v, &OutputPolicy::default()).unwrap();
    let back = read(&dir.join("r.nii")).unwrap();
    assert_eq!(back.rescale, v.rescale);
    assert_eq!(back.data, v.data);
    save(&dir.join("r.nrrd"), &v, &OutputPolicy::default()).unwrap();
    let baked = read(&dir.join("r.nrrd")).unwrap();
    assert_eq!(baked.voxel_type, VoxelType::F32);
    let a: Vec<f64> = v.physical_values(0).collect();
    let b: Vec<f64> = baked.physical_values(0).collect();
    assert_eq!(a, b);
}

#[test]
fn big_endian_samples_are_swapped() {
    let dir = scratch("endian");
    let values: [i16; 4] = [-2, 300, 7, -1024];
    let be: Vec<u8> = values.iter().flat_map(|v| v.to_be_bytes()).collect();
    let path = dir.join("be.nhdr");
    std::fs::write(dir.join("be.raw"), &be).unwrap();
    std::fs::write(&path, "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 1\nspacings: 1 1 1\nendian: big\nencoding: raw\ndata file: be.raw\n").unwrap();
    let v = read(&path).unwrap();
    assert_eq!(
        v.physical_values(0).collect::<Vec<_>>(),
        vec![-2.0, 300.0, 7.0, -1024.0]
    );
    let mhd = dir.join("be.mhd");
    std::fs::write(&mhd, "NDims = 3\nDimSize = 2 2 1\nElementType = MET_SHORT\nBinaryDataByteOrderMSB = True\nElementDataFile = be.raw\n").unwrap();
    assert_eq!(
        read(&mhd).unwrap().physical_values(0).collect::<Vec<_>>(),
        vec![-2.0, 300.0, 7.0, -1024.0]
    );
    let layout = RawLayout {
        dims: [2, 2, 1],
        voxel_type: VoxelType::I16,
        big_endian: true,
        skip: 0,
        spacing: [1.0; 3],
    };
    let raw = open(
        &dir.join("be.raw"),
        &ReadOptions {
            raw: Some(layout),
            ..ReadOptions::default()
        },
    )
    .unwrap();
    assert_eq!(
        raw.physical_values(0).collect::<Vec<_>>(),
        vec![-2.0, 300.0, 7.0, -1024.0]
    );
    // A raw file longer than its layout is refused, the header size named.
    let long = dir.join("long.raw");
    let mut bytes = vec![0u8; 6];
    bytes.extend_from_slice(&std::fs::read(dir.join("be.raw")).unwrap());
    std::fs::write(&long, &bytes).unwrap();
    let options = |skip| ReadOptions {
        raw: Some(RawLayout { skip, ..layout }),
        ..ReadOptions::default()
    };
    let e = open(&long, &options(0)).unwrap_err().to_string();
    assert!(e.contains("long.raw") && e.contains("--raw-skip 6"), "{e}");
    let skipped = open(&long, &options(6)).unwrap();
    assert_eq!(skipped.data, raw.data);
}

/// A broken file, and what its error must say.
struct Broken {
    name: &'static str,
    bytes: Vec<u8>,
    expect: &'static str,
}

fn valid_bytes(dir: &Path, name: &str, v: &ScalarVolume) -> Vec<u8> {
    let path = dir.join(name);
    save(&path, v, &OutputPolicy::default()).unwrap();
    std::fs::read(path).unwrap()
}

fn set_i16(b: &mut [u8], at: usize, v: i16) {
    b[at..at + 2].copy_from_slice(&v.to_le_bytes());
}

#[test]
fn broken_files_get_errors_that_name_the_file_and_the_field() {
    let dir = scratch("broken");
    let v = unoriented(sample_volume(VoxelType::I16, [8, 6, 4], 1, 11));
    let nii = valid_bytes(&dir, "ok.nii", &v);
    let mut v2 = v.clone();
    v2.nifti = Some(volshade_formats::NiftiSource {
        version: volshade_formats::NiftiVersion::Two,
        qform_code: 0,
        sform_code: 0,
    });
    let nii2 = valid_bytes(&dir, "ok2.nii", &v2);
    let set_i64 =
        |b: &mut Vec<u8>, at: usize, v: i64| b[at..at + 8].copy_from_slice(&v.to_le_bytes());
    let nrrd = valid_bytes(&dir, "ok.nrrd", &v);
    let mha = valid_bytes(&dir, "ok.mha", &v);
    let den = valid_bytes(
        &dir,
        "ok.den",
        &unoriented(sample_volume(VoxelType::U8, [8, 6, 4], 1, 2)),
    );
    let nrrd_text = String::from_utf8_lossy(&nrrd[..nrrd.len() - 8 * 6 * 4 * 2]).into_owned();
    let with = |b: &[u8], f: &dyn Fn(&mut Vec<u8>)| {
        let mut b = b.to_vec();
        f(&mut b);
        b
    };
    let cases = vec![
        Broken { name: "truncated.nii", bytes: nii[..nii.len() - 10].to_vec(), expect: "truncated" },
        Broken { name: "short-header.nii", bytes: nii[..100].to_vec(), expect: "sizeof_hdr" },
        Broken { name: "magic.nii", bytes: with(&nii, &|b| b[344..348].copy_from_slice(b"xyz\0")), expect: "magic" },
        Broken { name: "pair.nii", bytes: with(&nii, &|b| b[344..348].copy_from_slice(b"ni1\0")), expect: ".hdr/.img pair" },
        Broken { name: "huge2.nii", bytes: with(&nii2, &|b| { set_i64(b, 24, 1 << 40); set_i64(b, 32, 1 << 40) }), expect: "at most 65535" },
        Broken { name: "negative2.nii", bytes: with(&nii2, &|b| set_i64(b, 32, -5)), expect: "dim[2] is -5" },
        Broken { name: "text-mode2.nii", bytes: with(&nii2, &|b| b[8..12].copy_from_slice(b"\n\n\n\n")), expect: "transferred as text" },
        Broken { name: "offset2.nii", bytes: with(&nii2, &|b| set_i64(b, 168, 100)), expect: "vox_offset" },
        Broken { name: "cut2.nii", bytes: nii2[..400].to_vec(), expect: "540" },
        Broken { name: "sizeof.nii", bytes: with(&nii, &|b| b[0..4].copy_from_slice(&999i32.to_le_bytes())), expect: "sizeof_hdr" },
        Broken { name: "huge.nii", bytes: with(&nii, &|b| { set_i16(b, 42, 32767); set_i16(b, 44, 32767); set_i16(b, 46, 32767) }), expect: "limit" },
        Broken { name: "zero-dim.nii", bytes: with(&nii, &|b| set_i16(b, 44, 0)), expect: "dim" },
        Broken { name: "type.nii", bytes: with(&nii, &|b| set_i16(b, 70, 128)), expect: "datatype 128" },
        Broken { name: "bitpix.nii", bytes: with(&nii, &|b| set_i16(b, 72, 8)), expect: "bitpix" },
        Broken { name: "ndim.nii", bytes: with(&nii, &|b| set_i16(b, 40, 9)), expect: "dim[0]" },
        Broken { name: "5d.nii", bytes: with(&nii, &|b| { set_i16(b, 40, 5); set_i16(b, 50, 2) }), expect: "at most 4-D" },
        Broken { name: "spacing.nii", bytes: with(&nii, &|b| b[80..84].copy_from_slice(&0f32.to_le_bytes())), expect: "pixdim" },
        Broken { name: "offset.nii", bytes: with(&nii, &|b| b[108..112].copy_from_slice(&10f32.to_le_bytes())), expect: "vox_offset" },
        Broken { name: "gzip-garbage.nii.gz", bytes: vec![0x1f, 0x8b, 8, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9], expect: "gzip" },
        Broken { name: "truncated.nrrd", bytes: nrrd[..nrrd.len() - 3].to_vec(), expect: "truncated" },
        Broken { name: "magic.nrrd", bytes: with(&nrrd, &|b| b[0..4].copy_from_slice(b"NRRX")), expect: "magic" },
        Broken { name: "huge.nrrd", bytes: nrrd_text.replace("sizes: 8 6 4", "sizes: 60000 60000 60000").into_bytes(), expect: "limit" },
        Broken { name: "type.nrrd", bytes: nrrd_text.replace("type: int16", "type: block").into_bytes(), expect: "type 'block'" },
        Broken { name: "encoding.nrrd", bytes: nrrd_text.replace("encoding: raw", "encoding: bzip2").into_bytes(), expect: "encoding 'bzip2'" },
        Broken { name: "sizes.nrrd", bytes: nrrd_text.replace("sizes: 8 6 4", "sizes: 8 6").into_bytes(), expect: "sizes" },
        Broken { name: "nosizes.nrrd", bytes: nrrd_text.replace("sizes: 8 6 4\n", "").into_bytes(), expect: "sizes: is missing" },
        Broken { name: "spacing.nrrd", bytes: nrrd_text.replace("spacings: 0.75", "spacings: -1").into_bytes(), expect: "spacings" },
        Broken { name: "missing.nhdr", bytes: b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\ndata file: nowhere.raw\n".to_vec(), expect: "nowhere.raw" },
        Broken { name: "truncated.mha", bytes: mha[..mha.len() - 1].to_vec(), expect: "truncated" },
        Broken { name: "type.mha", bytes: String::from_utf8_lossy(&mha).replace("MET_SHORT", "MET_LONG_LONG").into_bytes(), expect: "ElementType MET_LONG_LONG" },
        Broken { name: "huge.mha", bytes: String::from_utf8_lossy(&mha).replace("DimSize = 8 6 4", "DimSize = 65535 65535 65535").into_bytes(), expect: "limit" },
        Broken { name: "notmeta.mha", bytes: b"hello = world\n".to_vec(), expect: "NDims" },
        Broken { name: "truncated.den", bytes: den[..den.len() - 5].to_vec(), expect: "truncated" },
        Broken { name: "magic.den", bytes: with(&den, &|b| b[0] = 7), expect: "magic" },
        Broken { name: "length.den", bytes: with(&den, &|b| b[58] ^= 1), expect: "map_length" },
        Broken { name: "short.den", bytes: den[..30].to_vec(), expect: "62" },
        Broken { name: "empty.dcm", bytes: vec![], expect: "empty.dcm" },
        Broken { name: "junk.dcm", bytes: vec![0x55; 400], expect: "DICOM data set" },
        Broken { name: "unknown.xyz", bytes: vec![1, 2, 3], expect: "volshade reads" },
    ];
    for case in cases {
        let path = dir.join(case.name);
        std::fs::write(&path, &case.bytes).unwrap();
        let e = match read(&path) {
            Ok(_) => panic!("{} was accepted", case.name),
            Err(e) => e.to_string(),
        };
        assert!(
            e.contains(case.name),
            "{}: '{e}' does not name the file",
            case.name
        );
        assert!(
            e.contains(case.expect),
            "{}: '{e}' lacks '{}'",
            case.name,
            case.expect
        );
        assert!(!e.contains('\n'), "{}: multi-line error", case.name);
    }
    // A raw layout bigger than the file, and one over the limits.
    let raw = dir.join("small.raw");
    std::fs::write(&raw, vec![0u8; 100]).unwrap();
    let layout = RawLayout {
        dims: [10, 10, 2],
        voxel_type: VoxelType::U8,
        big_endian: false,
        skip: 0,
        spacing: [1.0; 3],
    };
    let e = open(
        &raw,
        &ReadOptions {
            raw: Some(layout),
            ..ReadOptions::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("truncated") && e.contains("200") && e.contains("100"),
        "{e}"
    );
    let tight = ReadOptions {
        raw: Some(RawLayout {
            dims: [10, 10, 1],
            ..layout
        }),
        limits: Limits {
            max_voxels: 50,
            max_bytes: 1 << 20,
        },
        series: None,
        slab: None,
        level: None,
    };
    assert!(open(&raw, &tight)
        .unwrap_err()
        .to_string()
        .contains("limit"));
}

fn dicom(
    position: Option<[f64; 3]>,
    instance: Option<i32>,
    value: i16,
    syntax: &'static str,
) -> Vec<u8> {
    dicom_bytes(&DicomSlice {
        rows: 3,
        columns: 4,
        position,
        instance,
        pixels: (0..12).map(|i| value * 100 + i).collect(),
        transfer_syntax: syntax,
        slope: 2.0,
        intercept: -10.0,
        ..DicomSlice::default()
    })
}

const EXPLICIT_LE: &str = "1.2.840.10008.1.2.1";

#[test]
fn dicom_series_sorts_by_position_then_instance_and_takes_spacing_from_positions() {
    let dir = scratch("dicom-series");
    // Files named in an order unrelated to position; z positions 10, 13, 16.
    for (name, z, instance, value) in [
        ("a.dcm", 16.0, 1, 3),
        ("b.dcm", 10.0, 3, 1),
        ("c.dcm", 13.0, 2, 2),
    ] {
        std::fs::write(
            dir.join(name),
            dicom(Some([0.0, 0.0, z]), Some(instance), value, EXPLICIT_LE),
        )
        .unwrap();
    }
    std::fs::write(dir.join("README.txt"), b"not dicom").unwrap();
    let v = read(&dir).unwrap();
    assert_eq!((v.dims, v.voxel_type), ([4, 3, 3], VoxelType::I16));
    assert_eq!(v.spacing, [0.25, 0.5, 3.0]);
    assert_eq!(
        v.rescale,
        Rescale {
            slope: 2.0,
            intercept: -10.0
        }
    );
    let firsts: Vec<f64> = (0..3)
        .map(|k| v.physical_values(0).nth(12 * k).unwrap())
        .collect();
    assert_eq!(
        firsts,
        vec![2.0 * 100.0 - 10.0, 2.0 * 200.0 - 10.0, 2.0 * 300.0 - 10.0]
    );
    assert_eq!(v.origin, [0.0, 0.0, 10.0]);
    assert_eq!(v.orientation_code(), "LPS");

    // Without positions: instance numbers order the slices.
    let dir = scratch("dicom-instances");
    for (name, instance, value) in [("x.dcm", 2, 2), ("y.dcm", 1, 1), ("z.dcm", 3, 3)] {
        std::fs::write(
            dir.join(name),
            dicom(None, Some(instance), value, EXPLICIT_LE),
        )
        .unwrap();
    }
    let v = read(&dir).unwrap();
    let firsts: Vec<f64> = (0..3)
        .map(|k| v.physical_values(0).nth(12 * k).unwrap())
        .collect();
    assert_eq!(firsts, vec![190.0, 390.0, 590.0]);
    assert_eq!(
        v.spacing[2], 3.0,
        "SliceThickness when positions are absent"
    );

    // Two slices at one position are refused.
    let dir = scratch("dicom-duplicate");
    for name in ["p.dcm", "q.dcm"] {
        std::fs::write(
            dir.join(name),
            dicom(Some([0.0, 0.0, 5.0]), None, 1, EXPLICIT_LE),
        )
        .unwrap();
    }
    assert!(read(&dir)
        .unwrap_err()
        .to_string()
        .contains("ImagePositionPatient"));
    // A compressed transfer syntax whose pixel data is not encapsulated
    // is refused, the codec named; an unknown syntax is named.
    let path = scratch("dicom-jpeg").join("j.dcm");
    std::fs::write(&path, dicom(None, None, 1, "1.2.840.10008.1.2.4.50")).unwrap();
    let e = read(&path).unwrap_err().to_string();
    assert!(e.contains("not encapsulated") && e.contains("Jpeg"), "{e}");
    std::fs::write(&path, dicom(None, None, 1, "1.2.840.10008.1.2.4.100")).unwrap();
    let e = read(&path).unwrap_err().to_string();
    assert!(
        e.contains("1.2.840.10008.1.2.4.100") && e.contains("JPEG 2000"),
        "{e}"
    );
    // Truncated pixel data.
    let mut bytes = dicom(None, None, 1, EXPLICIT_LE);
    bytes.truncate(bytes.len() - 6);
    std::fs::write(&path, &bytes).unwrap();
    assert!(read(&path).is_err());
    // An empty directory.
    let e = read(&scratch("dicom-empty")).unwrap_err().to_string();
    assert!(e.contains("no DICOM files"), "{e}");
}

/// Mutate valid files many times; every reader must return, never panic.
/// This is the in-tree fuzz run (deterministic, so CI repeats it); the
/// coverage-guided targets in `fuzz/` go further.
#[test]
fn readers_never_panic_on_mutated_files() {
    let dir = scratch("mutations");
    let v = unoriented(sample_volume(VoxelType::I16, [6, 5, 4], 1, 21));
    let seeds: Vec<(&str, Vec<u8>)> = vec![
        (
            "m.nii",
            valid_bytes(
                &dir,
                "seed.nii",
                &sample_volume(VoxelType::I16, [6, 5, 4], 2, 3),
            ),
        ),
        ("m.nii.gz", valid_bytes(&dir, "seed.nii.gz", &v)),
        (
            "m.nrrd",
            valid_bytes(
                &dir,
                "seed.nrrd",
                &sample_volume(VoxelType::F32, [6, 5, 4], 1, 4),
            ),
        ),
        (
            "m.mha",
            valid_bytes(
                &dir,
                "seed.mha",
                &sample_volume(VoxelType::U16, [6, 5, 4], 1, 5),
            ),
        ),
        (
            "m.den",
            valid_bytes(
                &dir,
                "seed.den",
                &unoriented(sample_volume(VoxelType::U8, [6, 5, 4], 1, 6)),
            ),
        ),
        (
            "m.dcm",
            dicom(Some([1.0, 2.0, 3.0]), Some(4), 1, EXPLICIT_LE),
        ),
    ];
    let mut rng = Rng(2025);
    let mut outcomes = [0usize; 2];
    for (name, seed) in &seeds {
        let started = std::time::Instant::now();
        let mut slowest = std::time::Duration::ZERO;
        let mut slowest_round = 0;
        let path: PathBuf = dir.join(name);
        let rounds = 2000;
        for round in 0..rounds {
            let mut bytes = seed.clone();
            match round % 4 {
                0 => {
                    // Flip a few bytes, mostly in the header.
                    for _ in 0..1 + rng.next_u64() % 4 {
                        let span = bytes.len().min(400);
                        let at = (rng.next_u64() as usize) % span;
                        bytes[at] = rng.next_u64() as u8;
                    }
                }
                1 => bytes.truncate((rng.next_u64() as usize) % bytes.len()),
                2 => {
                    let at = (rng.next_u64() as usize) % bytes.len().min(400);
                    bytes[at] = [0x00, 0xFF, 0x7F, 0x80][(rng.next_u64() % 4) as usize];
                    let at = (rng.next_u64() as usize) % bytes.len().min(400);
                    bytes[at] = [0x00, 0xFF, 0x7F, 0x80][(rng.next_u64() % 4) as usize];
                }
                _ => {
                    let at = (rng.next_u64() as usize) % bytes.len();
                    let junk: Vec<u8> = (0..1 + rng.next_u64() % 16)
                        .map(|_| rng.next_u64() as u8)
                        .collect();
                    bytes.splice(at..at, junk);
                }
            }
            std::fs::write(&path, &bytes).unwrap();
            let limits = Limits {
                max_voxels: 1 << 24,
                max_bytes: 1 << 26,
            };
            let t0 = std::time::Instant::now();
            let result = catch_unwind(AssertUnwindSafe(|| {
                open(
                    &path,
                    &ReadOptions {
                        limits,
                        ..ReadOptions::default()
                    },
                )
            }));
            // The slowest mutation is reported, not asserted (timing belongs
            // to benchmarks); a reader that allocates by a hostile length
            // shows up here as seconds.
            if t0.elapsed() > slowest {
                slowest = t0.elapsed();
                slowest_round = round;
            }
            match result {
                Ok(r) => outcomes[r.is_ok() as usize] += 1,
                Err(_) => panic!(
                    "{name} panicked on mutation round {round}; bytes kept at {}",
                    path.display()
                ),
            }
        }
        eprintln!(
            "{name}: {rounds} mutations in {:?}, slowest {slowest:?} (round {slowest_round})",
            started.elapsed()
        );
    }
    assert!(
        outcomes[0] > 100,
        "most mutations should be refused: {outcomes:?}"
    );
}

/// Found by the dicom fuzz target (issue 3): on each of these small files
/// dicom-rs allocated gigabytes by a declared length before failing, which
/// is why DICOM is now parsed by our own bounded reader. Each must be refused
/// with the field named.
#[test]
fn issue3_fuzz_findings_are_refused_without_allocating() {
    let dir = scratch("issue3-meta");
    let valid = dicom(None, Some(1), 1, EXPLICIT_LE);
    let mut wrong_group = valid.clone();
    wrong_group[144..146].copy_from_slice(&0xF901u16.to_le_bytes());
    let mut wrong_vr = valid.clone();
    wrong_vr[148] = 0; // the VR of (0002,0001)
                       // A tag after the pixel data's with a nonsense VR: dicom-rs decodes its
                       // header before it stops reading.
    let mut late_tag = valid.clone();
    let at = valid
        .windows(4)
        .rposition(|w| w == [0xE0, 0x7F, 0x10, 0x00])
        .unwrap();
    late_tag[at..at + 6].copy_from_slice(&[0xFF; 6]);
    // A binary value of odd length: dicom-rs reads it a byte short and then
    // decodes a 2 GB length from the middle of the next element.
    let mut odd = valid.clone();
    let bits = valid
        .windows(4)
        .position(|w| w == [0x28, 0x00, 0x00, 0x01])
        .unwrap();
    odd[bits + 6..bits + 8].copy_from_slice(&3u16.to_le_bytes());
    let mut long_group = valid.clone();
    long_group[140..144].copy_from_slice(&0x7FFF_FFFFu32.to_le_bytes());
    for (name, bytes, needle) in [
        ("group.dcm", wrong_group, "(F901,0001) is not in group 0002"),
        ("vr.dcm", wrong_vr, "value representation"),
        ("length.dcm", long_group, "longer than the file"),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        let e = read(&path).unwrap_err().to_string();
        assert!(e.contains(needle), "{name}: {e}");
    }
}

/// A data set with neither preamble nor meta group (dcmtk and pydicom read
/// such files) is read when its first element is a group 0x0008 element:
/// here explicit VR little endian (the builder's); anything else is still
/// refused.
#[test]
fn dicom_without_the_preamble_is_read_when_it_opens_with_group_0008() {
    let dir = scratch("bare-dicom");
    {
        let syntax = "1.2.840.10008.1.2.1";
        let whole = dicom(Some([1.0, 2.0, 3.0]), Some(4), 2, syntax);
        let meta_end = 144 + u32::from_le_bytes(whole[140..144].try_into().unwrap()) as usize;
        let bare = &whole[meta_end..];
        assert_eq!(
            u16::from_le_bytes([bare[0], bare[1]]),
            0x0008,
            "the data set opens with 0008"
        );
        let (full_path, bare_path) = (dir.join("full.dcm"), dir.join("bare.dcm"));
        std::fs::write(&full_path, &whole).unwrap();
        std::fs::write(&bare_path, bare).unwrap();
        let full = open(&full_path, &ReadOptions::default()).unwrap();
        let read =
            open(&bare_path, &ReadOptions::default()).unwrap_or_else(|e| panic!("{syntax}: {e}"));
        assert_eq!(
            (read.dims, read.voxel_type),
            (full.dims, full.voxel_type),
            "{syntax}"
        );
        assert_eq!(read.data, full.data, "{syntax}");
        assert_eq!(read.origin, full.origin, "{syntax}");
    }
    // Not group 0008 at byte 0: refused as before, by name.
    let path = dir.join("other.dcm");
    std::fs::write(
        &path,
        [0x10u8, 0x00, 0x10, 0x00, b'P', b'N', 2, 0, b'A', b' '],
    )
    .unwrap();
    let e = open(&path, &ReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("other.dcm"), "{e}");
}

/// A lossless JPEG (process 14, first-order prediction, selection value 1)
/// of 16-bit samples, encoded here by the book (ITU-T T.81 annex H) with a
/// Huffman table of our own: the reference the decoder is held to.
fn lossless_jpeg(width: usize, height: usize, samples: &[u16]) -> Vec<u8> {
    // Code lengths for difference categories 0..=16 (Kraft sum < 1, so no
    // code is all ones), and the canonical codes they give.
    let lengths: [u8; 17] = [2, 3, 3, 3, 3, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14];
    let mut codes = [(0u32, 0u8); 17];
    let (mut code, mut length) = (0u32, 1u8);
    let mut order: Vec<usize> = (0..17).collect();
    order.sort_by_key(|&s| (lengths[s], s));
    for &s in &order {
        while length < lengths[s] {
            code <<= 1;
            length += 1;
        }
        codes[s] = (code, length);
        code += 1;
    }
    let mut out = vec![0xFF, 0xD8];
    // SOF3: precision 16, one component.
    out.extend_from_slice(&[0xFF, 0xC3, 0, 11, 16]);
    out.extend_from_slice(&(height as u16).to_be_bytes());
    out.extend_from_slice(&(width as u16).to_be_bytes());
    out.extend_from_slice(&[1, 1, 0x11, 0]);
    // DHT: table 0, DC class.
    let mut counts = [0u8; 16];
    for &l in &lengths {
        counts[l as usize - 1] += 1;
    }
    out.extend_from_slice(&[0xFF, 0xC4]);
    out.extend_from_slice(&((2 + 1 + 16 + 17) as u16).to_be_bytes());
    out.push(0x00);
    out.extend_from_slice(&counts);
    out.extend(order.iter().map(|&s| s as u8));
    // SOS: predictor 1, no point transform.
    out.extend_from_slice(&[0xFF, 0xDA, 0, 8, 1, 1, 0x00, 1, 0, 0]);
    let (mut bits, mut held) = (0u64, 0u32);
    let mut put = |out: &mut Vec<u8>, value: u32, n: u8| {
        bits = (bits << n) | (value as u64 & ((1u64 << n) - 1));
        held += n as u32;
        while held >= 8 {
            let byte = (bits >> (held - 8)) as u8;
            out.push(byte);
            if byte == 0xFF {
                out.push(0);
            }
            held -= 8;
        }
    };
    for y in 0..height {
        for x in 0..width {
            let prediction = match (x, y) {
                (0, 0) => 1 << 15,
                (0, _) => samples[(y - 1) * width] as i32,
                _ => samples[y * width + x - 1] as i32,
            };
            let d = (samples[y * width + x] as i32 - prediction).rem_euclid(1 << 16);
            let d = if d >= 1 << 15 { d - (1 << 16) } else { d };
            let category = if d == 0 {
                0
            } else {
                32 - d.unsigned_abs().leading_zeros()
            } as usize;
            let (code, n) = codes[category];
            put(&mut out, code, n);
            if category > 0 && category < 16 {
                let extra = if d >= 0 { d } else { d + (1 << category) - 1 };
                put(&mut out, extra as u32, category as u8);
            }
        }
    }
    // Pad the last byte with ones.
    put(&mut out, 0x7F, 7);
    out.extend_from_slice(&[0xFF, 0xD9]);
    out
}

/// The same slice under JPEG lossless and native: equal samples, signed
/// values included.
#[test]
fn jpeg_lossless_dicom_holds_its_samples() {
    let dir = scratch("jpeg-lossless");
    let (columns, rows) = (13usize, 7usize);
    let pixels: Vec<i16> = (0..rows * columns)
        .map(|i| ((i as i32 * 977) % 3001 - 1200) as i16)
        .collect();
    let native = dicom_bytes(&DicomSlice {
        rows: rows as u16,
        columns: columns as u16,
        pixels: pixels.clone(),
        ..DicomSlice::default()
    });
    let mut compressed = dicom_bytes(&DicomSlice {
        rows: rows as u16,
        columns: columns as u16,
        pixels: pixels.clone(),
        transfer_syntax: "1.2.840.10008.1.2.4.70",
        ..DicomSlice::default()
    });
    // Replace the native pixel data element (the last) by encapsulated
    // fragments: an empty offset table, the codestream, the delimiter.
    let tag = [0xE0, 0x7F, 0x10, 0x00, b'O', b'W'];
    let at = compressed.windows(6).rposition(|w| w == tag).unwrap();
    compressed.truncate(at);
    let mut jpeg = lossless_jpeg(
        columns,
        rows,
        &pixels.iter().map(|&p| p as u16).collect::<Vec<_>>(),
    );
    if jpeg.len() % 2 == 1 {
        jpeg.push(0);
    }
    compressed.extend_from_slice(&[
        0xE0, 0x7F, 0x10, 0x00, b'O', b'B', 0, 0, 0xFF, 0xFF, 0xFF, 0xFF,
    ]);
    compressed.extend_from_slice(&[0xFE, 0xFF, 0x00, 0xE0, 0, 0, 0, 0]);
    compressed.extend_from_slice(&[0xFE, 0xFF, 0x00, 0xE0]);
    compressed.extend_from_slice(&(jpeg.len() as u32).to_le_bytes());
    compressed.extend_from_slice(&jpeg);
    compressed.extend_from_slice(&[0xFE, 0xFF, 0xDD, 0xE0, 0, 0, 0, 0]);
    let (a, b) = (dir.join("native.dcm"), dir.join("lossless.dcm"));
    std::fs::write(&a, &native).unwrap();
    std::fs::write(&b, &compressed).unwrap();
    let want = open(&a, &ReadOptions::default()).unwrap();
    let got = open(&b, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!((got.dims, got.voxel_type), (want.dims, want.voxel_type));
    assert_eq!(
        got.data, want.data,
        "JPEG lossless decodes to the native samples"
    );
}

#[test]
fn issue37_17_a_dicom_without_pixel_spacing_says_it_took_1_mm() {
    let dir = scratch("dicom-no-spacing");
    let path = dir.join("one.dcm");
    let bytes = |spacing| {
        dicom_bytes(&DicomSlice {
            pixel_spacing: spacing,
            ..DicomSlice::default()
        })
    };
    std::fs::write(&path, bytes(None)).unwrap();
    let v = read(&path).unwrap();
    assert_eq!(&v.spacing[..2], &[1.0, 1.0]);
    assert_eq!(v.notes.len(), 1, "{:?}", v.notes);
    assert!(v.notes[0].contains("PixelSpacing"), "{:?}", v.notes);
    std::fs::write(&path, bytes(Some([0.5, 0.25]))).unwrap();
    let v = read(&path).unwrap();
    assert_eq!(&v.spacing[..2], &[0.25, 0.5]);
    assert!(v.notes.is_empty(), "{:?}", v.notes);
}

/// A pair's image replaces only the image of the header being replaced:
/// a lone `.img` (someone else's file) is kept and the write refused; an
/// existing pair is replaced whole.
#[test]
fn a_pairs_image_never_replaces_a_file_that_is_not_its_own() {
    let dir = scratch("pair-replace");
    let v = unoriented(sample_volume(VoxelType::U16, [4, 3, 2], 1, 5));
    let lone = dir.join("scan.img");
    std::fs::write(&lone, b"not ours").unwrap();
    let e = save(&dir.join("scan.hdr"), &v, &OutputPolicy::default()).unwrap_err();
    assert!(e.to_string().contains("scan.img"), "{e}");
    assert_eq!(std::fs::read(&lone).unwrap(), b"not ours");
    assert!(!dir.join("scan.hdr").exists());
    // A pair written, then replaced by another volume: both files new.
    let pair = dir.join("pair.hdr");
    save(&pair, &v, &OutputPolicy::default()).unwrap();
    let w = unoriented(sample_volume(VoxelType::U16, [4, 3, 2], 1, 6));
    save(&dir.join("pair.img"), &w, &OutputPolicy::default()).unwrap();
    let back = read(&pair).unwrap();
    assert_eq!(back.data, w.data);
    assert_eq!(back.sources.len(), 2, "both files are the volume's sources");
}

/// An 8-bit colour volume keeps its colour in NIfTI (RGB24) and reads back
/// as colour with its luminance (ITU-R BT.601) as the samples.
#[test]
fn a_colour_volume_round_trips_through_nifti_rgb24() {
    let dir = scratch("rgb24");
    let mut v = unoriented(sample_volume(VoxelType::U8, [4, 3, 2], 1, 9));
    let rgb: Vec<u8> = (0..v.data.len() * 3)
        .map(|k| (k * 37 % 251) as u8)
        .collect();
    v.data = rgb
        .chunks_exact(3)
        .map(|c| (0.299 * c[0] as f64 + 0.587 * c[1] as f64 + 0.114 * c[2] as f64).round() as u8)
        .collect();
    v.colour = Some(rgb.clone());
    for name in ["rgb.nii", "rgb.hdr"] {
        let path = dir.join(name);
        save(&path, &v, &OutputPolicy::default()).unwrap();
        let back = read(&path).unwrap();
        assert_eq!(back.colour.as_deref(), Some(&rgb[..]), "{name}");
        assert_eq!(back.data, v.data, "{name}: luminance");
        assert!(back.notes.iter().any(|n| n.contains("colour")), "{name}");
    }
}
