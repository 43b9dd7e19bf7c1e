//! The Verilog against the model, clock by clock (Verilator). The tests
//! are `#[ignore]`d with that need, so a run without Verilator reports them
//! as not run; `--run-ignored all` (as .ci/run, after installing it) runs
//! them, and a missing tool fails.

use volshade_core::{GeneratedVolume, GradientEstimator, TableIndex, Volume};
use volshade_hw::rtl::cosimulate;
use volshade_hw::HwError;

fn verilator() -> bool {
    let found = std::process::Command::new("verilator")
        .arg("--version")
        .output()
        .is_ok();
    assert!(
        found,
        "this test needs Verilator (apt-get install verilator)"
    );
    found
}

/// Clocks, depth-image writes and outputs of one clean run.
fn check(
    volume: &Volume,
    estimator: GradientEstimator,
    bits: u32,
    index: TableIndex,
    view: [f64; 3],
) -> (u64, u64, u64) {
    let (table, projection) =
        volshade_hw::test_support::frame(volume, estimator, bits, index, view);
    let c = cosimulate(volume, estimator, &table, &projection, 100).unwrap();
    assert_eq!(
        c.mismatches,
        0,
        "{:?} {estimator:?} B={bits} {index:?}: {}",
        volume.dims(),
        c.first_mismatch.map(|m| m.to_string()).unwrap_or_default()
    );
    assert_eq!(c.outputs, volume.voxel_count() as u64);
    (c.cycles, c.depth_writes, c.outputs)
}

#[ignore = "needs Verilator (apt-get install verilator); run with --run-ignored all"]
#[test]
fn the_rtl_equals_the_model_on_every_clock_for_many_shapes_estimators_and_tables() {
    if !verilator() {
        return;
    }
    let volumes = volshade_hw::test_support::volumes_of_many_shapes();
    let (mut cycles, mut writes, mut outputs) = (0, 0, 0);
    for volume in &volumes {
        for estimator in GradientEstimator::PAPER {
            for (bits, index) in [
                (5, TableIndex::MostSignificantBits),
                (5, TableIndex::BlockFloatingPoint),
                (4, TableIndex::BlockFloatingPoint),
                (4, TableIndex::MostSignificantBits),
            ] {
                let (c, w, o) = check(volume, estimator, bits, index, [20.0, -35.0, 10.0]);
                cycles += c;
                writes += w;
                outputs += o;
            }
        }
    }
    eprintln!(
        "{} volumes, {cycles} clocks compared, {writes} depth writes of {outputs} voxels",
        volumes.len()
    );
    // The control unit's compare went both ways.
    assert!(
        writes > 100 && writes < outputs,
        "{writes} writes of {outputs}"
    );
}

#[ignore = "needs Verilator (apt-get install verilator); run with --run-ignored all"]
#[test]
fn one_bit_of_one_adder_changed_is_caught_at_its_clock_and_signal() {
    if !verilator() {
        return;
    }
    // The z−1 side total's triple input adder with its lowest sum bit flipped.
    let good = "side_z_minus <= {2'b0, col[2]} + {2'b0, col[5]} + {2'b0, col[8]};";
    let bad = "side_z_minus <= ({2'b0, col[2]} + {2'b0, col[5]} + {2'b0, col[8]}) ^ 12'd1;";
    let mutated: Vec<(&str, String)> = volshade_hw::rtl::SOURCES
        .iter()
        .map(|(name, text)| {
            assert!(
                *name != "gradient_calculator.v" || text.contains(good),
                "the adder to break moved"
            );
            (
                *name,
                if *name == "gradient_calculator.v" {
                    text.replace(good, bad)
                } else {
                    text.to_string()
                },
            )
        })
        .collect();
    let sources: Vec<(&str, &str)> = mutated.iter().map(|(n, t)| (*n, t.as_str())).collect();
    let volume = GeneratedVolume::parse("torus:size=20,16,12,supersample=2")
        .unwrap()
        .voxelise(1)
        .unwrap();
    let (table, projection) = volshade_hw::test_support::frame(
        &volume,
        GradientEstimator::Cubic,
        5,
        TableIndex::BlockFloatingPoint,
        [0.0, 30.0, 0.0],
    );
    let c = volshade_hw::rtl::cosimulate_sources(
        &sources,
        &volume,
        GradientEstimator::Cubic,
        &table,
        &projection,
        100,
    )
    .unwrap();
    let first = c.first_mismatch.expect("the broken adder is caught");
    eprintln!(
        "broken adder: {} clocks of {} differ; first {first}",
        c.mismatches, c.cycles
    );
    assert_eq!(first.signal, "out_gz");
    // The first voxel leaves at the latency; the break shows on it already.
    assert_eq!(first.cycle, volshade_hw::Pipeline::latency(volume.dims()));
    // And the unbroken RTL on the same run is clean.
    assert_eq!(
        cosimulate(&volume, GradientEstimator::Cubic, &table, &projection, 100)
            .unwrap()
            .mismatches,
        0
    );
    let e = cosimulate(&volume, GradientEstimator::Sobel, &table, &projection, 100).unwrap_err();
    assert!(matches!(e, HwError::UnsupportedEstimator(_)), "{e}");
}

#[ignore = "needs Verilator (apt-get install verilator); run with --run-ignored all"]
#[test]
fn the_wide_rtl_equals_the_model_on_every_clock_for_many_shapes_and_kernels() {
    if !verilator() {
        return;
    }
    let estimators = [
        GradientEstimator::Binomial5,
        GradientEstimator::Farid5,
        GradientEstimator::Gaussian5 {
            sigma_hundredths: 200,
        },
    ];
    let mut cycles = 0;
    for volume in volshade_hw::test_support::volumes_of_many_shapes() {
        for estimator in estimators {
            let c = volshade_hw::rtl::cosimulate_wide(&volume, estimator).unwrap();
            assert_eq!(
                c.mismatches,
                0,
                "{:?} {estimator}: {}",
                volume.dims(),
                c.first_mismatch.map(|m| m.to_string()).unwrap_or_default()
            );
            assert_eq!(c.outputs, volume.voxel_count() as u64);
            cycles += c.cycles;
        }
    }
    eprintln!("5×5×5: {cycles} clocks compared");
    // A broken weight (the smoothing's centre tap across rows, off by one) is caught.
    let good = "sz_sy <= S2 * (sz[0] + sz[4]) + S1 * (sz[1] + sz[3]) + S0 * sz[2];";
    let bad = "sz_sy <= S2 * (sz[0] + sz[4]) + S1 * (sz[1] + sz[3]) + (S0 + 1) * sz[2];";
    let mutated: Vec<(&str, String)> = volshade_hw::rtl::WIDE_SOURCES
        .iter()
        .map(|(name, text)| {
            assert!(
                *name != "wide_gradient_calculator.v" || text.contains(good),
                "the sum to break moved"
            );
            (*name, text.replace(good, bad))
        })
        .collect();
    let sources: Vec<(&str, &str)> = mutated.iter().map(|(n, t)| (*n, t.as_str())).collect();
    let volume = GeneratedVolume::parse("torus:size=20,16,12,supersample=2")
        .unwrap()
        .voxelise(1)
        .unwrap();
    let c = volshade_hw::rtl::cosimulate_wide_sources(&sources, &volume, GradientEstimator::Farid5)
        .unwrap();
    let first = c.first_mismatch.expect("the broken weight is caught");
    assert_eq!(first.signal, "out_gx", "{first}");
}
