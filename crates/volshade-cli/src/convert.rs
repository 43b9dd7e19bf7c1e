//! `volshade convert`.

use crate::args::ConvertArgs;
use crate::input;
use anyhow::Result;
use std::path::Path;
use volshade_formats::{ScalarVolume, VoxelType};

pub fn run(args: ConvertArgs, policy: &volshade_formats::OutputPolicy) -> Result<()> {
    volshade_formats::read::check_save_name(&args.output)
        .map_err(|e| anyhow::anyhow!("-o: {e}"))?;
    if !args.grey && matches!(args.file.window, volshade_formats::Window::Range { .. }) {
        anyhow::bail!(
            "--window: convert writes the stored samples unless --grey is given; add --grey to write the windowed 8-bit values"
        );
    }
    if !args.grey && args.file.time != 0 {
        anyhow::bail!(
            "--time: convert writes every time point unless --grey is given; add --grey to write the windowed 8-bit values of one"
        );
    }
    let v = input::load_scalar(&args.input, &args.file, 1)?;
    let policy = policy.with_inputs(&v.sources);
    let out = if args.grey {
        let (grey, _) = volshade_formats::window::to_grey(
            Path::new(&args.input),
            &v,
            args.file.time,
            args.file.window,
        )?;
        ScalarVolume {
            time_points: 1,
            voxel_type: VoxelType::U8,
            data: grey.voxels().to_vec(),
            rescale: volshade_formats::Rescale::IDENTITY,
            colour: None,
            ..v
        }
    } else {
        v
    };
    let nifti = volshade_formats::nifti::compression_of(&args.output).is_some()
        || volshade_formats::output::lower_file_name(&args.output).contains(".hdr")
        || volshade_formats::output::lower_file_name(&args.output).contains(".img");
    if out.colour.is_some() && !(nifti && out.voxel_type == VoxelType::U8) {
        eprintln!(
            "note: {}: one sample a voxel is written, the colour image's luminance (8-bit colour is kept in NIfTI as RGB24)",
            args.output.display()
        );
    }
    volshade_formats::save(&args.output, &out, &policy).map_err(|e| anyhow::anyhow!("-o: {e}"))?;
    Ok(())
}
