//! Every file in ../shared/data, read as its README describes it. Found
//! through VOLSHADE_DATA (set by .ci/run); without it these tests are
//! reported as ignored, with the reason, and `--run-ignored all` runs them.

use std::path::PathBuf;
use volshade_formats::{open, Format, ReadOptions, ScalarVolume, VoxelType};

fn data() -> Option<PathBuf> {
    Some(volshade_formats::test_data_dir())
}

fn read(relative: &str) -> Option<ScalarVolume> {
    let dir = data()?;
    let path = dir.join(relative);
    assert!(path.exists(), "{} is missing", path.display());
    Some(open(&path, &ReadOptions::default()).unwrap_or_else(|e| panic!("{e}")))
}

fn close(a: [f64; 3], b: [f64; 3], tolerance: f64) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tolerance)
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn mrbrain_small_den_and_metaimage_hold_the_same_voxels() {
    let (Some(den), Some(mhd)) = (
        read("mrbrain-small/brainsmall.den"),
        read("mrbrain-small/mrbrain-small.mhd"),
    ) else {
        return;
    };
    assert_eq!(
        (den.format, mhd.format),
        (Format::VolPackDen, Format::MetaImage)
    );
    for v in [&den, &mhd] {
        assert_eq!(
            (v.dims, v.voxel_type, v.time_points),
            ([128, 128, 84], VoxelType::U8, 1)
        );
    }
    assert_eq!(den.data, mhd.data);
    assert_eq!(mhd.spacing, [2.0; 3]);
    assert_eq!(den.spacing, [1.0; 3], ".den stores no spacing");
    assert_eq!(mhd.value_range(), Some([0.0, 202.0]));
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn ct_head_nrrd_is_signed_hounsfield_with_anisotropic_voxels() {
    let Some(v) = read("ct-head/ct-head.nhdr") else {
        return;
    };
    assert_eq!((v.dims, v.voxel_type), ([256, 256, 108], VoxelType::I16));
    assert_eq!(v.spacing, [0.95703, 0.95703, 1.5]);
    assert_eq!(v.value_range(), Some([-1024.0, 2986.0]));
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn colin27_nifti_is_oriented_ras() {
    let Some(v) = read("colin27/ch2.nii.gz") else {
        return;
    };
    assert_eq!((v.dims, v.voxel_type), ([181, 217, 181], VoxelType::U8));
    assert_eq!(v.spacing, [1.0; 3]);
    assert_eq!(v.orientation_code(), "RAS");
    let [lo, hi] = v.value_range().unwrap();
    assert!(lo == 0.0 && hi > 200.0);
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn dicom_series_has_twenty_sorted_slices_seven_millimetres_apart() {
    let Some(v) = read("mr-dicom-series") else {
        return;
    };
    assert_eq!((v.dims, v.voxel_type), ([256, 256, 20], VoxelType::I16));
    assert!(
        close(v.spacing, [0.859375, 0.859375, 6.97], 0.01),
        "{:?}",
        v.spacing
    );
    assert!(v.oriented);
    let [lo, hi] = v.value_range().unwrap();
    assert!(lo >= 0.0 && hi > 500.0, "{lo}..{hi}");
    // One file alone is a single slice of the same size.
    let one = read("mr-dicom-series/brain_001.dcm").unwrap();
    assert_eq!(one.dims, [256, 256, 1]);
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn fmri_nifti_has_two_time_points() {
    let Some(v) = read("fmri-4d/example4d.nii.gz") else {
        return;
    };
    assert_eq!(
        (v.dims, v.time_points, v.voxel_type),
        ([128, 96, 24], 2, VoxelType::I16)
    );
    assert!(close(v.spacing, [2.0, 2.0, 2.2], 1e-5), "{:?}", v.spacing);
    assert_eq!(v.orientation_code(), "LAS");
    assert_ne!(v.time_point_bytes(0), v.time_point_bytes(1));
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn aniso_brain_has_four_by_four_by_five_millimetre_voxels() {
    let Some(v) = read("aniso-brain/aniso_vox.nii.gz") else {
        return;
    };
    assert_eq!((v.dims, v.voxel_type), ([58, 58, 24], VoxelType::I16));
    assert!(close(v.spacing, [4.0, 4.0, 5.0], 1e-5), "{:?}", v.spacing);
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn cardiac_cine_is_sixteen_time_points_of_one_slice() {
    let Some(v) = read("cardiac-cine/explicit_little.dcm") else {
        return;
    };
    assert_eq!(
        (v.dims, v.time_points, v.voxel_type),
        ([256, 256, 1], 16, VoxelType::U8)
    );
    assert_ne!(v.time_point_bytes(0), v.time_point_bytes(8));
}
