//! Slab reads: each processing element reads only its planes (with ghosts),
//! and they are exactly those planes of the whole file.

mod support;

use support::{sample_volume, scratch};
use volshade_formats::raw::RawLayout;
use volshade_formats::slab::SlabChoice;
use volshade_formats::{open, save, Limits, OutputPolicy, ReadOptions, VoxelType};

fn with_slab(base: &ReadOptions, elements: usize, rank: usize, ghosts: usize) -> ReadOptions {
    ReadOptions {
        slab: Some(SlabChoice {
            elements,
            rank,
            ghosts,
            time: 0,
            ..SlabChoice::default()
        }),
        ..base.clone()
    }
}

#[test]
fn every_streamed_format_reads_exactly_its_planes() {
    let dir = scratch("slab-formats");
    let dims = [7, 5, 11];
    for voxel_type in [VoxelType::U8, VoxelType::I16, VoxelType::F32] {
        let original = sample_volume(voxel_type, dims, 1, 3);
        let plane = dims[0] * dims[1] * voxel_type.bytes();
        let raw_layout = RawLayout {
            dims,
            voxel_type,
            big_endian: false,
            skip: 0,
            spacing: original.spacing,
        };
        for name in ["v.nii", "v.nrrd", "v.nhdr", "v.mha", "v.mhd", "v.raw"] {
            let path = dir.join(format!("{voxel_type:?}-{name}"));
            save(&path, &original, &OutputPolicy::default()).unwrap();
            let base = ReadOptions {
                raw: name.ends_with(".raw").then_some(raw_layout),
                ..ReadOptions::default()
            };
            let whole = open(&path, &base).unwrap();
            assert!(whole.part.is_none());
            for elements in [1, 2, 3, 11] {
                for rank in 0..elements {
                    for ghosts in [0, 2] {
                        let slab = open(&path, &with_slab(&base, elements, rank, ghosts))
                            .unwrap_or_else(|e| panic!("{name}: {e}"));
                        let part = slab.part.clone().expect("a slab says which planes");
                        assert_eq!(part.dims, dims, "{name}");
                        assert!(part.held.start <= part.own.start && part.own.end <= part.held.end);
                        assert_eq!(part.held.start, part.own.start.saturating_sub(ghosts));
                        assert_eq!(slab.dims, [7, 5, part.held.len()]);
                        assert_eq!(
                            slab.data,
                            whole.data[part.held.start * plane..part.held.end * plane],
                            "{name} {voxel_type:?}, element {rank} of {elements}"
                        );
                        assert_eq!(
                            (slab.spacing, slab.direction, slab.origin),
                            (whole.spacing, whole.direction, whole.origin),
                        );
                    }
                }
            }
            // The header and the first plane alone.
            let first = ReadOptions {
                slab: Some(SlabChoice {
                    first_plane_only: true,
                    ..SlabChoice::default()
                }),
                ..base.clone()
            };
            let head = open(&path, &first).unwrap();
            let part = head.part.clone().unwrap();
            assert_eq!((part.dims, part.held, part.own), (dims, 0..1, 0..1));
            assert_eq!(head.data, whole.data[..plane], "{name}");
        }
    }
}

#[test]
fn the_memory_limit_applies_to_the_slab_not_the_whole() {
    let dir = scratch("slab-limit");
    let original = sample_volume(VoxelType::U8, [10, 10, 40], 1, 5);
    let path = dir.join("v.nii");
    save(&path, &original, &OutputPolicy::default()).unwrap();
    let tight = ReadOptions {
        limits: Limits {
            max_voxels: 1500,
            max_bytes: 1500,
        },
        ..ReadOptions::default()
    };
    let e = open(&path, &tight).unwrap_err().to_string();
    assert!(e.contains("v.nii"), "{e}");
    // Four elements of ten planes plus one ghost each side fit 1500 bytes.
    for rank in 0..4 {
        let slab = open(&path, &with_slab(&tight, 4, rank, 1)).unwrap();
        assert!(slab.data.len() <= 1500);
    }
    // Two elements' twenty-one planes do not.
    assert!(open(&path, &with_slab(&tight, 2, 0, 1)).is_err());
}

#[test]
fn compressed_truncated_and_unstreamed_files_are_refused_by_name() {
    let dir = scratch("slab-refused");
    let original = sample_volume(VoxelType::I16, [6, 6, 8], 1, 9);
    let choice = |o: &ReadOptions| with_slab(o, 2, 1, 1);
    let gz = dir.join("v.nii.gz");
    save(&gz, &original, &OutputPolicy::default()).unwrap();
    let e = open(&gz, &choice(&ReadOptions::default()))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("v.nii.gz") && e.contains("a slab at a time"),
        "{e}"
    );
    let den = dir.join("v.den");
    let u8s = sample_volume(VoxelType::U8, [6, 6, 8], 1, 9);
    save(&den, &u8s, &OutputPolicy::default()).unwrap();
    let e = open(&den, &choice(&ReadOptions::default()))
        .unwrap_err()
        .to_string();
    assert!(e.contains("v.den") && e.contains("raw, .nii"), "{e}");
    // Truncated: the element whose planes are all there refuses it too.
    let nii = dir.join("t.nii");
    save(&nii, &original, &OutputPolicy::default()).unwrap();
    let bytes = std::fs::read(&nii).unwrap();
    std::fs::write(&nii, &bytes[..bytes.len() - 10]).unwrap();
    for rank in 0..2 {
        let e = open(&nii, &with_slab(&ReadOptions::default(), 2, rank, 1))
            .unwrap_err()
            .to_string();
        assert!(e.contains("t.nii") && e.contains("truncated"), "{e}");
    }
    // More elements than planes.
    let nii = dir.join("v.nii");
    save(&nii, &original, &OutputPolicy::default()).unwrap();
    let e = open(&nii, &with_slab(&ReadOptions::default(), 9, 0, 1))
        .unwrap_err()
        .to_string();
    assert!(e.contains("8 planes cannot be split among 9"), "{e}");
}

#[test]
fn a_slab_of_a_later_time_point_is_that_time_points_planes() {
    let dir = scratch("slab-time");
    let original = sample_volume(VoxelType::U16, [4, 3, 6], 3, 2);
    let path = dir.join("v.nii");
    save(&path, &original, &OutputPolicy::default()).unwrap();
    let whole = open(&path, &ReadOptions::default()).unwrap();
    let per_time = 4 * 3 * 6 * 2;
    for time in 0..3 {
        let options = ReadOptions {
            slab: Some(SlabChoice {
                elements: 2,
                rank: 1,
                ghosts: 1,
                time,
                ..SlabChoice::default()
            }),
            ..ReadOptions::default()
        };
        let slab = open(&path, &options).unwrap();
        let held = slab.part.clone().unwrap().held;
        assert_eq!(held, 2..6);
        let start = time * per_time + held.start * 24;
        assert_eq!(slab.data, whole.data[start..start + held.len() * 24]);
    }
    let e = open(
        &path,
        &ReadOptions {
            slab: Some(SlabChoice {
                elements: 2,
                rank: 0,
                ghosts: 1,
                time: 3,
                ..SlabChoice::default()
            }),
            ..ReadOptions::default()
        },
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("--time 3 is out of range"), "{e}");
}

#[test]
fn large_reads_on_threads_into_recycled_buffers_give_the_files_bytes() {
    // Over the size read on several threads (32 MiB), with a recycled
    // buffer of other bytes, larger and smaller than the read.
    let dims = [1024, 1024, 41];
    let bytes: Vec<u8> = (0..dims.iter().product::<usize>())
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    let path = support::scratch("slab-large").join("v.raw");
    std::fs::write(&path, &bytes).unwrap();
    let base = ReadOptions {
        raw: Some(RawLayout {
            dims,
            voxel_type: VoxelType::U8,
            big_endian: false,
            skip: 0,
            spacing: [1.0; 3],
        }),
        ..ReadOptions::default()
    };
    for spare in [vec![7u8; 50 << 20], vec![9u8; 30 << 20], Vec::new()] {
        volshade_formats::source::recycle(spare);
        let whole = open(&path, &base).unwrap();
        assert!(whole.data == bytes, "the whole file");
        volshade_formats::source::recycle(whole.data);
        let slab = open(&path, &with_slab(&base, 3, 1, 2)).unwrap();
        let held = slab.part.clone().unwrap().held;
        assert!(
            slab.data == bytes[held.start << 20..held.end << 20],
            "planes {held:?}"
        );
    }
}
