//! `volshade info`.

use crate::args::InfoArgs;
use crate::input;
use anyhow::Result;
use volshade_formats::patient_frame::PatientFrame;

pub fn run(args: InfoArgs) -> Result<()> {
    if let Some(vector) = vector_image(&args.input) {
        return describe_vector(&args, &vector);
    }
    let v = input::load_scalar(&args.input, &args.file, 1)?;
    let range = v.value_range();
    let stored_range = {
        let size = v.voxel_type.bytes();
        let mut r: Option<[f64; 2]> = None;
        for b in v.data.chunks_exact(size) {
            let x = v.voxel_type.decode_le(b);
            if x.is_finite() {
                r = Some(match r {
                    None => [x, x],
                    Some([lo, hi]) => [lo.min(x), hi.max(x)],
                });
            }
        }
        r
    };
    let window = volshade_formats::window::auto_window(&v, 0);
    // Where the voxel centres lie in the patient's RAS frame, as --cut
    // --cut-units mm and --light take positions and directions.
    let frame = match args.file.orient {
        crate::args::Orient::Auto => PatientFrame::of_assuming(&v, args.file.assume_orientation),
        crate::args::Orient::None => PatientFrame::stored(v.dims, v.spacing),
    };
    let extent = ras_extent(&frame, v.dims);
    if args.json {
        let line = serde_json::json!({
            "input": args.input,
            "format": v.format.name(),
            "dims": v.dims,
            "time_points": v.time_points,
            "type": v.voxel_type.name(),
            "spacing": v.spacing,
            "rescale": {"slope": v.rescale.slope, "intercept": v.rescale.intercept},
            "stored_range": stored_range,
            "value_range": range,
            "auto_window": window,
            "orientation": v.orientation_code(),
            "direction": v.direction,
            "origin": v.origin,
            "patient_frame": {
                "stated": frame.stated,
                "assumed": frame.assumed_code().map(|c| c.name()),
                "axes": frame.axes,
                "origin": frame.origin,
                "extent": extent,
            },
        });
        out!("{line}");
    } else {
        let [nx, ny, nz] = v.dims;
        let [sx, sy, sz] = v.spacing;
        out!("input        {}", args.input);
        out!("format       {}", v.format.name());
        out!(
            "dimensions   {nx} x {ny} x {nz}{}",
            if v.time_points > 1 {
                format!(" x {} time points", v.time_points)
            } else {
                String::new()
            }
        );
        out!("type         {}", v.voxel_type.name());
        out!("spacing      {} x {} x {} mm", mm(sx), mm(sy), mm(sz));
        if !v.rescale.is_identity() {
            out!(
                "rescale      {} * stored + {}",
                v.rescale.slope,
                v.rescale.intercept
            );
        }
        if let Some([lo, hi]) = range {
            out!("values       {lo} .. {hi}");
        }
        out!("auto window  {}:{}", window[0], window[1]);
        if v.oriented {
            out!(
                "orientation  {} (each index axis increases toward)",
                v.orientation_code()
            );
        } else {
            let code = frame
                .assumed_code()
                .map_or("the stored axes".into(), |c| c.name());
            let by = match args.file.assume_orientation {
                Some(_) => "--assume-orientation",
                None => "the format's convention; --assume-orientation CODE states another",
            };
            out!(
                "orientation  none stated: assumed {code} (each index axis increases toward; {by})"
            );
        }
        if let Err(sheared) = volshade_formats::patient_frame::check_orthogonal(&v) {
            let text = sheared.to_string();
            let why = text.split("orientation: ").nth(1).unwrap_or(&text);
            out!("geometry     {why}");
        }
        let [low, high] = extent;
        out!(
            "extent       x {}..{}, y {}..{}, z {}..{} mm (RAS, voxel centres)",
            mm(low[0]),
            mm(high[0]),
            mm(low[1]),
            mm(high[1]),
            mm(low[2]),
            mm(high[2])
        );
    }
    Ok(())
}

/// The RAS box of the voxel centres: the corners' positions, lowest and highest.
fn ras_extent(frame: &PatientFrame, dims: [usize; 3]) -> [[f64; 3]; 2] {
    let mut extent = [[f64::INFINITY; 3], [f64::NEG_INFINITY; 3]];
    for corner in 0..8 {
        let index = [0, 1, 2].map(|k| {
            if corner >> k & 1 == 1 {
                dims[k] as f64 - 1.0
            } else {
                0.0
            }
        });
        let p = frame.position_of(index);
        for k in 0..3 {
            extent[0][k] = extent[0][k].min(p[k]);
            extent[1][k] = extent[1][k].max(p[k]);
        }
    }
    extent
}

/// A length in millimetres as people write it: at most six decimals, no
/// trailing zeros (6.971781999999998 is 6.971782; 1 is 1).
fn mm(v: f64) -> String {
    let s = format!("{v:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.into()
    }
}

/// A NIfTI vector image's header (`volshade gradient`'s output), which the
/// scalar readers refuse; none for every other input.
fn vector_image(spec: &str) -> Option<volshade_formats::nifti::VectorImage> {
    let path = std::path::Path::new(spec);
    volshade_formats::nifti::compression_of(path)?;
    let store = volshade_formats::source::Store::Disk;
    volshade_formats::nifti::vector_image(&store, path)
        .ok()
        .flatten()
}

fn describe_vector(args: &InfoArgs, v: &volshade_formats::nifti::VectorImage) -> Result<()> {
    let [nx, ny, nz] = v.dims;
    let [sx, sy, sz] = v.spacing;
    let kind = v.voxel_type.map_or("unknown", |t| t.name());
    if args.json {
        let line = serde_json::json!({
            "input": args.input,
            "format": "nifti vector image",
            "dims": v.dims,
            "components": v.components,
            "type": kind,
            "spacing": v.spacing,
            "description": v.description,
        });
        println!("{line}");
        return Ok(());
    }
    println!("input        {}", args.input);
    println!(
        "format       NIfTI-1 vector image (5-D): {} components per voxel",
        v.components
    );
    println!("dimensions   {nx} x {ny} x {nz}");
    println!("type         {kind}");
    println!("spacing      {sx} x {sy} x {sz} mm");
    if !v.description.is_empty() {
        println!("description  {}", v.description);
    }
    println!("note         render, view and convert read scalar volumes, not vectors");
    Ok(())
}

#[cfg(test)]
mod tests {
    #[test]
    fn spacings_print_rounded_without_trailing_zeros() {
        assert_eq!(super::mm(6.971781999999998), "6.971782");
        assert_eq!(super::mm(1.0), "1");
        assert_eq!(super::mm(0.859375), "0.859375");
        assert_eq!(super::mm(2.5), "2.5");
        assert_eq!(super::mm(1e-7), "0");
    }
}
