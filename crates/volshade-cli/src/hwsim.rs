//! `volshade hwsim`: the hardware model on a volume, checked against the library.

use crate::args::{HwsimArgs, Index};
use crate::input;
use anyhow::{bail, Result};
use std::time::Instant;
use volshade_core::axonometric_projection::AxonometricProjection;
use volshade_core::render::{plan, RenderSettings};
use volshade_core::{IndexFormat, ShadingTable, TableIndex};
use volshade_formats::output::PendingOutput;
use volshade_hw::{resources, timing, try_verify, vcd};

pub fn run(args: HwsimArgs, policy: &volshade_formats::OutputPolicy) -> Result<()> {
    let threads = args.input.threads();
    let mut vcd_out = match &args.vcd {
        Some(path) => {
            volshade_formats::output::check_extension(path, &[".vcd"], ".vcd")
                .map_err(|e| anyhow::anyhow!("--vcd: {e}"))?;
            Some(PendingOutput::create(path, policy).map_err(|e| anyhow::anyhow!("--vcd: {e}"))?)
        }
        None => None,
    };
    let mut table_out = match &args.write_table {
        Some(path) => {
            volshade_formats::output::check_extension(path, &[".hex"], ".hex")
                .map_err(|e| anyhow::anyhow!("--write-table: {e}"))?;
            Some(
                PendingOutput::create(path, policy)
                    .map_err(|e| anyhow::anyhow!("--write-table: {e}"))?,
            )
        }
        None => None,
    };
    let input = input::load(args.input.input.as_deref(), &args.input.file, threads)?;
    if let Some(out) = &vcd_out {
        out.refuse_inputs(&input.sources)
            .map_err(|e| anyhow::anyhow!("--vcd: {e}"))?;
    }
    let volume = &input.volume;
    let dims = volume.dims();
    if vcd_out.is_some() && volume.voxel_count() > vcd::MAX_VCD_VOXELS {
        bail!(
            "--vcd: the volume has {} voxels; waveforms are written for at most {} (try sphere:size=16)",
            volume.voxel_count(),
            vcd::MAX_VCD_VOXELS
        );
    }
    let estimator = args.estimator;
    let index = match args.index {
        Index::Msb => TableIndex::MostSignificantBits,
        Index::BlockFloat => TableIndex::BlockFloatingPoint,
        Index::Cube => TableIndex::CubeMap,
    };
    if estimator.radius() == 2 {
        return wide(&args, volume, index);
    }
    let threshold = match (args.threshold.0, input.generated) {
        (Some(t), _) => t,
        (None, Some(_)) => 128,
        (None, None) => volume.otsu_threshold(),
    };
    // The frame the hardware would render: the default view, so its table
    // and projection are the library's for the same settings.
    // The model streams the stored grid: no planes are inserted.
    let settings = RenderSettings {
        estimator,
        orientation: input.orientation,
        threshold,
        threads,
        interpolation: volshade_core::plane_interpolator::Interpolation::None,
        ..RenderSettings::default()
    };
    let frame_plan = plan(volume, &settings)?;
    let bits = table_bits(&args)?;
    let format = IndexFormat::new(bits, estimator, index)?;
    let table = ShadingTable::build(format, &frame_plan.lighting, volume.spacing(), threads);
    let projection: AxonometricProjection = frame_plan.projection;
    if let Some(mut out) = table_out.take() {
        out.refuse_inputs(&input.sources)
            .map_err(|e| anyhow::anyhow!("--write-table: {e}"))?;
        use std::io::Write as _;
        out.writer()
            .write_all(volshade_hw::rtl::table_hex(&table).as_bytes())
            .map_err(|e| out.error(e))?;
        out.commit()?;
    }

    let started = Instant::now();
    // Each refusal names the flag it is about.
    let verification =
        try_verify(volume, estimator, &table, &projection, threads).map_err(|e| match e {
            volshade_hw::HwError::UnsupportedIndex(_) => anyhow::anyhow!("--index: {e}"),
            _ => anyhow::anyhow!("--estimator: {e}"),
        })?;
    let seconds = started.elapsed().as_secs_f64();
    let stats = &verification.stats;
    let opaque = volume.voxels().iter().filter(|&&g| g >= threshold).count();

    if let Some(out) = vcd_out.as_mut() {
        let mut recorder = vcd::VcdRecorder::new(args.clock_ns);
        let mut record = |p: &volshade_hw::Pipeline<'_>, v: u8| recorder.record(p, v);
        volshade_hw::try_simulate(
            volume,
            estimator,
            &table,
            &projection,
            |_| {},
            Some(&mut record),
        )?;
        recorder.finish(out.writer()).map_err(|e| out.error(e))?;
    }
    if let Some(out) = vcd_out {
        out.commit()?;
    }

    // The Verilog against the model, clock by clock.
    let rtl = if args.rtl {
        Some(
            volshade_hw::rtl::cosimulate(volume, estimator, &table, &projection, threshold)
                .map_err(|e| anyhow::anyhow!("--rtl: {e}"))?,
        )
    } else {
        None
    };

    let t = timing::timing(dims, args.clock_ns, args.pes as usize);
    let one = timing::timing(dims, args.clock_ns, 1);
    let r = resources::resources(dims[0], dims[1], estimator, &format)?;
    let clocks_per_second = stats.cycles as f64 / seconds;
    if args.json {
        let line = serde_json::json!({
            "command": "hwsim",
            "dims": dims,
            "estimator": estimator.name(),
            "index": index.name(),
            "lut_index_bits": format.index_bits(),
            "voxels": stats.voxels,
            "opaque_voxels": opaque,
            "cycles": stats.cycles,
            "latency_cycles": stats.latency_cycles,
            "stall_cycles": stats.stall_cycles,
            "mismatches": verification.mismatches,
            "first_mismatch": verification.first_mismatch,
            "clock_ns": args.clock_ns,
            "pes": t.processing_elements,
            "cycles_per_pe": t.cycles,
            "frame_ms": t.frame_ms,
            "fps": t.fps,
            "speedup": t.fps / one.fps,
            "ns_per_voxel": t.ns_per_voxel,
            "model_clocks_per_second": clocks_per_second,
            "rtl": rtl.is_some(),
            "rtl_mismatches": rtl.as_ref().map(|c| c.mismatches),
            "rtl_first_mismatch": rtl.as_ref().and_then(|c| c.first_mismatch.as_ref().map(|m| m.to_string())),
            "rtl_outputs_compared": rtl.as_ref().map(|c| c.outputs),
            "rtl_build_seconds": rtl.as_ref().map(|c| c.build_seconds),
            "rtl_clocks_per_second": rtl.as_ref().map(|c| c.cycles as f64 / c.run_seconds),
            "resources": {
                "adders": r.triple_input_adders,
                "subtractors": r.subtractors,
                "rotation_adders": r.rotation_adders,
                "shifters": r.shifters,
                "register_bits": r.register_bits,
                "plane_buffer_bits": r.plane_buffer_bits,
                "lut_bits": r.lut_bits,
            },
        });
        out!("{line}");
    } else {
        let [nx, ny, nz] = dims;
        out!(
            "volume          {nx} x {ny} x {nz} = {} voxels ({} estimator, {}-bit {} table)",
            stats.voxels,
            estimator.name(),
            format.index_bits(),
            index.name()
        );
        out!(
            "bit-exact       {} mismatches against volshade-core",
            verification.mismatches
        );
        out!(
            "cycles          {} ({} latency, {} stalls)",
            stats.cycles,
            stats.latency_cycles,
            stats.stall_cycles
        );
        out!(
            "timing          {} PE at {} ns: {:.3} ms a frame, {:.2} fps ({:.2}x one PE)",
            t.processing_elements,
            args.clock_ns,
            t.frame_ms,
            t.fps,
            t.fps / one.fps
        );
        out!("resources       {} triple input adders, {} subtractors, {} register bits, {} plane-buffer bits, {} table bits", r.triple_input_adders, r.subtractors, r.register_bits, r.plane_buffer_bits, r.lut_bits);
        out!(
            "model speed     {:.1} million clocks a second",
            clocks_per_second / 1e6
        );
        if let Some(c) = &rtl {
            out!(
                "RTL             {} mismatches over {} clocks ({} outputs; Verilator, {:.1} million clocks a second, build {:.1} s){}",
                c.mismatches,
                c.cycles,
                c.outputs,
                c.cycles as f64 / c.run_seconds / 1e6,
                c.build_seconds,
                c.first_mismatch.as_ref().map(|m| format!("; first at {m}")).unwrap_or_default()
            );
        }
    }
    if let Some(m) = rtl.as_ref().and_then(|c| c.first_mismatch.as_ref()) {
        bail!("--rtl: the RTL differs from the model: {m}");
    }
    if verification.mismatches > 0 {
        bail!(
            "the model differs from the library at {} voxels (first at stream index {:?})",
            verification.mismatches,
            verification.first_mismatch
        );
    }
    Ok(())
}

/// The 5×5×5 gradient calculator on a volume: its gradients against the
/// library's, its clocks, and its resources beside the cubic window's.
fn wide(args: &HwsimArgs, volume: &volshade_core::Volume, index: TableIndex) -> Result<()> {
    use volshade_hw::wide_gradient_calculator::{verify_wide, WideWidths};
    let estimator = args.estimator;
    for (given, flag) in [
        (args.vcd.is_some(), "--vcd"),
        (args.write_table.is_some(), "--write-table"),
    ] {
        if given {
            bail!("{flag}: the 5×5×5 gradient calculator ({estimator}) is a unit of its own, not yet inside the whole element's RTL (volshade_pe); use a 3×3×3 estimator (central, cubic)");
        }
    }
    let threads = args.input.threads();
    let dims = volume.dims();
    let bits = table_bits(args)?;
    let format = IndexFormat::new(bits, estimator, index)?;
    let started = Instant::now();
    let v =
        verify_wide(volume, estimator, threads).map_err(|e| anyhow::anyhow!("--estimator: {e}"))?;
    let seconds = started.elapsed().as_secs_f64();
    // The Verilog of the 5×5×5 calculator against the model, clock by clock.
    let rtl = if args.rtl {
        Some(
            volshade_hw::rtl::cosimulate_wide(volume, estimator)
                .map_err(|e| anyhow::anyhow!("--rtl: {e}"))?,
        )
    } else {
        None
    };
    let r = resources::wide_resources(dims[0], dims[1], estimator, &format)?;
    let cubic = volshade_core::GradientEstimator::Cubic;
    let c = resources::resources(
        dims[0],
        dims[1],
        cubic,
        &IndexFormat::new(bits, cubic, index)?,
    )?;
    let w = WideWidths::of(estimator).expect("a separable estimator");
    // One gradient a clock, then the table index and the shade (two stages).
    let cycles = v.cycles + 2;
    let pes = args.pes as u64;
    let frame_ms = (v.voxels.div_ceil(pes) + v.latency_cycles + 2) as f64 * args.clock_ns * 1e-6;
    if args.json {
        out!(
            "{}",
            serde_json::json!({
                "command": "hwsim", "dims": dims, "estimator": estimator.name(), "window": 5,
                "index": index.name(), "lut_index_bits": format.index_bits(),
                "voxels": v.voxels, "cycles": cycles, "latency_cycles": v.latency_cycles + 2,
                "mismatches": v.mismatches, "first_mismatch": v.first_mismatch,
                "clock_ns": args.clock_ns, "pes": pes, "frame_ms": frame_ms, "fps": 1e3 / frame_ms,
                "widths": {"sz": w.sz, "dz": w.dz, "sz_sy": w.sz_sy, "dz_sy": w.dz_sy, "sz_dy": w.sz_dy, "exact": w.exact, "output": w.output},
                "resources": {
                    "adders": r.adders, "constant_multipliers": r.constant_multipliers,
                    "multiplier_adders": r.multiplier_adders, "shifters": r.shifters,
                    "register_bits": r.register_bits, "plane_buffer_bits": r.plane_buffer_bits, "lut_bits": r.lut_bits,
                },
                "cubic_resources": {
                    "adders": c.triple_input_adders, "subtractors": c.subtractors,
                    "register_bits": c.register_bits, "plane_buffer_bits": c.plane_buffer_bits,
                },
                "model_clocks_per_second": cycles as f64 / seconds,
                "rtl": rtl.is_some(),
                "rtl_mismatches": rtl.as_ref().map(|c| c.mismatches),
                "rtl_first_mismatch": rtl.as_ref().and_then(|c| c.first_mismatch.as_ref().map(|m| m.to_string())),
                "rtl_outputs_compared": rtl.as_ref().map(|c| c.outputs),
            })
        );
        return wide_verdict(v.mismatches, rtl.as_ref());
    }
    let [nx, ny, nz] = dims;
    out!("volume          {nx} x {ny} x {nz} = {} voxels ({estimator} estimator, 5x5x5 window, {}-bit {} table)", v.voxels, format.index_bits(), index.name());
    out!(
        "bit-exact       {} mismatches against volshade-core (gradients)",
        v.mismatches
    );
    out!(
        "cycles          {cycles} ({} latency, 0 stalls)",
        v.latency_cycles + 2
    );
    out!(
        "timing          {pes} PE at {} ns: {frame_ms:.3} ms a frame, {:.2} fps",
        args.clock_ns,
        1e3 / frame_ms
    );
    out!(
        "widths          Sz {} / Dz {} / SzSy {} / DzSy {} / SzDy {} / exact {} -> output {} bits",
        w.sz,
        w.dz,
        w.sz_sy,
        w.dz_sy,
        w.sz_dy,
        w.exact,
        w.output
    );
    out!("resources       {} adders, {} constant multipliers ({} adders inside), {} register bits, {} plane-buffer bits, {} table bits", r.adders, r.constant_multipliers, r.multiplier_adders, r.register_bits, r.plane_buffer_bits, r.lut_bits);
    out!("cubic (3x3x3)   {} triple input adders, {} subtractors, {} register bits, {} plane-buffer bits", c.triple_input_adders, c.subtractors, c.register_bits, c.plane_buffer_bits);
    out!(
        "model speed     {:.1} million clocks a second",
        cycles as f64 / seconds / 1e6
    );
    if let Some(c) = &rtl {
        out!(
            "RTL             {} mismatches over {} clocks ({} gradients; Verilator, build {:.1} s)",
            c.mismatches,
            c.cycles,
            c.outputs,
            c.build_seconds
        );
    }
    wide_verdict(v.mismatches, rtl.as_ref())
}

/// A mismatch of the model or the RTL is a failure, with its first place.
fn wide_verdict(mismatches: u64, rtl: Option<&volshade_hw::rtl::Cosimulation>) -> Result<()> {
    if mismatches > 0 {
        bail!("the 5×5×5 model differs from volshade-core at {mismatches} voxels");
    }
    if let Some(m) = rtl.and_then(|c| c.first_mismatch.as_ref()) {
        bail!("--rtl: the RTL differs from the model: {m}");
    }
    Ok(())
}

/// Bits per component of the table the hardware reads: `--lut-bits`, or
/// `--lut` index bits / 3, or 7 (a 21-bit table); `--lut off` is refused.
fn table_bits(args: &HwsimArgs) -> Result<u32> {
    Ok(match (args.lut_bits, args.lut) {
        (Some(b), _) => b,
        (None, Some(0)) => bail!("--lut off: the hardware reads a shading table; give 9..=24 index bits (off is for render)"),
        (None, Some(n)) => n / 3,
        (None, None) => 7,
    })
}
