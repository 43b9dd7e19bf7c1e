//! `volshade gradient`.

use crate::args::GradientArgs;
use crate::input;
use anyhow::{bail, Result};
use std::time::Instant;
use volshade_core::GradientField;

pub fn run(args: GradientArgs, policy: &volshade_formats::OutputPolicy) -> Result<()> {
    if volshade_formats::nifti::compression_of(&args.output).is_none() {
        bail!(
            "-o {}: the file name must end in .nii or .nii.gz",
            args.output.display()
        );
    }
    let started = Instant::now();
    let threads = args.input.threads();
    let series = input::Series::load(args.input.input.as_deref(), &args.input.file, threads)?;
    let input = &series.first;
    let field = GradientField::compute(&input.volume, args.estimator, threads);
    // The scan's geometry, so the field overlays it voxel for voxel.
    volshade_formats::nifti::write_gradient(
        &args.output,
        &field,
        series.geometry(),
        &policy.with_inputs(&input.sources),
    )
    .map_err(|e| anyhow::anyhow!("-o: {e}"))?;
    if args.json {
        let range = |c: &[i16]| {
            [
                c.iter().min().copied().unwrap_or(0),
                c.iter().max().copied().unwrap_or(0),
            ]
        };
        let line = serde_json::json!({
            "command": "gradient",
            "output": args.output.display().to_string(),
            "dims": field.dims,
            "estimator": field.estimator.name(),
            "range": [range(&field.components[0]), range(&field.components[1]), range(&field.components[2])],
            "ms": started.elapsed().as_secs_f64() * 1e3,
        });
        out!("{line}");
    }
    Ok(())
}
