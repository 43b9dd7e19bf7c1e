//! `volshade info`.

use crate::args::InfoArgs;
use crate::input;
use anyhow::Result;

pub fn run(args: InfoArgs) -> Result<()> {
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
        out!("spacing      {sx} x {sy} x {sz} mm");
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
        out!("orientation  {}", v.orientation_code());
    }
    Ok(())
}
