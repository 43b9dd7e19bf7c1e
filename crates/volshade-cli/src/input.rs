//! Turning the INPUT argument into a volume.

use anyhow::{bail, Context, Result};
use volshade_core::voxeliser::SHAPE_NAMES;
use volshade_core::{GeneratedVolume, Volume};

/// The volume an INPUT names, and the generated solid if it is one.
pub struct Input {
    pub volume: Volume,
    pub generated: Option<GeneratedVolume>,
}

/// Resolve INPUT: nothing is the paper's sphere; a solid's name (with
/// parameters) is voxelised.
pub fn load(input: Option<&str>, threads: usize) -> Result<Input> {
    let spec = input.unwrap_or("sphere");
    if !GeneratedVolume::is_spec(spec) {
        if std::path::Path::new(spec).exists() {
            bail!(
                "INPUT {spec}: file readers are not built yet; give a generated volume ({})",
                SHAPE_NAMES.join(", ")
            );
        }
        bail!(
            "INPUT {spec}: no such file, and not a generated volume (one of {}, e.g. sphere:size=64,radius=24)",
            SHAPE_NAMES.join(", ")
        );
    }
    let generated = GeneratedVolume::parse(spec).with_context(|| "INPUT")?;
    let volume = generated.voxelise(threads).context("INPUT")?;
    Ok(Input {
        volume,
        generated: Some(generated),
    })
}
