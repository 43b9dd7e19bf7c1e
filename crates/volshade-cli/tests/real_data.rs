//! The real program on the real scans in ../shared/data (through
//! VOLSHADE_DATA, set by .ci/run). Each test is `#[ignore]`d with what it
//! needs (the data, a display, Verilator), so a run without them reports
//! them as not run; `--run-ignored all` runs them and fails on a missing need.

use std::path::{Path, PathBuf};
use std::process::Command;

fn data() -> PathBuf {
    volshade_formats::test_data_dir()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("volshade-real-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn volshade(args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8(o.stdout).unwrap()
}

/// Rendered image as rows of covered flags.
fn silhouette(path: &Path) -> (usize, usize, Vec<bool>) {
    let (w, h, pixels) = volshade_formats::png::read_grey(path).unwrap();
    (w, h, pixels.iter().map(|&p| p > 0).collect())
}

/// Bounding box (x0, y0, x1, y1) of the non-background pixels.
fn bounds(w: usize, h: usize, covered: &[bool]) -> Option<(usize, usize, usize, usize)> {
    let mut b: Option<(usize, usize, usize, usize)> = None;
    for y in 0..h {
        for x in 0..w {
            if covered[x + w * y] {
                b = Some(match b {
                    None => (x, y, x, y),
                    Some((x0, y0, x1, y1)) => (x0.min(x), y0.min(y), x1.max(x), y1.max(y)),
                });
            }
        }
    }
    b
}

/// (file, index extents in mm as rendered with --orient none at rotation 0: x and y).
const FILES: &[(&str, [f64; 2])] = &[
    ("mrbrain-small/brainsmall.den", [128.0, 128.0]),
    ("mrbrain-small/mrbrain-small.mhd", [256.0, 256.0]),
    ("ct-head/ct-head.nhdr", [245.0, 245.0]),
    ("colin27/ch2.nii.gz", [181.0, 217.0]),
    ("mr-dicom-series", [220.0, 220.0]),
    ("fmri-4d/example4d.nii.gz", [256.0, 192.0]),
    ("aniso-brain/aniso_vox.nii.gz", [232.0, 232.0]),
    ("cardiac-cine/explicit_little.dcm", [256.0, 256.0]),
];

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn every_scan_renders_non_empty_at_its_physical_proportions() {
    let dir = data();
    for (file, [ex, ey]) in FILES {
        let input = dir.join(file);
        let input = input.to_str().unwrap();
        let out = scratch("shape.png");
        // Threshold 0: every voxel is opaque, so the silhouette is the grid's box.
        volshade(&[
            "render",
            input,
            "--orient",
            "none",
            "--threshold",
            "0",
            "--size",
            "300x300",
            "-o",
            out.to_str().unwrap(),
        ]);
        let (w, h, c) = silhouette(&out);
        let (x0, y0, x1, y1) = bounds(w, h, &c).unwrap_or_else(|| panic!("{file}: empty"));
        let ratio = (x1 - x0 + 1) as f64 / (y1 - y0 + 1) as f64;
        assert!(
            (ratio / (ex / ey) - 1.0).abs() < 0.05,
            "{file}: aspect {ratio:.3}, expected {:.3}",
            ex / ey
        );
        // The default render shows a surface.
        let json = volshade(&[
            "render",
            input,
            "--size",
            "200x200",
            "-o",
            out.to_str().unwrap(),
            "--json",
        ]);
        let v: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert!(
            v["pixels_covered"].as_u64().unwrap() > 1000,
            "{file}: {json}"
        );
    }
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn a_side_view_of_the_ct_shows_its_thick_slices() {
    let dir = data();
    let input = dir.join("ct-head/ct-head.nhdr");
    let out = scratch("ct-side.png");
    volshade(&[
        "render",
        input.to_str().unwrap(),
        "--threshold",
        "0",
        "--orient",
        "none",
        "--rotate",
        "0,90,0",
        "--size",
        "300x300",
        "-o",
        out.to_str().unwrap(),
    ]);
    let (w, h, c) = silhouette(&out);
    let (x0, y0, x1, y1) = bounds(w, h, &c).unwrap();
    // Seen along x: horizontal is z (108 × 1.5 = 162 mm), vertical y (245 mm).
    let ratio = (x1 - x0 + 1) as f64 / (y1 - y0 + 1) as f64;
    assert!((ratio / (162.0 / 245.0) - 1.0).abs() < 0.05, "{ratio}");
}

/// Width of the silhouette in the row `fraction` of the way down it.
fn width_at(w: usize, h: usize, c: &[bool], fraction: f64) -> usize {
    let (_, y0, _, y1) = bounds(w, h, c).unwrap();
    let y = y0 + ((y1 - y0) as f64 * fraction) as usize;
    let row: Vec<usize> = (0..w).filter(|&x| c[x + w * y]).collect();
    row.last().unwrap() - row.first().unwrap() + 1
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn the_mri_and_ct_heads_stand_upright_in_a_frontal_view() {
    let dir = data();
    // Colin27 states its orientation: rotation 0 is frontal and upright.
    // The CT's NRRD header states none: it is taken as RAS, which shows its
    // broad side, the face, upright with no flags.
    for (file, extra) in [
        ("colin27/ch2.nii.gz", vec!["--threshold", "60"]),
        ("ct-head/ct-head.nhdr", vec!["--window", "skin"]),
    ] {
        let out = scratch("front.png");
        let input = dir.join(file);
        let mut args = vec![
            "render",
            input.to_str().unwrap(),
            "--size",
            "300x300",
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend(extra);
        volshade(&args);
        let (w, h, c) = silhouette(&out);
        // The crown of the head is a dome: narrow near the top of the
        // silhouette, wide where the volume cuts the face or neck below.
        let (top, bottom) = (width_at(w, h, &c, 0.04), width_at(w, h, &c, 0.96));
        assert!(
            (top as f64) < 0.85 * bottom as f64,
            "{file}: width {top} near the top, {bottom} near the bottom: not upright"
        );
    }
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn convert_round_trips_real_scans_through_every_format() {
    let dir = data();
    for file in [
        "ct-head/ct-head.nhdr",
        "fmri-4d/example4d.nii.gz",
        "mr-dicom-series",
    ] {
        let input = dir.join(file);
        let reference = volshade_formats::open(&input, &Default::default()).unwrap();
        for ext in ["nii.gz", "nrrd", "nhdr", "mha", "mhd"] {
            let out = scratch(&format!("converted.{ext}"));
            volshade(&[
                "convert",
                input.to_str().unwrap(),
                "-o",
                out.to_str().unwrap(),
            ]);
            let back = volshade_formats::open(&out, &Default::default()).unwrap();
            assert_eq!(
                (back.dims, back.time_points),
                (reference.dims, reference.time_points),
                "{file} → {ext}"
            );
            let a: Vec<f64> = reference
                .physical_values(reference.time_points - 1)
                .collect();
            let b: Vec<f64> = back.physical_values(back.time_points - 1).collect();
            assert_eq!(a, b, "{file} → {ext}: values differ");
            for k in 0..3 {
                assert!(
                    (back.spacing[k] - reference.spacing[k]).abs() < 1e-5,
                    "{file} → {ext}: spacing"
                );
            }
            assert_eq!(
                back.orientation_code(),
                reference.orientation_code(),
                "{file} → {ext}"
            );
        }
    }
    // info --json reports what the README table says.
    let json = volshade(&[
        "info",
        dir.join("ct-head/ct-head.nhdr").to_str().unwrap(),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["dims"], serde_json::json!([256, 256, 108]));
    assert_eq!(v["type"], "i16");
    assert_eq!(v["value_range"], serde_json::json!([-1024.0, 2986.0]));
    assert_eq!(v["time_points"], 1);
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn the_hardware_model_is_bit_exact_on_the_real_scans() {
    let dir = data();
    for (file, extra) in [
        ("mrbrain-small/mrbrain-small.mhd", vec![]),
        (
            "ct-head/ct-head.nhdr",
            vec!["--index", "block-float", "--lut-bits", "7"],
        ),
        ("mr-dicom-series", vec!["--estimator", "central"]),
    ] {
        let input = dir.join(file);
        let mut args = vec!["hwsim", input.to_str().unwrap(), "--json"];
        args.extend(extra);
        let v: serde_json::Value = serde_json::from_str(&volshade(&args)).unwrap();
        assert_eq!(v["mismatches"], 0, "{file}");
        assert_eq!(v["stall_cycles"], 0, "{file}");
    }
}

/// The Verilog on a real scan: the MRI head through the RTL under Verilator,
/// every output compared with the model on every clock.
#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data) and Verilator (apt-get install verilator); run with --run-ignored all"]
#[test]
fn the_rtl_equals_the_model_on_a_real_scan() {
    let dir = data();
    assert!(
        Command::new("verilator").arg("--version").output().is_ok(),
        "this test needs Verilator (apt-get install verilator)"
    );
    for (file, extra) in [
        (
            "mrbrain-small/mrbrain-small.mhd",
            vec!["--index", "block-float"],
        ),
        ("mr-dicom-series", vec!["--estimator", "central"]),
    ] {
        let input = dir.join(file);
        let mut args = vec!["hwsim", input.to_str().unwrap(), "--rtl", "--json"];
        args.extend(extra);
        let v: serde_json::Value = serde_json::from_str(&volshade(&args)).unwrap();
        assert_eq!(
            v["rtl_mismatches"], 0,
            "{file}: {}",
            v["rtl_first_mismatch"]
        );
        assert_eq!(v["rtl_outputs_compared"], v["voxels"], "{file}");
    }
}

/// Total variation per covered pixel: the mean absolute difference between
/// neighbouring covered pixels. Lower is smoother.
fn roughness(path: &Path) -> f64 {
    let (w, h, p) = volshade_formats::png::read_grey(path).unwrap();
    let (mut sum, mut n) = (0.0, 0usize);
    for y in 0..h {
        for x in 0..w {
            let i = x + w * y;
            if p[i] == 0 {
                continue;
            }
            n += 1;
            for j in [(x + 1 < w).then(|| i + 1), (y + 1 < h).then(|| i + w)]
                .into_iter()
                .flatten()
            {
                if p[j] > 0 {
                    sum += (p[i] as f64 - p[j] as f64).abs();
                }
            }
        }
    }
    sum / n as f64
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn figures_7_and_8_cubic_shading_is_smoother_on_the_mri_head() {
    let dir = data();
    let input = dir.join("mrbrain-small/mrbrain-small.mhd");
    let mut r = Vec::new();
    for (estimator, name) in [("central", "figure7.png"), ("cubic", "figure8.png")] {
        let out = scratch(name);
        volshade(&[
            "render",
            input.to_str().unwrap(),
            "--estimator",
            estimator,
            "--lut",
            "21",
            "--index",
            "msb",
            "--specular",
            "0",
            "--zoom",
            "3",
            "-o",
            out.to_str().unwrap(),
        ]);
        r.push(roughness(&out));
    }
    assert!(
        r[1] < 0.95 * r[0],
        "cubic {:.2} vs gradient {:.2}",
        r[1],
        r[0]
    );
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn figure_9_a_cut_away_shows_the_original_scan() {
    let dir = data();
    let input = dir.join("mrbrain-small/mrbrain-small.mhd");
    let out = scratch("figure9.png");
    let volume = volshade_formats::open(&input, &Default::default()).unwrap();
    volshade(&[
        "render",
        input.to_str().unwrap(),
        "--cut",
        "box:0,0,0,63,63,41",
        "--cut-floor",
        "25",
        "--threshold",
        "40",
        "--orient",
        "none",
        "--rotate",
        "20,-35,0",
        "--zoom",
        "3",
        "-o",
        out.to_str().unwrap(),
    ]);
    let (_, _, pixels) = volshade_formats::png::read_grey(&out).unwrap();
    // Shaded surfaces and the scan's own grey values both appear: many
    // distinct values, and plenty of pixels darker than any lit surface of
    // this head would be but brighter than the cut floor.
    let distinct: std::collections::BTreeSet<u8> =
        pixels.iter().copied().filter(|&p| p > 0).collect();
    assert!(distinct.len() > 100, "{}", distinct.len());
    assert!(volume.value_range().unwrap()[1] > 150.0);
}

/// The X display for viewer tests (see the same helper in tests/cli.rs).
fn display() -> String {
    match std::env::var("DISPLAY") {
        Ok(d) if !d.is_empty() => d,
        _ => panic!("this test needs an X display: start Xvfb and set DISPLAY"),
    }
}

/// Run `volshade view` with a script; the screenshot records it prints.
fn view(display: &str, args: &[&str], script: &str, name: &str) -> Vec<serde_json::Value> {
    let path = scratch(name);
    std::fs::write(&path, script).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .arg("view")
        .args(args)
        .args(["--script", path.to_str().unwrap()])
        .env("DISPLAY", display)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8(o.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// `volshade render INPUT` with a screenshot's `render_args`, read back;
/// `replace` holds flag-value pairs that take the place of the same flags
/// there.
fn render_like(
    input: &str,
    shot: &serde_json::Value,
    replace: &[&str],
    name: &str,
) -> (usize, usize, Vec<u8>) {
    let out = scratch(name);
    let mut args: Vec<String> = vec!["render".into(), input.into()];
    args.extend(replace.iter().map(|a| a.to_string()));
    let given: Vec<String> = shot["render_args"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a.as_str().unwrap().to_string())
        .collect();
    let mut k = 0;
    while k < given.len() {
        // Flags with a value come in pairs; --shadows stands alone.
        let pair = given[k] != "--shadows";
        if !replace.contains(&given[k].as_str()) {
            args.push(given[k].clone());
            if pair {
                args.push(given[k + 1].clone());
            }
        }
        k += if pair { 2 } else { 1 };
    }
    args.extend(["-o".into(), out.to_str().unwrap().into()]);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    volshade(&args);
    volshade_formats::png::read_grey(&out).unwrap()
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data) and an X display (DISPLAY, Xvfb in CI); run with --run-ignored all"]
#[test]
fn the_viewer_on_the_largest_scan_follows_a_scripted_drag_and_keys_like_render() {
    let (dir, display) = (data(), display());
    let input = dir.join("ct-head/ct-head.nhdr");
    let input = input.to_str().unwrap();
    let (start, turned) = (scratch("ct-view-0.png"), scratch("ct-view-1.png"));
    let shots = view(
        &display,
        &[input, "--size", "320x320", "--window", "bone"],
        &format!(
            "screenshot {}\ndrag -80 0\nkey 1\nkey 4\nkey s\nkey c\nkey ]\nkey .\nscreenshot {}\n",
            start.display(),
            turned.display()
        ),
        "ct.script",
    );
    assert_eq!(shots.len(), 2);
    let s = &shots[1];
    assert_eq!(s["rotate"], serde_json::json!([0.0, -40.0, 0.0]));
    assert_eq!(s["axis_lights"], serde_json::json!(["+x", "-y"]));
    assert!(s["shadows"].as_bool().unwrap() && s["cut_active"].as_bool().unwrap());
    // bone is 300:1500; wider is 1500 wide about 900, then up by 5 % of that.
    assert_eq!(s["window"], serde_json::json!([225.0, 1725.0]));
    // The corner cut of the `c` key is the octant at the origin, up to the
    // middle voxel, named so that render can draw it.
    let dims = volshade_formats::open(Path::new(input), &Default::default())
        .unwrap()
        .dims;
    let mid: Vec<String> = dims
        .iter()
        .map(|&d| format!("{}", (d as f64 - 1.0) / 2.0))
        .collect();
    assert_eq!(
        s["cuts"],
        serde_json::json!([format!("box:-1,-1,-1,{}", mid.join(","))])
    );
    let grey = |p: &Path| volshade_formats::png::read_grey(p).unwrap();
    let (a, b) = (grey(&start), grey(&turned));
    let changed = a.2.iter().zip(&b.2).filter(|(x, y)| x != y).count();
    assert!(changed > a.2.len() / 20, "{changed} pixels changed");
    // Both screenshots are `render` with the flags they name.
    assert_eq!(b, render_like(input, s, &[], "ct-render-1.png"));
    assert_eq!(a, render_like(input, &shots[0], &[], "ct-render-0.png"));
    // And the first is render's defaults but for the viewer's fit.
    let out0 = scratch("ct-render-0-plain.png");
    volshade(&[
        "render",
        input,
        "--size",
        "320x320",
        "--window",
        "bone",
        "--fit",
        "every-view",
        "-o",
        out0.to_str().unwrap(),
    ]);
    assert_eq!(a, grey(&out0));
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data) and an X display (DISPLAY, Xvfb in CI); run with --run-ignored all"]
#[test]
fn the_viewer_plays_a_4d_series_each_time_point_through_the_pipeline() {
    let (dir, display) = (data(), display());
    let input = dir.join("fmri-4d/example4d.nii.gz");
    let input = input.to_str().unwrap();
    let (t1, played) = (scratch("fmri-t1.png"), scratch("fmri-played.png"));
    let shots = view(
        &display,
        &[
            input, "--size", "256x192", "--window", "0:729", "--fps", "20",
        ],
        &format!(
            "key right\nkey a\nkey w\nscreenshot {}\nkey space\nwait 400\nkey space\nscreenshot {}\n",
            t1.display(),
            played.display()
        ),
        "fmri.script",
    );
    assert_eq!(shots[0]["time"], 1);
    // The light keys made a light in the picture's terms, named as a flag.
    assert!(
        shots[0]["light"].as_str().unwrap().starts_with("view:"),
        "{}",
        shots[0]["light"]
    );
    let grey = |p: &Path| volshade_formats::png::read_grey(p).unwrap();
    for (k, (shot, path)) in shots.iter().zip([&t1, &played]).enumerate() {
        let t = shot["time"].as_u64().unwrap();
        assert!(t < 2);
        assert_eq!(
            grey(path),
            render_like(input, shot, &[], &format!("fmri-render-{k}.png")),
            "time point {t}"
        );
    }
    // Time point 1 is not time point 0 drawn again.
    let t0 = render_like(input, &shots[0], &["--time", "0"], "fmri-t0.png");
    assert_ne!(grey(&t1).2, t0.2, "time points 0 and 1 differ");
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn animate_writes_the_time_points_of_a_4d_series() {
    let dir = data();
    let input = dir.join("fmri-4d/example4d.nii.gz");
    let input = input.to_str().unwrap();
    let out = scratch("fmri.png");
    let line = volshade(&[
        "animate",
        input,
        "--size",
        "128x96",
        "--window",
        "0:729",
        "--framing",
        "volume",
        "-o",
        out.to_str().unwrap(),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
    assert_eq!(
        (v["frames"].as_u64(), v["time_points"].as_u64()),
        (Some(2), Some(2))
    );
    let file = std::fs::File::open(&out).unwrap();
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    assert_eq!(reader.info().animation_control.unwrap().num_frames, 2);
    let mut buffer = vec![0; reader.output_buffer_size().unwrap()];
    for t in 0..2 {
        let info = reader.next_frame(&mut buffer).unwrap();
        let still = scratch(&format!("fmri-still-{t}.png"));
        volshade(&[
            "render",
            input,
            "--size",
            "128x96",
            "--window",
            "0:729",
            "--time",
            &t.to_string(),
            "--threshold",
            &v_threshold(input),
            // A turntable's framing: the first time point's box, every view's
            // scale. The box of time point 0 and 1 differ, so frame the volume.
            "--framing",
            "volume",
            "--fit",
            "every-view",
            "-o",
            still.to_str().unwrap(),
        ]);
        assert_eq!(
            &buffer[..info.buffer_size()],
            &volshade_formats::png::read_grey(&still).unwrap().2[..],
            "time point {t}"
        );
    }
}

/// The automatic threshold of time point 0 (animations and the viewer keep it for every time point).
fn v_threshold(input: &str) -> String {
    let line = volshade(&[
        "render",
        input,
        "--size",
        "8x8",
        "--window",
        "0:729",
        "-o",
        scratch("threshold.png").to_str().unwrap(),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
    v["threshold"].to_string()
}

/// The thick-slice DICOM series (0.86 × 0.86 × 7 mm) is drawn at its
/// in-plane resolution: planes are inserted along z (8 a slice), so the
/// base image is more than four times as wide as the stored grid allows.
#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn the_thick_slice_dicom_series_renders_at_its_in_plane_resolution() {
    let dir = data();
    let input = dir.join("mr-dicom-series");
    let frame = |interpolate: &str| -> serde_json::Value {
        let out = scratch(&format!("dicom-{interpolate}.png"));
        let args = [
            "render",
            input.to_str().unwrap(),
            "--interpolate",
            interpolate,
            "--json",
            "-o",
            out.to_str().unwrap(),
        ];
        serde_json::from_str(volshade(&args).trim()).unwrap()
    };
    let (linear, none) = (frame("linear"), frame("none"));
    let width = |v: &serde_json::Value| v["base_image"][0].as_u64().unwrap();
    assert!(
        width(&linear) >= 4 * width(&none),
        "{} against {}",
        width(&linear),
        width(&none)
    );
    assert_eq!(
        (&linear["interpolation"], &none["interpolation"]),
        (&"linear".into(), &"none".into())
    );
    assert_eq!(linear["interpolated"]["axis"], "z");
    assert_eq!(linear["interpolated"]["planes_per_slice"], 8);
    assert!(none["interpolated"].is_null());
    let pixel = |v: &serde_json::Value| v["base_pixel_mm"].as_f64().unwrap();
    assert!(
        pixel(&none) >= 4.0 * pixel(&linear),
        "{} mm against {} mm",
        pixel(&none),
        pixel(&linear)
    );
    // A golden render: the series as the README shows it, small. Bless a
    // deliberate change with VOLSHADE_BLESS=1 and look at the picture.
    let out = scratch("dicom-golden.png");
    volshade(&[
        "render",
        input.to_str().unwrap(),
        "--size",
        "128x128",
        "--threads",
        "3",
        "-o",
        out.to_str().unwrap(),
    ]);
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/dicom_series.png");
    if std::env::var_os("VOLSHADE_BLESS").is_some() {
        std::fs::copy(&out, &golden).unwrap();
    }
    let want = volshade_formats::png::read_grey(&golden)
        .unwrap_or_else(|e| panic!("{e}; regenerate with VOLSHADE_BLESS=1"));
    let got = volshade_formats::png::read_grey(&out).unwrap();
    let differing = got.2.iter().zip(&want.2).filter(|(a, b)| a != b).count();
    assert!(
        got == want,
        "{differing} pixels differ from the golden render"
    );
}

/// The sform rows (srow_x, srow_y, srow_z) and sform_code of a NIfTI-1 file.
fn sform(path: &Path) -> ([f32; 12], i16) {
    let mut bytes = std::fs::read(path).unwrap();
    if path.extension().is_some_and(|e| e == "gz") {
        let mut inflated = Vec::new();
        use std::io::Read as _;
        flate2::read::GzDecoder::new(&bytes[..])
            .read_to_end(&mut inflated)
            .unwrap();
        bytes = inflated;
    }
    let f = |at: usize| f32::from_le_bytes(bytes[at..at + 4].try_into().unwrap());
    let rows = std::array::from_fn(|k| f(280 + 4 * k));
    (rows, i16::from_le_bytes([bytes[254], bytes[255]]))
}

/// `gradient` and `convert` of an oriented scan overlay the scan: the sform
/// is the scan's, with its code (colin27's own header; the DICOM series'
/// as `convert` writes it).
#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn the_gradient_of_an_oriented_scan_keeps_its_geometry() {
    let dir = data();
    let close = |a: [f32; 12], b: [f32; 12]| a.iter().zip(&b).all(|(p, q)| (p - q).abs() <= 1e-4);
    let colin = dir.join("colin27/ch2.nii.gz");
    let g = scratch("colin-gradient.nii");
    volshade(&[
        "gradient",
        colin.to_str().unwrap(),
        "-o",
        g.to_str().unwrap(),
    ]);
    let ((got, code), (want, colin_code)) = (sform(&g), sform(&colin));
    assert!(close(got, want), "{got:?} against {want:?}");
    // Colin27's coordinates are MNI-152 (sform_code 4): convert and
    // gradient say so too, rather than "scanner" (1).
    assert_eq!((colin_code, code), (4, 4));
    let c = scratch("colin.nii");
    volshade(&[
        "convert",
        colin.to_str().unwrap(),
        "-o",
        c.to_str().unwrap(),
    ]);
    assert_eq!(sform(&c).1, 4);
    assert!(close(sform(&c).0, want));
    let dicom = dir.join("mr-dicom-series");
    let (g, c) = (scratch("dicom-gradient.nii"), scratch("dicom.nii"));
    volshade(&[
        "gradient",
        dicom.to_str().unwrap(),
        "-o",
        g.to_str().unwrap(),
    ]);
    volshade(&[
        "convert",
        dicom.to_str().unwrap(),
        "-o",
        c.to_str().unwrap(),
    ]);
    let ((got, code), (want, _)) = (sform(&g), sform(&c));
    assert!(code > 0 && close(got, want), "{got:?} against {want:?}");
    // An unoriented scan stays unoriented.
    let ct = dir.join("ct-head/ct-head.nhdr");
    let g = scratch("ct-gradient.nii");
    volshade(&["gradient", ct.to_str().unwrap(), "-o", g.to_str().unwrap()]);
    assert_eq!(sform(&g).1, 0);
}

/// Mean grey value of the covered pixels of a render.
fn mean_shade(path: &Path) -> f64 {
    let (_, _, pixels) = volshade_formats::png::read_grey(path).unwrap();
    let lit: Vec<f64> = pixels
        .iter()
        .filter(|&&p| p > 0)
        .map(|&p| p as f64)
        .collect();
    lit.iter().sum::<f64>() / lit.len() as f64
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn axis_lights_named_in_patient_terms_light_the_face_not_the_back() {
    let dir = data();
    // colin27 is stored RAS (anterior is +y); the DICOM series is stored
    // LPS with a tilt (anterior is nearest -y); the CT states nothing and
    // is taken as RAS. Lit from the front, the face is bright and the back
    // of the head, seen from behind, has only the ambient term.
    for (file, extra) in [
        ("colin27/ch2.nii.gz", vec!["--threshold", "60"]),
        ("mr-dicom-series", vec![]),
        ("ct-head/ct-head.nhdr", vec!["--window", "skin"]),
    ] {
        let input = dir.join(file);
        let shade = |view: &str| {
            let out = scratch(&format!("lit-{view}.png"));
            let mut args = vec![
                "render",
                input.to_str().unwrap(),
                "--size",
                "200x200",
                "--axis-lights",
                "anterior",
                "--view",
                view,
                "-o",
                out.to_str().unwrap(),
            ];
            args.extend(extra.iter().copied());
            volshade(&args);
            mean_shade(&out)
        };
        let (face, back) = (shade("anterior"), shade("posterior"));
        assert!(
            face > back + 60.0,
            "{file}: face {face:.1} against the back of the head {back:.1}"
        );
    }
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn a_cut_in_mm_equals_the_same_cut_in_voxels() {
    let dir = data();
    let render = |input: &Path, cut: &str, units: &str, name: &str| {
        let out = scratch(name);
        volshade(&[
            "render",
            input.to_str().unwrap(),
            "--size",
            "160x160",
            "--view",
            "anterior-left",
            "--cut",
            cut,
            "--cut-units",
            units,
            "-o",
            out.to_str().unwrap(),
        ]);
        volshade_formats::png::read_grey(&out).unwrap()
    };
    // colin27: RAS, voxel (0,0,0) at (-90,-125,-71) mm, 1 mm voxels. The
    // box of voxels 0..=90, 0..=125, 0..=71 is the box of mm up to 0,0,0.
    let colin = dir.join("colin27/ch2.nii.gz");
    let in_voxels = render(&colin, "box:-1,-1,-1,90,125,71", "voxels", "cut-v.png");
    let in_mm = render(&colin, "box:-91,-126,-72,0,0,0", "mm", "cut-mm.png");
    assert_eq!(in_voxels, in_mm);
    let uncut = {
        let out = scratch("uncut.png");
        volshade(&[
            "render",
            colin.to_str().unwrap(),
            "--size",
            "160x160",
            "--view",
            "anterior-left",
            "-o",
            out.to_str().unwrap(),
        ]);
        volshade_formats::png::read_grey(&out).unwrap()
    };
    assert_ne!(uncut.2, in_mm.2, "the cut removes something");
    // The DICOM series is tilted: a box in mm is refused, a half-space is
    // exact. The plane at z = 9.3 across the stored z axis (between the
    // planes the interpolator inserts, eight a slice), in mm:
    // normal the RAS direction of z, offset its position there.
    let dicom = dir.join("mr-dicom-series");
    let info: serde_json::Value =
        serde_json::from_str(&volshade(&["info", dicom.to_str().unwrap(), "--json"])).unwrap();
    let frame = &info["patient_frame"];
    let z: Vec<f64> = (0..3)
        .map(|k| frame["axes"][2][k].as_f64().unwrap())
        .collect();
    let origin: Vec<f64> = (0..3)
        .map(|k| frame["origin"][k].as_f64().unwrap())
        .collect();
    let dz = info["spacing"][2].as_f64().unwrap();
    let offset: f64 = (0..3).map(|k| z[k] * origin[k]).sum::<f64>() + 9.3 * dz;
    let half_mm = format!("halfspace:{},{},{},{offset}", z[0], z[1], z[2]);
    assert_eq!(
        render(&dicom, "halfspace:0,0,1,9.3", "voxels", "dicom-cut-v.png"),
        render(&dicom, &half_mm, "mm", "dicom-cut-mm.png")
    );
    let o = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args([
            "render",
            dicom.to_str().unwrap(),
            "--cut",
            "box:0,0,0,10,10,10",
            "--cut-units",
            "mm",
            "-o",
        ])
        .arg(scratch("refused.png"))
        .output()
        .unwrap();
    let message = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && message.contains("oblique") && message.lines().count() == 1,
        "{message}"
    );
    assert!(!scratch("refused.png").exists(), "no partial output");
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn named_views_on_an_oriented_scan_are_the_documented_rotations() {
    let dir = data();
    let input = dir.join("colin27/ch2.nii.gz");
    let frame = |flag: &str, value: &str, name: &str| {
        let out = scratch(&format!("colin-{name}.png"));
        volshade(&[
            "render",
            input.to_str().unwrap(),
            "--size",
            "96x96",
            "--threads",
            "2",
            flag,
            value,
            "-o",
            out.to_str().unwrap(),
        ]);
        volshade_formats::png::read_grey(&out).unwrap()
    };
    // The table in the README.
    for (view, rotate) in [
        ("anterior", "0,0,0"),
        ("posterior", "0,180,0"),
        ("left", "0,90,0"),
        ("right", "0,-90,0"),
        ("superior", "90,0,180"),
        ("inferior", "-90,0,0"),
        ("anterior-left", "0,45,0"),
        ("posterior-right", "0,-135,0"),
        ("superior-anterior", "45,0,0"),
    ] {
        assert_eq!(
            frame("--view", view, view),
            frame("--rotate", rotate, &format!("{view}-rotate")),
            "{view}"
        );
    }
    // Seen from the patient's left the face is on the image's left; from
    // the right, on its right: the silhouettes are nearly mirror images,
    // and the face side (the nose) reaches further than the back of the head.
    let (w, _, left) = frame("--view", "left", "left");
    let (_, _, right) = frame("--view", "right", "right");
    let covered = |p: &[u8], x: usize, y: usize| p[x + w * y] > 0;
    let (mut both, mut either) = (0, 0);
    for y in 0..w {
        for x in 0..w {
            let (a, b) = (covered(&left, x, y), covered(&right, w - 1 - x, y));
            both += (a && b) as usize;
            either += (a || b) as usize;
        }
    }
    assert!(
        both as f64 / either as f64 > 0.9,
        "mirror IoU {}",
        both as f64 / either as f64
    );
    // Lit from anterior, the side of the picture that faces the light is
    // the face: the image's left from the patient's left.
    let lit = {
        let out = scratch("colin-left-lit.png");
        volshade(&[
            "render",
            input.to_str().unwrap(),
            "--size",
            "96x96",
            "--view",
            "left",
            "--axis-lights",
            "anterior",
            "-o",
            out.to_str().unwrap(),
        ]);
        volshade_formats::png::read_grey(&out).unwrap().2
    };
    let mean = |xs: std::ops::Range<usize>| {
        let v: Vec<f64> = (0..w)
            .flat_map(|y| xs.clone().map(move |x| x + w * y))
            .filter(|&i| lit[i] > 0)
            .map(|i| lit[i] as f64)
            .collect();
        v.iter().sum::<f64>() / v.len() as f64
    };
    let (face_side, back_side) = (mean(0..w / 3), mean(2 * w / 3..w));
    assert!(
        face_side > back_side + 40.0,
        "image left {face_side:.1}, right {back_side:.1}"
    );
}

#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn the_skull_shows_through_the_skin_in_a_composite_of_the_ct() {
    let dir = data();
    let input = dir.join("ct-head/ct-head.nhdr");
    let render = |extra: &[&str], name: &str| {
        let out = scratch(name);
        // The bundled CT stores its face at high rows: RAS, not the LPS an
        // unoriented NRRD is taken as.
        let mut args = vec![
            "render",
            input.to_str().unwrap(),
            "--assume-orientation",
            "RAS",
            "--size",
            "200x200",
            "--framing",
            "volume",
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend(extra);
        volshade(&args);
        out
    };
    let luminance = |path: &Path| -> Vec<f64> {
        match volshade_formats::png::read_rgb(path) {
            Ok((_, _, rgb)) => rgb
                .iter()
                .map(|c| 0.2126 * c[0] as f64 + 0.7152 * c[1] as f64 + 0.0722 * c[2] as f64)
                .collect(),
            Err(_) => volshade_formats::png::read_grey(path)
                .unwrap()
                .2
                .iter()
                .map(|&v| v as f64)
                .collect(),
        }
    };
    let window = ["--window", "-400:1200"];
    let veil = render(
        &[&window[..], &["--preset", "ct-skin-over-bone"]].concat(),
        "veil.png",
    );
    assert!(
        volshade_formats::png::read_rgb(&veil).is_ok(),
        "a colour preset writes RGB"
    );
    // The same transfer function with the skin opaque.
    let opaque = render(
        &[
            &window[..],
            &[
                "--preset",
                "ct-skin-over-bone",
                "--opacity",
                "0:0,50:0,64:1,255:1",
                "--opacity-gradient",
                "0:1,1:1",
            ],
        ]
        .concat(),
        "opaque-skin.png",
    );
    let bone = render(&["--window", "bone"], "bone.png");
    let (veil, opaque, bone) = (luminance(&veil), luminance(&opaque), luminance(&bone));
    let region: Vec<usize> = (0..bone.len())
        .filter(|&i| bone[i] > 0.0 && opaque[i] > 0.0)
        .collect();
    let correlation = |a: &[f64]| {
        let n = region.len() as f64;
        let (ma, mb) = (
            region.iter().map(|&i| a[i]).sum::<f64>() / n,
            region.iter().map(|&i| bone[i]).sum::<f64>() / n,
        );
        let cov: f64 = region.iter().map(|&i| (a[i] - ma) * (bone[i] - mb)).sum();
        let va: f64 = region.iter().map(|&i| (a[i] - ma).powi(2)).sum();
        let vb: f64 = region.iter().map(|&i| (bone[i] - mb).powi(2)).sum();
        cov / (va * vb).sqrt()
    };
    // Measured: the veil's picture follows the skull's (r 0.8) and the
    // opaque skin's does not (r 0.4); the bone region differs on average.
    let (r_veil, r_opaque) = (correlation(&veil), correlation(&opaque));
    let mean = |a: &[f64]| region.iter().map(|&i| a[i]).sum::<f64>() / region.len() as f64;
    let (m_veil, m_opaque) = (mean(&veil), mean(&opaque));
    eprintln!("r {r_veil:.3} against {r_opaque:.3}; mean {m_veil:.1} against {m_opaque:.1}");
    assert!(
        r_veil > r_opaque + 0.2,
        "r {r_veil:.3} against {r_opaque:.3}"
    );
    assert!(
        (m_veil - m_opaque).abs() > 10.0,
        "mean {m_veil:.1} against {m_opaque:.1}"
    );
}

/// A CT preset windows a CT file in the Hounsfield units its grey values
/// assume; an explicit window wins; a preset for MRI keeps the scan's own
/// percentiles.
#[ignore = "needs VOLSHADE_DATA (the scans of ../shared/data); run with --run-ignored all"]
#[test]
fn ct_presets_carry_their_hounsfield_window() {
    let dir = data();
    let input = dir.join("ct-head/ct-head.nhdr");
    let window = |extra: &[&str]| -> serde_json::Value {
        let out = scratch("preset-window.png");
        let mut args = vec![
            "render",
            input.to_str().unwrap(),
            "--size",
            "64x64",
            "--json",
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        serde_json::from_str::<serde_json::Value>(&volshade(&args)).unwrap()["window"].clone()
    };
    assert_eq!(
        window(&["--preset", "ct-skin-over-bone"]),
        serde_json::json!([-400.0, 1200.0])
    );
    assert_eq!(
        window(&["--preset", "ct-bone"]),
        serde_json::json!([300.0, 1500.0])
    );
    assert_eq!(
        window(&["--preset", "ct-bone", "--window", "skin"]),
        serde_json::json!([-200.0, 200.0])
    );
    assert_eq!(window(&["--preset", "mr-brain"]), window(&[]));
}
