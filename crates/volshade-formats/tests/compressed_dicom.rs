//! Compressed DICOM against real files: pydicom's wheel on PyPI ships
//! `MR_small.dcm` beside its RLE, JPEG 2000 lossless and JPEG-LS lossless
//! encodings, and multi-frame RLE and lossy JPEG 2000 files. `.ci/run`
//! fetches the wheel (`pip download pydicom`) and sets
//! `VOLSHADE_PYDICOM_FILES` to its `pydicom/data/test_files`; without it
//! these tests are reported as ignored. Nothing of the wheel is committed.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use volshade_formats::{open, FormatError, Limits, ReadOptions, ScalarVolume, VoxelType};

fn files() -> PathBuf {
    let dir = std::env::var_os("VOLSHADE_PYDICOM_FILES")
        .map(PathBuf::from)
        .expect("VOLSHADE_PYDICOM_FILES names pydicom's data/test_files (see .ci/run)");
    assert!(
        dir.join("MR_small.dcm").exists(),
        "{} has no MR_small.dcm",
        dir.display()
    );
    dir
}

fn read(name: &str) -> Result<ScalarVolume, FormatError> {
    open(&files().join(name), &ReadOptions::default())
}

/// The one-line message a file is refused with.
fn refused(path: &std::path::Path) -> String {
    match open(path, &ReadOptions::default()) {
        Ok(v) => panic!(
            "{} was read ({:?} {:?})",
            path.display(),
            v.dims,
            v.voxel_type
        ),
        Err(e) => {
            let e = e.to_string();
            assert_eq!(e.lines().count(), 1, "{e}");
            e
        }
    }
}

#[ignore = "needs VOLSHADE_PYDICOM_FILES (pydicom's test files; .ci/run fetches them)"]
#[test]
fn every_lossless_encoding_of_mr_small_holds_its_samples() {
    let original = read("MR_small.dcm").unwrap();
    assert_eq!(
        (original.dims, original.voxel_type),
        ([64, 64, 1], VoxelType::I16)
    );
    let mut encodings = vec!["MR_small_RLE.dcm", "MR_small_jp2klossless.dcm"];
    if cfg!(feature = "jpeg-ls") {
        encodings.push("MR_small_jpeg_ls_lossless.dcm");
    }
    for name in encodings {
        let v = read(name).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(v.dims, original.dims, "{name}");
        assert_eq!(v.voxel_type, original.voxel_type, "{name}");
        assert_eq!(v.data, original.data, "{name}: samples differ");
        assert_eq!(v.spacing, original.spacing, "{name}");
        assert_eq!(v.direction, original.direction, "{name}");
    }
}

#[ignore = "needs VOLSHADE_PYDICOM_FILES (pydicom's test files; .ci/run fetches them)"]
#[test]
fn multi_frame_rle_and_lossy_jpeg_2000_decode_to_their_headers_sizes() {
    let frames = read("rtdose_rle.dcm").unwrap();
    let one = read("rtdose_rle_1frame.dcm").unwrap();
    assert_eq!(
        (frames.dims, frames.voxel_type),
        ([10, 10, 15], VoxelType::U32)
    );
    assert_eq!(one.dims, [10, 10, 1]);
    // The one-frame file is the first frame of the fifteen.
    assert_eq!(one.data[..], frames.data[..400]);
    assert!(
        frames.data.chunks(400).any(|f| f != &one.data[..]),
        "frames differ"
    );
    let lossy = read("JPEG2000.dcm").unwrap();
    assert_eq!(
        (lossy.dims, lossy.voxel_type),
        ([256, 1024, 1], VoxelType::I16)
    );
    let values: Vec<i16> = lossy
        .data
        .chunks_exact(2)
        .map(|b| i16::from_le_bytes([b[0], b[1]]))
        .collect();
    let (low, high) = (values.iter().min().unwrap(), values.iter().max().unwrap());
    assert!(high - low > 100, "an image, not a constant: {low}..{high}");
}

#[ignore = "needs VOLSHADE_PYDICOM_FILES (pydicom's test files; .ci/run fetches them)"]
#[test]
fn codecs_the_build_lacks_and_corrupt_fragments_are_refused_in_one_line() {
    let dir = files();
    let scratch = std::env::temp_dir().join(format!("volshade-compressed-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap();
    if !cfg!(feature = "jpeg-ls") {
        let e = refused(&dir.join("MR_small_jpeg_ls_lossless.dcm"));
        assert!(
            e.contains("JPEG-LS") && e.contains("--features jpeg-ls"),
            "{e}"
        );
    }
    // 12-bit lossy JPEG: the decoder's refusal, named.
    let e = refused(&dir.join("JPGExtended.dcm"));
    assert!(e.contains("JPGExtended.dcm") && e.contains("JPEG"), "{e}");
    // The RLE header's segment count changed, then the fragment cut short.
    let rle = std::fs::read(dir.join("MR_small_RLE.dcm")).unwrap();
    let header = rle
        .windows(8)
        .rposition(|w| w[..4] == [0xFE, 0xFF, 0x00, 0xE0] && w[4..] != [0, 0, 0, 0])
        .expect("a fragment item")
        + 8;
    let mut bad = rle.clone();
    bad[header] = 3;
    let path = scratch.join("segments.dcm");
    std::fs::write(&path, &bad).unwrap();
    let e = refused(&path);
    assert!(
        e.contains("segments.dcm") && e.contains("3 segments"),
        "{e}"
    );
    let mut cut = rle.clone();
    cut.truncate(header + 200);
    let path = scratch.join("cut.dcm");
    std::fs::write(&path, &cut).unwrap();
    let e = refused(&path);
    assert!(e.contains("cut.dcm"), "{e}");
    // A JPEG 2000 codestream that states another size than the header.
    let j2k = std::fs::read(dir.join("MR_small_jp2klossless.dcm")).unwrap();
    let soc = j2k
        .windows(4)
        .position(|w| w == [0xFF, 0x4F, 0xFF, 0x51])
        .unwrap();
    let mut bad = j2k.clone();
    bad[soc + 11] = 65; // Xsiz 64 → 65
    let path = scratch.join("size.dcm");
    std::fs::write(&path, &bad).unwrap();
    let e = refused(&path);
    assert!(e.contains("65 × 64") && e.contains("64 × 64"), "{e}");
    std::fs::remove_dir_all(&scratch).ok();
}

/// The readers' mutation run over the compressed files: every mutation
/// returns, never panics.
#[ignore = "needs VOLSHADE_PYDICOM_FILES (pydicom's test files; .ci/run fetches them)"]
#[test]
fn compressed_readers_never_panic_on_mutated_files() {
    let dir = files();
    let scratch = std::env::temp_dir().join(format!("volshade-mutated-{}", std::process::id()));
    std::fs::create_dir_all(&scratch).unwrap();
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for (name, rounds) in [
        ("MR_small_RLE.dcm", 600),
        ("MR_small_jp2klossless.dcm", 200),
        ("rtdose_rle.dcm", 300),
        // Colour: JPEG with and without chroma subsampling, RLE, JPEG 2000,
        // uncompressed YBR_FULL_422 and planar RGB; and 1-bit.
        ("SC_rgb_dcmtk_+eb+cy+np.dcm", 200),
        ("SC_rgb_jpeg_dcmtk.dcm", 200),
        ("SC_rgb_rle_16bit_2frame.dcm", 200),
        ("SC_rgb_gdcm_KY.dcm", 100),
        ("SC_ybr_full_422_uncompressed.dcm", 200),
        ("SC_rgb_small_odd_big_endian.dcm", 200),
        ("liver_1frame.dcm", 200),
    ] {
        let seed = std::fs::read(dir.join(name)).unwrap();
        let path = scratch.join(name);
        for round in 0..rounds {
            let mut bytes = seed.clone();
            // Mutations in the pixel data's items, where the codecs read.
            let from = seed.len().saturating_sub(4200).max(seed.len() / 2);
            match round % 3 {
                0 => {
                    for _ in 0..1 + next() % 6 {
                        let at = from + (next() as usize) % (seed.len() - from);
                        bytes[at] = next() as u8;
                    }
                }
                1 => bytes.truncate(from + (next() as usize) % (seed.len() - from)),
                _ => {
                    let at = from + (next() as usize) % (seed.len() - from);
                    bytes[at] = [0x00, 0xFF, 0x7F, 0x80][(next() % 4) as usize];
                }
            }
            std::fs::write(&path, &bytes).unwrap();
            let options = ReadOptions {
                limits: Limits {
                    max_voxels: 1 << 24,
                    max_bytes: 1 << 26,
                },
                ..ReadOptions::default()
            };
            let result = catch_unwind(AssertUnwindSafe(|| open(&path, &options)));
            assert!(result.is_ok(), "{name}, round {round}: the reader panicked");
        }
    }
    std::fs::remove_dir_all(&scratch).ok();
}
