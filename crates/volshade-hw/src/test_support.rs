//! What the model's tests and the RTL's co-simulation tests share: the
//! volumes of many shapes both are held equal on, and a frame's table and
//! projection for them. For tests only; not part of the crate's API.

use volshade_core::axonometric_projection::{rotation_from_degrees, AxonometricProjection};
use volshade_core::lighting::{Lighting, LightingModel};
use volshade_core::test_support::random_volume;
use volshade_core::{
    GeneratedVolume, GradientEstimator, IndexFormat, ShadingTable, TableIndex, Volume,
};

/// Random volumes from 1×1×1 up (single voxels, lines, planes, odd sizes),
/// a voxelised torus and a solid block.
pub fn volumes_of_many_shapes() -> Vec<Volume> {
    let mut volumes: Vec<Volume> = [
        [1, 1, 1],
        [2, 1, 1],
        [1, 3, 1],
        [1, 1, 4],
        [3, 3, 3],
        [7, 5, 3],
        [4, 9, 2],
        [16, 3, 11],
        [13, 17, 6],
    ]
    .iter()
    .enumerate()
    .map(|(n, &d)| random_volume(d, n as u64 + 1))
    .collect();
    volumes.push(
        GeneratedVolume::parse("torus:size=24,20,14,supersample=2")
            .expect("a valid shape")
            .voxelise(1)
            .expect("a small volume"),
    );
    volumes
        .push(Volume::from_fn([6, 5, 4], [1.0, 2.0, 3.0], |_, _, _| 255).expect("a valid volume"));
    volumes
}

/// A table of `bits` per component and a projection turned by `view`
/// degrees, for `volume`.
pub fn frame(
    volume: &Volume,
    estimator: GradientEstimator,
    bits: u32,
    index: TableIndex,
    view: [f64; 3],
) -> (ShadingTable, AxonometricProjection) {
    let lighting = Lighting::new(
        LightingModel::default(),
        [0.3, -0.5, -1.0],
        [0.0, 0.0, -1.0],
    )
    .expect("a valid light");
    let format = IndexFormat::new(bits, estimator, index).expect("3..=8 bits");
    let table = ShadingTable::build(format, &lighting, volume.spacing(), 1);
    let dims = volume.dims();
    let projection = AxonometricProjection::new(
        &rotation_from_degrees(view),
        volume.spacing(),
        1.7,
        dims.map(|n| (n as f64 - 1.0) / 2.0),
        [100.0, 80.0],
    );
    (table, projection)
}
