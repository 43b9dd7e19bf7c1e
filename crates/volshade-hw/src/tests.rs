use super::*;
use volshade_core::test_support::random_volume;
use volshade_core::TableIndex;

fn setup(
    volume: &Volume,
    estimator: GradientEstimator,
    bits: u32,
    index: TableIndex,
) -> (ShadingTable, AxonometricProjection) {
    crate::test_support::frame(volume, estimator, bits, index, [20.0, -35.0, 10.0])
}

#[test]
fn model_equals_the_library_bit_for_bit_on_volumes_of_many_shapes() {
    let volumes = crate::test_support::volumes_of_many_shapes();
    for volume in &volumes {
        for estimator in GradientEstimator::PAPER {
            for (bits, index) in [
                (5, TableIndex::MostSignificantBits),
                (7, TableIndex::BlockFloatingPoint),
                (3, TableIndex::BlockFloatingPoint),
            ] {
                let (table, projection) = setup(volume, estimator, bits, index);
                let v = try_verify(volume, estimator, &table, &projection, 2).unwrap();
                assert_eq!(
                    v.mismatches,
                    0,
                    "{:?} {estimator:?} B={bits} {index:?}: first at {:?}",
                    volume.dims(),
                    v.first_mismatch
                );
                assert_eq!(v.stats.voxels, volume.voxel_count() as u64);
            }
        }
    }
}

#[test]
fn estimators_beyond_the_paper_are_refused_not_modelled_wrongly() {
    let volume = random_volume([3, 3, 3], 1);
    for estimator in [GradientEstimator::Sobel, GradientEstimator::ZuckerHummel] {
        let (table, projection) = setup(&volume, estimator, 5, TableIndex::MostSignificantBits);
        assert!(Pipeline::new(volume.dims(), estimator, &table, &projection).is_err());
        assert!(try_verify(&volume, estimator, &table, &projection, 1).is_err());
    }
}

#[test]
fn a_volume_past_the_32_bit_stream_index_is_refused_by_name() {
    let volume = random_volume([3, 3, 3], 1);
    let estimator = GradientEstimator::Central;
    let (table, projection) = setup(&volume, estimator, 5, TableIndex::MostSignificantBits);
    let e = Pipeline::new([2048, 2048, 1025], estimator, &table, &projection)
        .err()
        .unwrap();
    assert!(matches!(e, HwError::TooManyVoxels(n) if n == 2048 * 2048 * 1025));
    assert!(e.to_string().contains("32 bits"), "{e}");
    assert!(Pipeline::new([2048, 2048, 1024], estimator, &table, &projection).is_ok());
}

#[test]
fn latency_is_the_cycle_the_first_gradient_leaves_and_the_pipeline_never_stalls() {
    for dims in [[1, 1, 1], [5, 4, 3], [32, 16, 8]] {
        let volume = random_volume(dims, 9);
        let (table, projection) = setup(
            &volume,
            GradientEstimator::Cubic,
            5,
            TableIndex::MostSignificantBits,
        );
        let mut first_cycle = None;
        let mut count = 0;
        let stats = try_simulate(
            &volume,
            GradientEstimator::Cubic,
            &table,
            &projection,
            |out| {
                first_cycle.get_or_insert(out.cycle);
                // Outputs leave in stream order, one per clock.
                assert_eq!(out.stream_index as u64, out.cycle - Pipeline::latency(dims));
                count += 1;
            },
            None,
        )
        .unwrap();
        assert_eq!(Some(stats.latency_cycles), first_cycle);
        assert_eq!(stats.latency_cycles, Pipeline::latency(dims));
        assert_eq!(
            Pipeline::latency(dims),
            (1 + dims[0] + dims[0] * dims[1] + 5) as u64
        );
        assert_eq!(stats.cycles, Pipeline::cycles_per_volume(dims));
        assert_eq!(stats.stall_cycles, 0);
        assert_eq!(count, volume.voxel_count());
    }
}

#[test]
fn registers_never_overflow_their_widths_on_extreme_inputs() {
    use gradient_calculator::widths;
    // Checkerboards and steps of 0 and 255 drive every adder to its extremes.
    let patterns: Vec<Volume> = vec![
        Volume::from_fn([9, 9, 9], [1.0; 3], |x, y, z| {
            if (x + y + z) % 2 == 0 {
                255
            } else {
                0
            }
        })
        .unwrap(),
        Volume::from_fn([9, 9, 9], [1.0; 3], |x, _, _| if x >= 4 { 255 } else { 0 }).unwrap(),
        Volume::from_fn([9, 9, 9], [1.0; 3], |_, y, _| if y < 4 { 255 } else { 0 }).unwrap(),
        Volume::from_fn([9, 9, 9], [1.0; 3], |_, _, _| 255).unwrap(),
    ];
    let mut extremes = [0i32; 3];
    for volume in &patterns {
        let (table, projection) = setup(
            volume,
            GradientEstimator::Cubic,
            8,
            TableIndex::BlockFloatingPoint,
        );
        let mut pipeline =
            Pipeline::new(volume.dims(), GradientEstimator::Cubic, &table, &projection).unwrap();
        for t in 0..Pipeline::cycles_per_volume(volume.dims()) {
            let v = volume.voxels().get(t as usize).copied().unwrap_or(0);
            pipeline.clock(v);
            let g = &pipeline.gradient;
            for row in g
                .stage1
                .column_total
                .iter()
                .chain(std::iter::once(&g.stage1.entering_row))
            {
                for &c in row {
                    assert!(c < 1 << widths::COLUMN_TOTAL);
                    extremes[0] = extremes[0].max(c as i32);
                }
            }
            let s2 = &g.stage2;
            for s in [
                s2.side_y_plus,
                s2.side_y_minus,
                s2.side_z_plus,
                s2.side_z_minus,
                s2.entering_side,
            ] {
                assert!(s < 1 << widths::SIDE_TOTAL);
                extremes[1] = extremes[1].max(s as i32);
            }
            for c in g.stage3.gradient {
                let limit = 1 << (widths::CUBIC_COMPONENT - 1);
                assert!((-limit..limit).contains(&(c as i32)));
                extremes[2] = extremes[2].max((c as i32).abs());
            }
        }
    }
    // The bounds are reached, so the widths are tight, not just sufficient.
    assert_eq!(extremes, [765, 2295, 2295]);
    // ...and each register is exactly as wide as its largest value needs
    // (unsigned column totals; sides and components signed).
    let bits = |v: i32| 32 - (v as u32).leading_zeros();
    assert_eq!(bits(extremes[0]), widths::COLUMN_TOTAL);
    assert_eq!(bits(extremes[1]), widths::SIDE_TOTAL);
    assert_eq!(bits(extremes[2]) + 1, widths::CUBIC_COMPONENT);
}

#[test]
fn vcd_waveform_has_a_header_and_one_rising_edge_per_clock() {
    let volume = random_volume([4, 3, 2], 5);
    let (table, projection) = setup(
        &volume,
        GradientEstimator::Cubic,
        5,
        TableIndex::MostSignificantBits,
    );
    let mut recorder = vcd::VcdRecorder::new(8.0);
    let mut record = |p: &Pipeline<'_>, v: u8| recorder.record(p, v);
    let stats = try_simulate(
        &volume,
        GradientEstimator::Cubic,
        &table,
        &projection,
        |_| {},
        Some(&mut record),
    )
    .unwrap();
    let mut out = Vec::new();
    recorder.finish(&mut out).unwrap();
    let text = String::from_utf8(out).unwrap();
    assert!(text.contains("$timescale 1ps $end") && text.contains("$enddefinitions $end"));
    assert!(text.contains("$var wire 8 ") && text.contains(" window_j1_k1_d1 $end"));
    let rising = text.lines().filter(|l| l.starts_with('#')).count();
    assert_eq!(rising as u64, 2 * stats.cycles);
    assert!(
        text.contains("#8000\n"),
        "the second rising edge is at 8 ns"
    );
}
