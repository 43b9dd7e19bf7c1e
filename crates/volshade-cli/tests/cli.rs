//! Integration tests: drive the real `volshade` binary.
//!
//! Golden images live in `tests/golden/`; regenerate them deliberately with
//! `VOLSHADE_BLESS=1 cargo test -p volshade-cli --test cli golden`, then look
//! at every changed PNG before committing it.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod support;

use support::{scratch, volshade};

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn golden_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden")
}

/// (name, arguments) of each golden view. Small images keep the repository
/// light. The paper's voxel surfaces (what hwsim and the RTL compute), then
/// the default sub-voxel surfaces; their quality is measured against
/// analytic solids in volshade-core's `sub_voxel_surface` tests, these
/// only hold the bytes still.
const GOLDEN: &[(&str, &str)] = &[
    ("sphere_default", "sphere --size 160x160 --surface voxel"),
    ("sphere_central_lut15_msb", "sphere --estimator central --lut 15 --index msb --size 160x160 --surface voxel"),
    ("sphere_cubic_lut15_msb", "sphere --estimator cubic --lut 15 --index msb --size 160x160 --surface voxel"),
    ("torus_rotated", "torus:size=48,supersample=8 --rotate 60,20,0 --size 160x120 --surface voxel"),
    ("box_double_precision", "box:size=40,supersample=8 --rotate 30,-40,15 --lut off --specular 0.5 --specular-model phong --size 128x128 --surface voxel"),
    ("ellipsoid_zoom_quarter", "ellipsoid --rotate 0,45,0 --zoom 0.25 --size 40x40 --surface voxel"),
    ("sphere_sub_voxel", "sphere --size 160x160"),
    ("torus_sub_voxel", "torus:size=48,supersample=8 --rotate 60,20,0 --size 160x120"),
    ("box_sub_voxel_double_precision", "box:size=40,supersample=8 --rotate 30,-40,15 --lut off --specular 0.5 --specular-model phong --size 128x128"),
];

#[test]
fn golden_images() {
    let bless = std::env::var_os("VOLSHADE_BLESS").is_some();
    let mut failures = Vec::new();
    for (name, args) in GOLDEN {
        let out = scratch(&format!("{name}.png"));
        let mut full: Vec<&str> = vec!["render"];
        full.extend(args.split_whitespace());
        let out_str = out.to_str().unwrap();
        full.extend_from_slice(&["-o", out_str]);
        let o = volshade(&full);
        assert!(o.status.success(), "{name}: {}", stderr(&o));
        let golden = golden_dir().join(format!("{name}.png"));
        if bless {
            std::fs::copy(&out, &golden).unwrap();
            continue;
        }
        let got = volshade_formats::png::read_grey(&out).unwrap();
        let want = volshade_formats::png::read_grey(&golden)
            .unwrap_or_else(|e| panic!("{e}; regenerate with VOLSHADE_BLESS=1"));
        if got != want {
            let differing = got.2.iter().zip(&want.2).filter(|(a, b)| a != b).count();
            failures.push(format!(
                "{name}: {differing} pixels differ (or size changed)"
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

#[test]
fn default_command_renders_the_paper_sphere_and_reports_json() {
    let out = scratch("default.png");
    let o = volshade(&["render", "-o", out.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let line = String::from_utf8(o.stdout).unwrap();
    assert_eq!(line.lines().count(), 1);
    let v: serde_json::Value = serde_json::from_str(&line).unwrap();
    assert_eq!(v["width"], 512);
    assert_eq!(v["height"], 512);
    assert_eq!(v["volume"], serde_json::json!([64, 64, 64]));
    // The default framing fits the opaque voxels' box, as this view shows
    // it, into 90% of 512 pixels: the box of the sphere of radius 24 is 48
    // voxels wide, so the zoom is 0.9 · 512 / 48 = 9.6 and the sphere a disc
    // of radius 24 × 9.6 pixels. Voxel footprints widen a silhouette by at
    // most one base pixel (0.87 voxel).
    let region = &v["framing"]["region"];
    let width = region[1][0].as_f64().unwrap() - region[0][0].as_f64().unwrap() + 1.0;
    assert_eq!(width, 48.0, "{region}");
    assert_eq!(v["framing"]["fit"], "this-view");
    let zoom = v["zoom"].as_f64().unwrap();
    assert!((zoom - 0.9 * 512.0 / width).abs() < 1e-9, "{zoom}");
    let covered = v["pixels_covered"].as_u64().unwrap() as f64;
    let disc = std::f64::consts::PI * (24.0 * zoom).powi(2);
    assert!(
        (0.98..1.08).contains(&(covered / disc)),
        "{covered} vs {disc}"
    );
    assert_eq!(v["surface"], "sub-voxel");
    for stage in [
        "preparation",
        "visibility",
        "merge",
        "sub-voxel surface",
        "encode",
        "total",
    ] {
        assert!(v["ms"][stage].as_f64().unwrap() >= 0.0, "{stage}");
    }
    let (w, h, pixels) = volshade_formats::png::read_grey(&out).unwrap();
    assert_eq!((w, h), (512, 512));
    assert_eq!(pixels[0], 0, "background is black");
    assert!(
        pixels[256 * 512 + 230] > 100,
        "the sphere's lit side is bright"
    );
}

#[test]
fn same_file_bytes_for_one_thread_and_two() {
    let a = scratch("t1.png");
    let b = scratch("t2.png");
    for (path, threads) in [(&a, "1"), (&b, "2")] {
        let o = volshade(&[
            "render",
            "torus",
            "--rotate",
            "10,20,30",
            "--threads",
            threads,
            "-o",
            path.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    assert_eq!(std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
}

#[test]
fn bad_input_gets_one_line_naming_the_flag_and_no_output_file() {
    let cases: &[(&[&str], &str)] = &[
        (
            &["--estimator", "gaussian5:9"],
            "gaussian5 sigma is 9; valid range 0.5..=2",
        ),
        (&["--lut-bits", "9"], "--lut-bits"),
        (&["--lut", "16"], "9, 12, 15, 18, 21, 24"),
        (&["--threshold", "300"], "0..=255"),
        (&["--threshold", "-1"], "--threshold"),
        (&["--zoom", "100"], "0.01..=64"),
        (&["--size", "0x5"], "1..=16384"),
        (&["--ambient", "2"], "0..=1"),
        (&["--rotate", "1,2"], "X,Y,Z"),
        (&["--light", "0,0,0"], "not all zero"),
        (&["--threads", "0"], "--threads"),
        (&["sphere:size=0"], "1..=1024"),
        (&["sphere:radius=-3"], "greater than 0"),
        (&["cube"], "sphere, ellipsoid, box, cylinder, torus"),
        (&["no-such-file.nii"], "no-such-file.nii"),
        (&["sphere", "--lut", "15", "--lut-bits", "5"], "--lut"),
    ];
    for (args, needle) in cases {
        let out = scratch("bad.png");
        let _ = std::fs::remove_file(&out);
        let mut full = vec!["render", "-o", out.to_str().unwrap()];
        full.extend_from_slice(args);
        let o = volshade(&full);
        let e = stderr(&o);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?}: '{e}' lacks '{needle}'");
        assert!(!e.contains("panicked"), "{args:?}: {e}");
        assert!(!out.exists(), "{args:?} left an output file");
        let dir = out.parent().unwrap();
        let partial = std::fs::read_dir(dir)
            .unwrap()
            .filter_map(|d| d.ok())
            .any(|d| {
                let name = d.file_name().to_string_lossy().into_owned();
                name.starts_with(".bad.png") && name.ends_with(".partial")
            });
        assert!(!partial, "{args:?} left a partial file");
    }
    let o = volshade(&["render", "-o", "/nonexistent-dir/x.png"]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(
        e.contains("-o") && e.contains("/nonexistent-dir/x.png"),
        "{e}"
    );
}

#[test]
fn gradient_writes_a_nifti_vector_image_any_tool_can_read() {
    use std::io::Read;
    let out = scratch("g.nii.gz");
    let o = volshade(&[
        "gradient",
        "sphere:size=12,10,8,radius=3.5,supersample=4",
        "--estimator",
        "central",
        "-o",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["dims"], serde_json::json!([12, 10, 8]));
    let mut bytes = Vec::new();
    flate2::read::GzDecoder::new(std::fs::File::open(&out).unwrap())
        .read_to_end(&mut bytes)
        .unwrap();
    let i16_at = |at: usize| i16::from_le_bytes([bytes[at], bytes[at + 1]]);
    assert_eq!(
        (0..8).map(|k| i16_at(40 + 2 * k)).collect::<Vec<_>>(),
        vec![5, 12, 10, 8, 1, 3, 1, 1]
    );
    let n = 12 * 10 * 8;
    assert_eq!(bytes.len(), 352 + 2 * 3 * n);
    // The sphere's centre is (5.5, 4.5, 3.5): at voxel (2, 4, 3), left of it,
    // G_x = g(3) − g(1) > 0 (brighter toward the centre), and by the
    // sphere's symmetry G_y at (5, 2, 3) equals −G_y at (5, 7, 3).
    let at =
        |c: usize, x: usize, y: usize, z: usize| i16_at(352 + 2 * (c * n + x + 12 * (y + 10 * z)));
    assert!(at(0, 2, 4, 3) > 0);
    assert_eq!(at(1, 5, 2, 3), -at(1, 5, 7, 3));
    let bad = volshade(&[
        "gradient",
        "sphere",
        "-o",
        scratch("g.nrrd").to_str().unwrap(),
    ]);
    assert!(!bad.status.success());
    assert!(stderr(&bad).contains(".nii or .nii.gz"));
}

#[test]
fn files_round_trip_through_convert_and_render_like_the_generated_volume() {
    // A generated sphere converted to each format renders to the same bytes
    // as the sphere itself (same voxels, unit spacing, no orientation),
    // shown in its stored axes as a generated volume is.
    let reference = scratch("gen.png");
    let o = volshade(&[
        "render",
        "sphere:size=32,supersample=4",
        "--threshold",
        "128",
        "--size",
        "96x96",
        "-o",
        reference.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let want = std::fs::read(&reference).unwrap();
    // Raw files carry no header: their layout comes as flags.
    let formats: [(&str, &[&str]); 8] = [
        ("nii", &[]),
        ("nii.gz", &[]),
        ("nrrd", &[]),
        ("nhdr", &[]),
        ("mhd", &[]),
        ("mha", &[]),
        ("den", &[]),
        ("raw", &["--raw-dims", "32,32,32"]),
    ];
    for (ext, layout) in formats {
        let file = scratch(&format!("gen.{ext}"));
        let file = file.to_str().unwrap();
        let o = volshade(&["convert", "sphere:size=32,supersample=4", "-o", file]);
        assert!(o.status.success(), "{ext}: {}", stderr(&o));
        let out = scratch(&format!("gen-{ext}.png"));
        let mut args = vec![
            "render",
            file,
            "--threshold",
            "128",
            "--size",
            "96x96",
            "--orient",
            "none",
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(layout);
        let o = volshade(&args);
        assert!(o.status.success(), "{ext}: {}", stderr(&o));
        assert_eq!(std::fs::read(&out).unwrap(), want, "{ext}");
    }
    // info reads it back.
    let o = volshade(&["info", scratch("gen.nii.gz").to_str().unwrap(), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (v["dims"].clone(), v["type"].clone()),
        (serde_json::json!([32, 32, 32]), serde_json::json!("u8"))
    );
}

#[test]
fn bad_file_flags_get_one_line_errors() {
    let nii = scratch("flags.nii");
    assert!(volshade(&[
        "convert",
        "sphere:size=8,supersample=1",
        "-o",
        nii.to_str().unwrap()
    ])
    .status
    .success());
    let nii = nii.to_str().unwrap();
    let cases: &[(&[&str], &str)] = &[
        (&["render", nii, "--time", "3"], "--time 3"),
        (&["render", nii, "--window", "9:1"], "LO < HI"),
        (&["render", nii, "--window", "bones"], "bone, skin, soft"),
        (&["render", nii, "--raw-dims", "0,1,1"], "1..=65535"),
        (
            &["render", nii, "--raw-dims", "100,100,100"],
            "header of its own",
        ),
        (&["render", nii, "--raw-type", "i16"], "--raw-dims"),
        (&["info", "/no/such/file.nii"], "/no/such/file.nii"),
        (
            &["convert", nii, "-o", "/tmp/x.png"],
            ".nii, .nii.gz, .hdr, .img",
        ),
    ];
    for (args, needle) in cases {
        let mut full: Vec<&str> = args.to_vec();
        if full[0] == "render" {
            full.extend(["-o", "/tmp/volshade-never-written.png"]);
        }
        let o = volshade(&full);
        let e = stderr(&o);
        assert!(!o.status.success(), "{args:?} succeeded");
        assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?}: '{e}' lacks '{needle}'");
    }
    assert!(!Path::new("/tmp/volshade-never-written.png").exists());
}

#[test]
fn hwsim_rtl_without_verilator_names_the_tool() {
    let o = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args(["hwsim", "sphere:size=8", "--rtl"])
        .env("PATH", "/nonexistent")
        .output()
        .unwrap();
    let e = stderr(&o);
    assert!(!o.status.success());
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(
        e.contains("--rtl") && e.contains("verilator is not installed"),
        "{e}"
    );
}

#[test]
fn hwsim_reports_a_bit_exact_run_with_timing_resources_and_a_waveform() {
    let vcd = scratch("pipeline.vcd");
    let o = volshade(&[
        "hwsim",
        "sphere:size=12,10,8,supersample=2",
        "--json",
        "--pes",
        "2",
        "--clock-ns",
        "8",
        "--vcd",
        vcd.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["voxels"], 960);
    assert_eq!(v["mismatches"], 0);
    assert_eq!(v["latency_cycles"], 1 + 12 + 120 + 5);
    assert_eq!(v["cycles"], 960 + 1 + 12 + 120 + 5);
    assert_eq!(v["stall_cycles"], 0);
    assert_eq!(v["pes"], 2);
    for key in ["clock_ns", "frame_ms", "fps"] {
        assert!(v[key].as_f64().unwrap() > 0.0, "{key}");
    }
    for key in ["adders", "register_bits", "plane_buffer_bits", "lut_bits"] {
        assert!(v["resources"][key].as_u64().unwrap() > 0, "{key}");
    }
    let text = std::fs::read_to_string(&vcd).unwrap();
    assert!(text.starts_with("$date") && text.contains("$enddefinitions $end"));
    // Too large for a waveform, and flags out of range: one line each, no file.
    let big = scratch("big.vcd");
    for (args, needle) in [
        (
            vec!["hwsim", "sphere", "--vcd", big.to_str().unwrap()],
            "32768",
        ),
        (vec!["hwsim", "--clock-ns", "0"], "0.01..=1000"),
        (vec!["hwsim", "--pes", "0"], "--pes"),
        (vec!["hwsim", "--lut-bits", "2"], "--lut-bits"),
    ] {
        let o = volshade(&args);
        let e = stderr(&o);
        assert!(
            !o.status.success() && e.trim_end().lines().count() == 1 && e.contains(needle),
            "{args:?}: {e}"
        );
    }
    assert!(!big.exists());
}

#[test]
fn experiment_sphere_writes_the_table_figures_and_differences() {
    let dir = scratch("experiment");
    let o = volshade(&[
        "experiment",
        "sphere",
        "--size",
        "32",
        "--supersample",
        "4",
        "--json",
        "--out-dir",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = rows.as_array().unwrap();
    assert_eq!(rows.len(), 4);
    let methods: Vec<(&str, Option<u64>)> = rows
        .iter()
        .map(|r| (r["method"].as_str().unwrap(), r["lut_bits"].as_u64()))
        .collect();
    assert_eq!(
        methods,
        vec![
            ("gradient", None),
            ("cubic", None),
            ("gradient", Some(15)),
            ("cubic", Some(15))
        ]
    );
    for r in rows {
        for key in ["mean", "variance", "mean_square"] {
            assert!(r[key].is_f64(), "{key}");
        }
        assert!(r["pixels"].as_u64().unwrap() > 100);
    }
    for name in [
        "figure10-exact-normals.png",
        "figure6-gradient.png",
        "figure6-cubic-lut15.png",
        "difference-gradient.png",
        "difference-cubic-lut15.png",
    ] {
        let (w, h, _) = volshade_formats::png::read_grey(&dir.join(name))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(w > 32 && h > 32);
    }
    // The printed table names the paper's rows and values.
    let o = volshade(&["experiment", "sphere", "--size", "32", "--supersample", "4"]);
    let text = String::from_utf8(o.stdout).unwrap();
    assert!(
        text.contains("Cubic_Shaded_using_LUT") && text.contains("-7.6") && text.contains("237.2"),
        "{text}"
    );
    let o = volshade(&[
        "experiment",
        "normals",
        "--supersample",
        "2",
        "--estimator",
        "sobel",
        "--estimator",
        "farid5",
        "--cost",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let rows: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = rows.as_array().unwrap();
    // Two edges × two estimators × eight normal paths.
    assert_eq!(rows.len(), 2 * 2 * 8);
    let mean = |edge: &str, e: &str, lut: Option<u64>| {
        rows.iter()
            .find(|r| {
                r["edge"].as_str().unwrap().starts_with(edge)
                    && r["estimator"] == e
                    && r["lut_bits"].as_u64() == lut
            })
            .unwrap()["mean_degrees"]
            .as_f64()
            .unwrap()
    };
    // The 5×5×5 beats the 3×3×3 on both edges, in double and through the 24-bit table.
    for edge in ["box", "gaussian"] {
        for lut in [None, Some(24)] {
            assert!(
                mean(edge, "farid5", lut) < mean(edge, "sobel", lut),
                "{edge} {lut:?}"
            );
        }
    }
    assert!(rows
        .iter()
        .all(|r| r["ns_per_voxel"].as_f64().unwrap() > 0.0));
}

#[test]
fn axis_lights_shadows_and_cuts_from_the_command_line() {
    let plain = scratch("plain.png");
    let lit = scratch("lit.png");
    let cut = scratch("cut.png");
    let base = [
        "render",
        "box:size=40,supersample=2",
        "--rotate",
        "25,35,0",
        "--size",
        "120x120",
    ];
    for (out, extra) in [
        (&plain, vec![]),
        (&lit, vec!["--axis-lights", "+x,-y,-z", "--shadows"]),
        (
            &cut,
            vec![
                "--cut",
                "halfspace:1,0,0,19.5",
                "--cut",
                "box:0,0,0,39,10,39",
                "--cut-shows",
                "grey",
            ],
        ),
    ] {
        let mut args: Vec<&str> = base.to_vec();
        args.extend(extra);
        args.extend(["-o", out.to_str().unwrap()]);
        let o = volshade(&args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    }
    let read = |p: &PathBuf| volshade_formats::png::read_grey(p).unwrap().2;
    assert_ne!(read(&plain), read(&lit));
    assert_ne!(read(&plain), read(&cut));
    // A generated box is 255 inside: the grey cut faces show 255.
    assert!(read(&cut).iter().filter(|&&p| p == 255).count() > 100);
    for (args, needle) in [
        (vec!["--axis-lights", "+w"], "+x, -x, +y, -y, +z or -z"),
        (vec!["--axis-lights", "+x,+x"], "twice"),
        (vec!["--shadows"], "--axis-lights"),
        (
            vec!["--cut", "ball:1,2,3"],
            "box:X0,Y0,Z0,X1,Y1,Z1 or halfspace:A,B,C,D",
        ),
        (vec!["--cut", "box:1,2,3"], "six numbers"),
        (
            vec![
                "--cut",
                "halfspace:1,0,0,1",
                "--cut",
                "halfspace:1,0,0,2",
                "--cut",
                "halfspace:1,0,0,3",
                "--cut",
                "halfspace:1,0,0,4",
                "--cut",
                "halfspace:1,0,0,5",
            ],
            "at most 4",
        ),
        (vec!["--cut-floor", "300"], "--cut-floor"),
    ] {
        let mut full = vec![
            "render",
            "sphere:size=16,supersample=1",
            "-o",
            "/tmp/volshade-never.png",
        ];
        full.extend(args.iter().copied());
        let o = volshade(&full);
        let e = stderr(&o);
        assert!(
            !o.status.success() && e.trim_end().lines().count() == 1 && e.contains(needle),
            "{args:?}: {e}"
        );
    }
}

#[test]
fn a_closed_output_pipe_ends_quietly() {
    use std::process::Stdio;
    let mut child = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args([
            "experiment",
            "normals",
            "--size",
            "16",
            "--supersample",
            "1",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // the reader goes away, as `| head` does
    let o = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn bench_reports_rows_for_one_thread_and_all() {
    let o = volshade(&[
        "bench",
        "sphere:size=24,supersample=1",
        "--frames",
        "2",
        "--size",
        "64x64",
        "--paper-order",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = v["rows"].as_array().unwrap();
    let modes: Vec<&str> = rows.iter().map(|r| r["mode"].as_str().unwrap()).collect();
    for mode in [
        "paper-order",
        "streaming",
        "static",
        "sub-voxel streaming",
        "sub-voxel static",
    ] {
        assert!(modes.contains(&mode), "{modes:?}");
    }
    assert_eq!(rows[0]["threads"], 1);
    for r in rows {
        assert_eq!(r["voxels"], 24 * 24 * 24);
        assert_eq!(r["image"], serde_json::json!([64, 64]));
        assert_eq!(r["frames"], 2);
        for key in ["ms_per_frame", "fps", "ns_per_voxel"] {
            assert!(r[key].as_f64().unwrap() > 0.0, "{key}");
        }
        // Each row reports the stages its frames ran, by name: a surface
        // frame's; a read pass has none.
        let stages = r["stages_ms"].as_object().unwrap();
        if r["mode"] == "read-pass" {
            assert!(stages.is_empty(), "{stages:?}");
        } else if r["mode"].as_str().unwrap().starts_with("sub-voxel") {
            for stage in ["visibility", "merge", "sub-voxel surface"] {
                assert!(stages[stage].as_f64().is_some(), "{stage}: {stages:?}");
            }
        } else {
            for stage in ["visibility", "merge", "shading", "resampling"] {
                assert!(stages[stage].as_f64().is_some(), "{stage}: {stages:?}");
            }
        }
    }
    let prepared = &v["prepared"][0];
    assert!(
        prepared["surface_voxels"].as_u64().unwrap() < prepared["opaque_voxels"].as_u64().unwrap()
    );
}

/// Every frame of an animated PNG: (width, height, frames).
fn apng_frames(path: &Path) -> (u32, u32, Vec<Vec<u8>>) {
    let file = std::fs::File::open(path).unwrap();
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap();
    let info = reader.info();
    let (w, h) = (info.width, info.height);
    let announced = info.animation_control.expect("an acTL chunk").num_frames;
    let mut frames = Vec::new();
    let mut buffer = vec![0; reader.output_buffer_size().unwrap()];
    for _ in 0..announced {
        let frame = reader.next_frame(&mut buffer).unwrap();
        assert_eq!((frame.width, frame.height), (w, h), "full-size frames");
        frames.push(buffer[..frame.buffer_size()].to_vec());
    }
    (w, h, frames)
}

/// Every frame of a GIF as grey values (palette index = grey).
fn gif_frames(path: &Path) -> (u16, u16, Vec<Vec<u8>>) {
    let file = std::fs::File::open(path).unwrap();
    let mut options = gif::DecodeOptions::new();
    options.set_color_output(gif::ColorOutput::Indexed);
    let mut decoder = options.read_info(file).unwrap();
    let (w, h) = (decoder.width(), decoder.height());
    let palette = decoder.global_palette().unwrap().to_vec();
    assert!(
        palette
            .chunks(3)
            .enumerate()
            .all(|(g, rgb)| rgb == [g as u8; 3]),
        "grey palette"
    );
    let mut frames = Vec::new();
    while let Some(frame) = decoder.read_next_frame().unwrap() {
        frames.push(frame.buffer.to_vec());
    }
    (w, h, frames)
}

#[test]
fn animate_writes_a_turntable_whose_frames_are_the_renders_of_each_view() {
    let view = "box:size=32,supersample=4 --size 96x80 --threads 2 --fit every-view";
    let apng = scratch("turntable.png");
    let gif = scratch("turntable.gif");
    for out in [&apng, &gif] {
        let mut args = vec!["animate"];
        args.extend(view.split_whitespace());
        args.extend([
            "--rotate",
            "20,0,0",
            "--turntable",
            "90",
            "--frames",
            "4",
            "--fps",
            "10",
            "-o",
            out.to_str().unwrap(),
            "--json",
        ]);
        let o = volshade(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        assert_eq!(
            (
                v["frames"].as_u64(),
                v["width"].as_u64(),
                v["height"].as_u64()
            ),
            (Some(4), Some(96), Some(80))
        );
    }
    let (w, h, frames) = apng_frames(&apng);
    assert_eq!((w, h, frames.len()), (96, 80, 4));
    // The turntable turns: every frame differs from the one before it.
    for pair in frames.windows(2) {
        let differing = pair[0].iter().zip(&pair[1]).filter(|(a, b)| a != b).count();
        assert!(differing > 200, "{differing} pixels changed between frames");
    }
    // Frame k is exactly `render` at y rotation 90·k/4.
    for (k, frame) in frames.iter().enumerate() {
        let still = scratch(&format!("turntable-{k}.png"));
        let rotate = format!("20,{},0", 22.5 * k as f64);
        let mut args = vec!["render"];
        args.extend(view.split_whitespace());
        args.extend(["--rotate", &rotate, "-o", still.to_str().unwrap()]);
        let o = volshade(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(
            &volshade_formats::png::read_grey(&still).unwrap().2,
            frame,
            "frame {k}"
        );
    }
    // The GIF holds the same frames (8-bit grey is lossless in a grey palette).
    let (gw, gh, gframes) = gif_frames(&gif);
    assert_eq!((gw, gh), (96, 80));
    assert_eq!(gframes, frames);
}

#[test]
fn animate_rejects_what_it_cannot_animate_and_leaves_no_file() {
    let dir = scratch("animate-errors");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("a.png");
    let out_s = out.to_str().unwrap();
    let bmp = dir.join("a.bmp");
    let cases: &[(&[&str], &str)] = &[
        (&["animate", "-o", out_s], "--turntable"),
        (
            &["animate", "--turntable", "0", "-o", out_s],
            "-3600..=3600",
        ),
        (
            &["animate", "--turntable", "90", "--frames", "0", "-o", out_s],
            "--frames",
        ),
        (
            &["animate", "--turntable", "90", "--fps", "101", "-o", out_s],
            "--fps",
        ),
        (
            &["animate", "--turntable", "90", "-o", bmp.to_str().unwrap()],
            ".gif",
        ),
        (
            &[
                "animate",
                "--turntable",
                "90",
                "--size",
                "70000x10",
                "-o",
                out_s,
            ],
            "--size",
        ),
    ];
    for (args, needle) in cases {
        let o = volshade(args);
        let e = stderr(&o);
        assert!(!o.status.success(), "{args:?}");
        assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
        assert!(e.contains(needle), "{args:?}: {e}");
    }
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        0,
        "no partial output"
    );
}

#[ignore = "needs ffmpeg on PATH; run with --run-ignored all"]
#[test]
fn animate_mp4_through_ffmpeg_when_it_is_installed() {
    assert!(
        volshade_formats::animation::ffmpeg_available(),
        "this test needs ffmpeg on PATH (MP4 output needs it; APNG and GIF are tested above)"
    );
    let out = scratch("turntable.mp4");
    let o = volshade(&[
        "animate",
        "torus:size=32,supersample=4",
        "--turntable",
        "180",
        "--frames",
        "5",
        "--size",
        "63x47",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(&bytes[4..8], b"ftyp", "an MP4 file");
}

/// The X display for the viewer tests, which are `#[ignore]`d with that
/// need: asked to run without one, they fail here.
fn display() -> String {
    match std::env::var("DISPLAY") {
        Ok(d) if !d.is_empty() => d,
        _ => panic!("this test needs an X display: start Xvfb and set DISPLAY"),
    }
}

#[test]
fn view_without_a_display_says_so_in_one_line() {
    let o = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args(["view", "sphere:size=16"])
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = stderr(&o);
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(e.contains("no display") && e.contains("xvfb-run"), "{e}");
}

#[test]
fn view_rejects_a_bad_script_line_before_opening_a_window() {
    let script = scratch("bad.script");
    std::fs::write(&script, "drag 10 0\nkey nonsense\n").unwrap();
    let o = volshade(&[
        "view",
        "sphere:size=16",
        "--script",
        script.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let e = stderr(&o);
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(
        e.contains("line 2") && e.contains("unknown key 'nonsense'"),
        "{e}"
    );
}

#[ignore = "needs an X display (DISPLAY; CI runs it under Xvfb); run with --run-ignored all"]
#[test]
fn view_takes_a_scripted_drag_keys_and_wheel_and_its_screenshots_equal_render() {
    let display = display();
    let (before, after, zoomed) = (
        scratch("view-0.png"),
        scratch("view-1.png"),
        scratch("view-2.png"),
    );
    let script = scratch("view.script");
    std::fs::write(
        &script,
        format!(
            "screenshot {}\ndrag 60 -20\nkey e\nkey t\nkey i\nkey down\nscreenshot {}\nwheel 3\n",
            before.display(),
            after.display()
        ),
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args([
            "view",
            "torus:size=40,supersample=4",
            "--size",
            "200x150",
            "--threshold",
            "100",
        ])
        .args([
            "--script",
            script.to_str().unwrap(),
            "--screenshot",
            zoomed.to_str().unwrap(),
        ])
        .env("DISPLAY", display)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let shots = json_lines(&o.stdout);
    assert_eq!(shots.len(), 3);
    // After the drag: 30° about y, 10° about x; the next estimator (after the default farid5), table and index (after the default cube); threshold 99.
    let s = &shots[1];
    assert_eq!(s["rotate"], serde_json::json!([10.0, 30.0, 0.0]));
    assert_eq!(
        (
            s["estimator"].as_str(),
            s["lut"].as_u64(),
            s["index"].as_str()
        ),
        (Some("gaussian5:1"), Some(24), Some("msb"))
    );
    assert_eq!(s["threshold"], 99);
    assert!(shots[2]["zoom_set"].as_bool().unwrap());
    let grey = |p: &Path| volshade_formats::png::read_grey(p).unwrap();
    assert_ne!(grey(&before).2, grey(&after).2, "the view changed");
    let render = |extra: &[&str], name: &str| {
        let out = scratch(name);
        let mut args = vec![
            "render",
            "torus:size=40,supersample=4",
            "--size",
            "200x150",
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = volshade(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        grey(&out)
    };
    // The viewer fits the opaque box at every view (no pulsing as it turns).
    assert_eq!(
        grey(&before),
        render(
            &["--threshold", "100", "--fit", "every-view"],
            "view-r0.png"
        )
    );
    // The box stays the one of the starting threshold; the screenshot names it.
    let region: Vec<String> = s["framing"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|corner| corner.as_array().unwrap().iter().map(|v| v.to_string()))
        .collect();
    let region = region.join(",");
    let settings = [
        "--rotate",
        "10,30,0",
        "--estimator",
        "gaussian5:1",
        "--lut",
        "24",
        "--index",
        "msb",
        "--threshold",
        "99",
        "--framing",
        &region,
        "--fit",
        "every-view",
    ];
    assert_eq!(grey(&after), render(&settings, "view-r1.png"));
    let zoom = shots[2]["zoom"].as_f64().unwrap().to_string();
    let mut with_zoom = settings.to_vec();
    with_zoom.extend(["--zoom", &zoom]);
    assert_eq!(grey(&zoomed), render(&with_zoom, "view-r2.png"));
    // Each screenshot's render_args reproduce it.
    for (shot, path) in shots.iter().zip([&before, &after, &zoomed]) {
        let args: Vec<&str> = shot["render_args"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a.as_str().unwrap())
            .collect();
        let out = scratch("view-args.png");
        let mut command = vec!["render", "torus:size=40,supersample=4"];
        command.extend(args.iter().copied());
        command.extend(["-o", out.to_str().unwrap()]);
        let o = volshade(&command);
        assert!(o.status.success(), "{}", stderr(&o));
        assert_eq!(grey(path), grey(&out), "{args:?}");
    }
}

#[test]
fn every_cpu_level_renders_the_same_bytes_and_a_level_beyond_the_cpu_is_refused() {
    // The same frame at the default level and at each --cpu LEVEL.
    let frame = |cpu: Option<&str>| {
        let out = scratch(&format!("cpu-{}.png", cpu.unwrap_or("default")));
        let mut args = vec![
            "render",
            "torus:size=40",
            "--size",
            "96x80",
            "--rotate",
            "20,30,0",
        ];
        args.extend(cpu.map(|level| ["--cpu", level]).into_iter().flatten());
        args.extend(["-o", out.to_str().unwrap()]);
        (volshade(&args), out)
    };
    let (o, default) = frame(None);
    assert!(o.status.success(), "{}", stderr(&o));
    let want = std::fs::read(&default).unwrap();
    let best = volshade_core::simd::CpuLevel::detect();
    for level in volshade_core::simd::CpuLevel::ALL {
        let (o, out) = frame(Some(level.name()));
        if level <= best {
            assert!(o.status.success(), "{}: {}", level.name(), stderr(&o));
            assert_eq!(std::fs::read(&out).unwrap(), want, "{}", level.name());
        } else {
            let e = stderr(&o);
            assert!(
                !o.status.success() && e.contains("cpu") && e.lines().count() == 1,
                "{e}"
            );
            assert!(!out.exists(), "no output on a refused level");
        }
    }
}

#[test]
fn convert_refuses_a_window_without_grey_and_info_prints_rounded_spacings() {
    let out = scratch("window-no-grey.nii");
    let o = volshade(&[
        "convert",
        "sphere:size=16",
        "--window",
        "0:100",
        "-o",
        out.to_str().unwrap(),
    ]);
    let e = stderr(&o);
    assert!(
        !o.status.success() && e.contains("--window") && e.contains("--grey"),
        "{e}"
    );
    assert_eq!(e.lines().count(), 1, "{e}");
    assert!(!out.exists(), "no output");
    // With --grey the window applies.
    let o = volshade(&[
        "convert",
        "sphere:size=16",
        "--window",
        "0:100",
        "--grey",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // A raw file with a long spacing prints it rounded, and says it has no orientation.
    let raw = scratch("spacing.raw");
    std::fs::write(&raw, vec![0u8; 8]).unwrap();
    let o = volshade(&[
        "info",
        raw.to_str().unwrap(),
        "--raw-dims",
        "2,2,2",
        "--raw-spacing",
        "1,1,6.971781999999998",
    ]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(text.contains("1 x 1 x 6.971782 mm"), "{text}");
    assert!(text.contains("orientation  none"), "{text}");
}

#[test]
fn hwsim_takes_the_table_flags_of_render_with_its_default() {
    let json = |args: &[&str]| -> serde_json::Value {
        let o = volshade(args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        serde_json::from_slice(&o.stdout).unwrap()
    };
    let default = json(&["hwsim", "sphere:size=12", "--json"]);
    assert_eq!(
        (
            default["lut_index_bits"].as_u64(),
            default["index"].as_str()
        ),
        (Some(21), Some("block-float"))
    );
    assert_eq!(default["mismatches"], 0);
    let paper = json(&[
        "hwsim",
        "sphere:size=12",
        "--lut",
        "15",
        "--index",
        "msb",
        "--json",
    ]);
    assert_eq!(
        (paper["lut_index_bits"].as_u64(), paper["index"].as_str()),
        (Some(15), Some("msb"))
    );
    let o = volshade(&["hwsim", "sphere:size=12", "--lut", "off"]);
    assert!(
        !o.status.success() && stderr(&o).contains("--lut off"),
        "{}",
        stderr(&o)
    );
}

/// The README's shadow example casts a shadow: the same frame without
/// `--shadows` differs on the torus's lower inner ring.
#[test]
fn the_readmes_shadow_example_shows_a_shadow() {
    let frame = |shadows: bool| {
        let out = scratch(&format!("shadow-{shadows}.png"));
        let mut args = vec![
            "render",
            "torus:size=64",
            "--axis-lights",
            "-y",
            "--rotate",
            "50,20,0",
            "--size",
            "256x256",
        ];
        if shadows {
            args.push("--shadows");
        }
        args.extend(["-o", out.to_str().unwrap()]);
        let o = volshade(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        volshade_formats::png::read_grey(&out).unwrap().2
    };
    let (with, without) = (frame(true), frame(false));
    let darker = with.iter().zip(&without).filter(|(a, b)| a < b).count();
    let brighter = with.iter().zip(&without).filter(|(a, b)| a > b).count();
    assert!(darker > 500, "{darker} pixels darker in shadow");
    assert_eq!(brighter, 0, "a shadow only darkens");
}

#[test]
fn named_views_are_the_documented_rotations() {
    let frame = |view_or_rotate: [&str; 2], name: &str| {
        let out = scratch(&format!("view-{name}.png"));
        let [flag, value] = view_or_rotate;
        let args = [
            "render",
            "torus:size=32",
            "--size",
            "48x48",
            flag,
            value,
            "-o",
            out.to_str().unwrap(),
        ];
        let o = volshade(&args);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        std::fs::read(&out).unwrap()
    };
    for (view, rotate) in [
        ("left", "0,90,0"),
        ("superior", "90,0,180"),
        ("posterior-right", "0,-135,0"),
    ] {
        assert_eq!(
            frame(["--view", view], view),
            frame(["--rotate", rotate], &format!("{view}-r")),
            "{view}"
        );
    }
    assert_ne!(
        frame(["--view", "left"], "l"),
        frame(["--view", "right"], "r")
    );
    let o = volshade(&[
        "render", "--view", "left", "--rotate", "1,2,3", "-o", "x.png",
    ]);
    assert!(
        !o.status.success(),
        "--view and --rotate together are refused"
    );
}

#[ignore = "needs an X display (DISPLAY; CI runs it under Xvfb); run with --run-ignored all"]
#[test]
fn the_viewer_composites_and_its_screenshots_name_the_transfer_function() {
    let display = display();
    let shots: Vec<PathBuf> = (0..3).map(|k| scratch(&format!("blend-{k}.png"))).collect();
    let script = scratch("blend.script");
    std::fs::write(
        &script,
        format!(
            "key b\nkey l\nkey n\nscreenshot {}\nkey p\ndrag 30 10\nscreenshot {}\nkey b\nscreenshot {}\n",
            shots[0].display(),
            shots[1].display(),
            shots[2].display()
        ),
    )
    .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args(["view", "phantom:size=48", "--size", "120x100", "--script"])
        .arg(&script)
        .env("DISPLAY", display)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let lines = json_lines(&o.stdout);
    assert_eq!(lines.len(), 3);
    assert_eq!(
        lines
            .iter()
            .map(|l| l["blend"].as_str().unwrap())
            .collect::<Vec<_>>(),
        ["composite", "composite", "mip"]
    );
    // A screenshot is `render` with its render_args, grey or colour alike.
    for (line, path) in lines.iter().zip(&shots) {
        let args: Vec<String> = line["render_args"]
            .as_array()
            .unwrap()
            .iter()
            .map(|a| a.as_str().unwrap().to_string())
            .collect();
        let out = scratch("blend-render.png");
        let mut command: Vec<&str> = vec!["render", "phantom:size=48"];
        command.extend(args.iter().map(String::as_str));
        command.extend(["-o", out.to_str().unwrap()]);
        let o = volshade(&command);
        assert!(o.status.success(), "{args:?}: {}", stderr(&o));
        let want = std::fs::read(path).unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), want, "{args:?}");
    }
    // The preset (ct-bone: the bone colour map) makes a colour image.
    assert!(volshade_formats::png::read_rgb(&shots[1]).is_ok());
    assert!(volshade_formats::png::read_grey(&shots[0]).is_ok());
}

#[test]
fn a_colour_turntable_is_the_colour_renders_of_each_view() {
    let view = "vessels:size=40 --preset ct-angio --size 56x48 --threads 2 --fit every-view";
    let apng = scratch("colour-turntable.png");
    let mut args = vec!["animate"];
    args.extend(view.split_whitespace());
    args.extend([
        "--turntable",
        "90",
        "--frames",
        "3",
        "-o",
        apng.to_str().unwrap(),
    ]);
    let o = volshade(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let (w, h, frames) = apng_frames(&apng);
    assert_eq!((w, h, frames.len()), (56, 48, 3));
    for (k, frame) in frames.iter().enumerate() {
        assert_eq!(frame.len(), 56 * 48 * 3, "RGB frames");
        let still = scratch(&format!("colour-still-{k}.png"));
        let rotate = format!("0,{},0", 30.0 * k as f64);
        let mut args = vec!["render"];
        args.extend(view.split_whitespace());
        args.extend(["--rotate", &rotate, "-o", still.to_str().unwrap()]);
        let o = volshade(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let (_, _, rgb) = volshade_formats::png::read_rgb(&still).unwrap();
        assert_eq!(rgb.as_flattened(), &frame[..], "frame {k}");
    }
    // A GIF of it quantises each frame to its own palette: it writes.
    let gif = scratch("colour-turntable.gif");
    let mut args = vec!["animate"];
    args.extend(view.split_whitespace());
    args.extend([
        "--turntable",
        "90",
        "--frames",
        "3",
        "-o",
        gif.to_str().unwrap(),
    ]);
    assert!(volshade(&args).status.success());
    assert!(std::fs::metadata(&gif).unwrap().len() > 100);
}

/// One JSON value a line of a command's standard output.
fn json_lines(stdout: &[u8]) -> Vec<serde_json::Value> {
    String::from_utf8(stdout.to_vec())
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn bad_blend_flags_get_one_line_errors_and_write_nothing() {
    let out = scratch("never-blend.png");
    let cases: &[(&[&str], &str)] = &[
        (&["--opacity", "300:1"], "--opacity"),
        (&["--blend", "composite", "--opacity", "10:2"], "0..=1"),
        (
            &["--blend", "composite", "--opacity", "100:0,50:1"],
            "must not decrease",
        ),
        (&["--opacity", "0:0,255:1"], "only with --blend composite"),
        (
            &["--blend", "mip", "--preset", "ct-bone"],
            "only with --blend composite",
        ),
        (&["--blend", "mip", "--colour", "purple"], "--colour"),
        (&["--colour", "hot"], "--colour: only with"),
        (&["--preset", "ct-lungs"], "ct-bone, ct-skin-over-bone"),
        (&["--blend", "composite", "--termination", "0.2"], "0.5..=1"),
        (
            &["--blend", "composite", "--background", "#12345"],
            "#RRGGBB",
        ),
        (
            &["--blend", "composite", "--opacity-gradient", "5:3"],
            "--opacity-gradient",
        ),
        (
            &["--blend", "composite", "--axis-lights", "+x"],
            "axis lights",
        ),
        (
            &["--depth-cue", "0.5"],
            "--depth-cue: only with --blend mip",
        ),
        (&["--blend", "mip", "--depth-cue", "2"], "0..=1"),
    ];
    for (flags, needle) in cases {
        let mut args = vec!["render", "sphere:size=16", "-o", out.to_str().unwrap()];
        args.extend_from_slice(flags);
        let o = volshade(&args);
        let message = stderr(&o);
        assert!(!o.status.success(), "{flags:?} succeeded");
        assert!(
            message.trim().lines().count() == 1 && message.contains(needle),
            "{flags:?}: {message}"
        );
        assert!(!out.exists(), "{flags:?} left an output");
    }
}

/// A NIfTI-1 file of `dims` (x, y, z, t) in 8-bit samples, all `value`.
fn nifti_4d(path: &Path, dims: [u16; 4], value: u8) {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    let dim = [
        4i16,
        dims[0] as i16,
        dims[1] as i16,
        dims[2] as i16,
        dims[3] as i16,
        1,
        1,
        1,
    ];
    for (k, d) in dim.iter().enumerate() {
        h[40 + 2 * k..42 + 2 * k].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&2i16.to_le_bytes()); // uint8
    h[72..74].copy_from_slice(&8i16.to_le_bytes());
    for k in 0..8 {
        h[76 + 4 * k..80 + 4 * k].copy_from_slice(&1f32.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[344..348].copy_from_slice(b"n+1\0");
    let n: usize = dims.iter().map(|&d| d as usize).product();
    h.extend(std::iter::repeat_n(value, n));
    std::fs::write(path, h).unwrap();
}

/// Issue 37 (7, 11, 15): a non-ASCII colour is refused (it panicked), as is
/// `#+f+f+f`; a 4-D file's time points obey the frame cap; a framing box
/// outside the volume is refused (it gave a negative zoom and an empty
/// picture).
#[test]
fn issue37_7_11_15_colours_time_points_and_framing_are_checked() {
    let out = scratch("never-37.png");
    let cases: &[(&[&str], &str)] = &[
        (&["--blend", "mip", "--colour", "0:#aéaaa"], "--colour"),
        (&["--blend", "mip", "--colour", "0:#+f+f+f"], "--colour"),
        (
            &["--blend", "composite", "--background", "#aéaaa"],
            "--background",
        ),
        (
            &["--blend", "composite", "--background", "#+f+f+f"],
            "--background",
        ),
        (&["--framing", "100,100,100,200,200,200"], "holds no voxel"),
        (&["--framing", "-9,0,0,-1,5,5"], "0..=15"),
    ];
    for (flags, needle) in cases {
        let mut args = vec!["render", "sphere:size=16", "-o", out.to_str().unwrap()];
        args.extend_from_slice(flags);
        let o = volshade(&args);
        let message = stderr(&o);
        assert!(
            matches!(o.status.code(), Some(1 | 2)),
            "{flags:?}: {:?} {message}",
            o.status
        );
        assert!(
            message.trim().lines().count() == 1 && message.contains(needle),
            "{flags:?}: {message}"
        );
        assert!(!out.exists(), "{flags:?} left an output");
    }
    // A framing box that overlaps the volume is still clamped to it.
    let o = volshade(&[
        "render",
        "sphere:size=16",
        "--framing",
        "8,8,8,40,40,40",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::remove_file(&out).unwrap();

    let series = scratch("many-time-points.nii");
    nifti_4d(&series, [2, 2, 2, 3700], 200);
    let gif = scratch("never-37.gif");
    let o = volshade(&[
        "animate",
        series.to_str().unwrap(),
        "-o",
        gif.to_str().unwrap(),
    ]);
    let message = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{message}");
    assert!(message.contains("at most 3600 frames"), "{message}");
    assert!(!gif.exists());
    // From a later --time, the rest fits.
    let o = volshade(&[
        "animate",
        series.to_str().unwrap(),
        "--time",
        "3698",
        "-o",
        gif.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::remove_file(&gif).unwrap();
}

/// Issue 35 (9): `--blend average` is each ray's mean — at rotation 0 on a
/// raw file, each column's mean grey value, computed here.
#[test]
fn the_average_blend_is_each_columns_mean() {
    let [nx, ny, nz] = [24usize, 20, 12];
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let voxels: Vec<u8> = (0..nx * ny * nz)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 24) as u8
        })
        .collect();
    let raw = scratch("average.raw");
    std::fs::write(&raw, &voxels).unwrap();
    let out = scratch("average.png");
    let o = volshade(&[
        "render",
        raw.to_str().unwrap(),
        "--raw-dims",
        "24,20,12",
        "--window",
        "0:255",
        "--orient",
        "none",
        "--blend",
        "average",
        "--size",
        "24x20",
        "--zoom",
        "1",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (w, h, pixels) = volshade_formats::png::read_grey(&out).unwrap();
    assert_eq!((w, h), (24, 20));
    for y in 0..ny {
        for x in 0..nx {
            let sum: u32 = (0..nz).map(|z| voxels[x + nx * (y + ny * z)] as u32).sum();
            let want = (sum as f64 / nz as f64).round() as u8;
            assert_eq!(pixels[x + nx * y], want, "({x}, {y})");
        }
    }
    // A projection that does not merge across separate processing
    // elements names itself.
    let o = volshade(&[
        "render",
        "phantom:size=32",
        "--blend",
        "average",
        "--depth-cue",
        "0.5",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(
        stderr(&o).contains("--depth-cue: only with --blend mip (the blend is average)"),
        "{}",
        stderr(&o)
    );
}

/// A stand-in for ffmpeg on PATH: answers `-version`, then runs `body`
/// (its last argument, the output file, is `$out`).
fn fake_ffmpeg(name: &str, body: &str) -> PathBuf {
    let dir = scratch(&format!("ffmpeg-{name}"));
    std::fs::create_dir_all(&dir).unwrap();
    let script = dir.join("ffmpeg");
    std::fs::write(
        &script,
        format!("#!/bin/sh\n[ \"$1\" = -version ] && exit 0\nfor out; do :; done\n{body}\n"),
    )
    .unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(&script, std::fs::Permissions::from_mode(0o755)).unwrap();
    dir
}

/// `volshade animate … -o OUT.mp4` with `ffmpeg` from `dir`, given at most
/// `limit` to finish (a hang is a failure, not a wait forever).
fn animate_mp4_with(dir: &Path, out: &Path, limit: std::time::Duration) -> Output {
    let path = format!(
        "{}:{}",
        dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut child = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args([
            "animate",
            "sphere:size=32",
            "--size",
            "64x64",
            "--frames",
            "40",
            "-o",
        ])
        .arg(out)
        .env("PATH", path)
        .env("VOLSHADE_FFMPEG_STALL_SECONDS", "1")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let started = std::time::Instant::now();
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > limit {
            let _ = child.kill();
            panic!("animate to MP4 hung for {limit:?}");
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.wait_with_output().unwrap()
}

/// Issue 37 (8): ffmpeg's standard error is drained while it works (it
/// used to be read only at the end, so more than 64 KB of it deadlocked
/// both programs); an ffmpeg that fails is reported by its own first line,
/// not "Broken pipe"; one that never reads is ended, not waited on forever.
#[test]
fn issue37_8_mp4_output_through_a_chatty_a_failing_and_a_hung_ffmpeg() {
    let limit = std::time::Duration::from_secs(30);
    let out = scratch("fake.mp4");
    let chatty = fake_ffmpeg(
        "chatty",
        "head -c 300000 /dev/zero | tr '\\0' x >&2\ncat > /dev/null\nprintf 'fake mp4' > \"$out\"",
    );
    let o = animate_mp4_with(&chatty, &out, limit);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&out).unwrap(), b"fake mp4");
    std::fs::remove_file(&out).unwrap();

    let failing = fake_ffmpeg("failing", "echo \"Unknown encoder 'libx264'\" >&2\nexit 1");
    let o = animate_mp4_with(&failing, &out, limit);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(
        e.contains("Unknown encoder 'libx264'") && !e.contains("Broken pipe"),
        "{e}"
    );
    assert!(!out.exists());

    let hung = fake_ffmpeg("hung", "exec sleep 600");
    let o = animate_mp4_with(&hung, &out, limit);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("ffmpeg read no frame for 1 s"), "{e}");
    assert!(!out.exists());
}

/// Issue 37 (14 and the messages): flags that would be ignored are refused
/// by name; a spec's error quotes at most 80 characters of it and no longer
/// calls every spec a volume; a garbage VOLSHADE_CPU is refused.
#[test]
fn issue37_14_ignored_flags_are_refused_and_messages_quote_little() {
    let out = scratch("never-14.png");
    let o = out.to_str().unwrap();
    let long = format!("300:1{}", ",1:0".repeat(25_000));
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["render", "sphere:size=16", "--termination", "0.7", "-o", o],
            "--termination: only with --blend composite",
        ),
        (
            vec![
                "render",
                "sphere:size=16",
                "--blend",
                "mip",
                "--background",
                "20",
                "-o",
                o,
            ],
            "--background: only with --blend composite",
        ),
        (
            vec!["render", "sphere:size=16", "--time", "2", "-o", o],
            "--time: INPUT sphere:size=16 is a generated volume",
        ),
        (
            vec!["render", "sphere:size=16", "--window", "bone", "-o", o],
            "--window: INPUT sphere:size=16 is a generated volume",
        ),
        (
            vec!["convert", "sphere:size=16", "--time", "1", "-o", "x.nii"],
            "--time: convert writes every time point",
        ),
        (
            vec!["render", "sphere:size=16", "--preset", "mr-brian", "-o", o],
            "--preset: 'mr-brian': not a preset",
        ),
        (
            vec![
                "render",
                "sphere:size=16",
                "--blend",
                "composite",
                "--opacity",
                &long,
                "-o",
                o,
            ],
            "--opacity: '300:1,1:0",
        ),
    ];
    for (args, needle) in &cases {
        let r = volshade(args);
        let e = stderr(&r);
        assert!(!r.status.success(), "{args:?} succeeded");
        assert_eq!(e.trim_end().lines().count(), 1, "{e}");
        assert!(e.contains(needle), "{args:?}: {e}");
        assert!(!e.contains("volume '"), "{e}");
        assert!(e.len() < 400, "{} bytes: {}", e.len(), &e[..200]);
        assert!(!out.exists());
    }
    let r = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args(["render", "sphere:size=16", "-o", o])
        .env("VOLSHADE_CPU", "fastest")
        .output()
        .unwrap();
    assert_eq!(r.status.code(), Some(2));
    assert!(
        stderr(&r).contains("VOLSHADE_CPU is not a SIMD level"),
        "{}",
        stderr(&r)
    );
    assert!(!out.exists());
}

/// An unoriented 8-bit NRRD of `n`³ voxels, voxel (x, y, z) = `value`,
/// x fastest: how a test states a scan with no orientation.
fn unoriented_nrrd(name: &str, n: usize, value: impl Fn(f64, f64, f64) -> u8) -> PathBuf {
    let mut file = format!(
        "NRRD0004\ntype: uint8\ndimension: 3\nsizes: {n} {n} {n}\nspacings: 1 1 1\nencoding: raw\n\n"
    )
    .into_bytes();
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                file.push(value(x as f64, y as f64, z as f64));
            }
        }
    }
    let path = scratch(name);
    std::fs::write(&path, &file).unwrap();
    path
}

/// An axial stack in DICOM row order (rows run toward posterior, columns
/// toward the patient's left), written as NRRD with no orientation: the
/// default reading takes it as LPS, as ITK and 3D Slicer do, so the
/// frontal view shows its anterior side; `--assume-orientation RAS` shows
/// the other; `info` and `--json` say what was assumed.
#[test]
fn an_unoriented_nrrd_stack_in_dicom_row_order_is_shown_from_the_front() {
    // A small sphere at low rows (anterior in DICOM order) in front of a
    // large one at high rows (posterior), both on the stack's axis.
    let inside = |x: f64, y: f64, z: f64, c: [f64; 3], r: f64| {
        (x - c[0]).powi(2) + (y - c[1]).powi(2) + (z - c[2]).powi(2) < r * r
    };
    let path = unoriented_nrrd("dicom-order.nrrd", 64, |x, y, z| {
        let small = inside(x, y, z, [32.0, 14.0, 32.0], 8.0);
        let large = inside(x, y, z, [32.0, 42.0, 32.0], 18.0);
        if small || large {
            200
        } else {
            0
        }
    });
    let input = path.to_str().unwrap();
    // The mean grey on a ring just inside the small sphere's silhouette:
    // dark where the small sphere is in front (its rim grazes the view),
    // bright where the large sphere's face hides it.
    let ring = |extra: &[&str]| -> (f64, serde_json::Value) {
        let out = scratch("dicom-order.png");
        let mut args = vec![
            "render",
            input,
            "--size",
            "160x160",
            "--threshold",
            "100",
            "--json",
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = volshade(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let zoom = json["zoom"].as_f64().unwrap();
        let (w, h, pixels) = volshade_formats::png::read_grey(&out).unwrap();
        let radius = 0.92 * 8.0 * zoom;
        let (mut sum, mut count) = (0.0, 0.0);
        for k in 0..360 {
            let a = (k as f64).to_radians();
            let (x, y) = (
                w as f64 / 2.0 + radius * a.cos(),
                h as f64 / 2.0 + radius * a.sin(),
            );
            sum += pixels[x as usize + w * y as usize] as f64;
            count += 1.0;
        }
        (sum / count, json)
    };
    let (front, json) = ring(&[]);
    assert_eq!(json["assumed_orientation"], "LPS");
    let (back, json) = ring(&["--assume-orientation", "RAS"]);
    assert_eq!(json["assumed_orientation"], "RAS");
    assert!(
        front + 40.0 < back,
        "the small anterior sphere's rim: {front:.0} from the front, {back:.0} hidden"
    );
    let o = volshade(&["info", input]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("assumed LPS"), "{text}");
    // Seen from above, as clinical viewers show it: anterior (the small
    // sphere) up, posterior (the large one) down.
    let out = scratch("superior.png");
    let o = volshade(&[
        "render",
        input,
        "--view",
        "superior",
        "--threshold",
        "100",
        "--size",
        "160x160",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (w, h, pixels) = volshade_formats::png::read_grey(&out).unwrap();
    let half = w * h / 2;
    let (top, bottom) = (
        pixels[..half].iter().filter(|&&p| p > 0).count(),
        pixels[half..].iter().filter(|&&p| p > 0).count(),
    );
    // The large sphere crosses the middle row; most of it is below.
    assert!(
        3 * top < 2 * bottom,
        "covered above {top}, below {bottom}: anterior must be up"
    );
    // A file that states its orientation is not overridden.
    let stated = scratch("stated.nrrd");
    let mut file = b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nspace: left-posterior-superior\nspace directions: (1,0,0) (0,1,0) (0,0,1)\nencoding: raw\n\n".to_vec();
    file.extend_from_slice(&[0; 8]);
    std::fs::write(&stated, &file).unwrap();
    let o = volshade(&[
        "info",
        stated.to_str().unwrap(),
        "--assume-orientation",
        "RAS",
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("states its orientation"),
        "{}",
        stderr(&o)
    );
}

/// The automatic window stretches 8-bit scans to their percentiles like
/// every other type, so `mr-brain` on a brain whose values end at 130 is
/// not drawn dim (its lit boundary reaches grey 200); a window that leaves everything black says so in one
/// line naming the window and the data's range.
#[test]
fn eight_bit_scans_are_windowed_to_their_range_and_a_black_window_is_named() {
    let path = unoriented_nrrd("brain8.nrrd", 64, |x, y, z| {
        let r = ((x - 31.5).powi(2) + (y - 31.5).powi(2) + (z - 31.5).powi(2)).sqrt();
        let v = if r < 20.0 {
            100.0 + 30.0 * (x / 3.0).sin()
        } else {
            130.0 * (1.0 - (r - 20.0) / 4.0)
        };
        v.clamp(0.0, 130.0) as u8
    });
    let input = path.to_str().unwrap();
    let brightest = |extra: &[&str]| -> (u8, serde_json::Value) {
        let out = scratch("brain8.png");
        let mut args = vec![
            "render",
            input,
            "--preset",
            "mr-brain",
            "--size",
            "128x128",
            "--json",
            "-o",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let o = volshade(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let (_, _, grey) = volshade_formats::png::read_grey(&out).unwrap();
        (grey.into_iter().max().unwrap(), json)
    };
    let (stretched, json) = brightest(&[]);
    assert_eq!(
        json["window"][1].as_f64().unwrap(),
        129.0,
        "{}",
        json["window"]
    );
    let (as_stored, _) = brightest(&["--window", "0:255"]);
    assert!(
        stretched >= 200 && stretched as u32 >= as_stored as u32 + 80,
        "{stretched} against {as_stored} as stored"
    );
    let o = volshade(&[
        "render",
        input,
        "--window",
        "bone",
        "-o",
        scratch("black.png").to_str().unwrap(),
    ]);
    let e = stderr(&o);
    assert!(
        e.contains("warning:")
            && e.contains("300:1500")
            && e.contains("0..129")
            && e.lines().count() == 1,
        "{e}"
    );
}

/// A sheared grid (axes not at right angles, as a tilted gantry writes)
/// is not silently orthogonalised: rendering refuses it naming the angle,
/// `info` prints it, `--orient none` reads the stored axes.
#[test]
fn a_sheared_grid_is_named_not_orthogonalised() {
    let path = scratch("sheared.nrrd");
    let mut file = b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 8 8 8\nspace: left-posterior-superior\nspace directions: (1,0,0) (0.2,1,0) (0,0,1)\nencoding: raw\n\n".to_vec();
    file.extend((0..512).map(|i| if i % 64 > 20 { 200u8 } else { 0 }));
    std::fs::write(&path, &file).unwrap();
    let input = path.to_str().unwrap();
    let out = scratch("sheared.png");
    let o = volshade(&["render", input, "-o", out.to_str().unwrap()]);
    assert!(!o.status.success() && !out.exists());
    let e = stderr(&o);
    assert!(
        e.contains("sheared.nrrd") && e.contains("78.69°") && e.lines().count() == 1,
        "{e}"
    );
    let o = volshade(&["info", input]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("78.69°"));
    let o = volshade(&[
        "render",
        input,
        "--orient",
        "none",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
}

#[test]
fn composite_is_pre_integrated_unless_asked_or_cut() {
    let json = |extra: &[&str]| {
        let out = scratch("integration.png");
        let mut args = vec!["render", "phantom:size=40", "--preset", "ct-bone", "--json"];
        args.extend(extra);
        args.extend(["-o", out.to_str().unwrap()]);
        let o = volshade(&args);
        assert!(o.status.success(), "{extra:?}: {}", stderr(&o));
        let line: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        (
            line["integration"].as_str().unwrap().to_string(),
            std::fs::read(&out).unwrap(),
        )
    };
    let (default, integrated) = json(&[]);
    assert_eq!(default, "pre-integrated");
    let (asked, classified) = json(&["--integration", "pre-classified"]);
    assert_eq!(asked, "pre-classified");
    assert_ne!(
        integrated, classified,
        "the two orders draw different pictures"
    );
    let (cut, _) = json(&["--cut", "box:0,0,0,20,20,20"]);
    assert_eq!(cut, "pre-classified", "cut-aways composite pre-classified");
    // Only composite takes it.
    let o = volshade(&[
        "render",
        "phantom:size=40",
        "--integration",
        "pre-classified",
        "-o",
        "x.png",
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("--integration: only with --blend composite"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn issue37_messages_name_the_flag_once_in_one_line() {
    let line = |args: &[&str]| {
        let o = volshade(args);
        assert!(!o.status.success(), "{args:?}");
        let e = stderr(&o);
        assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
        e
    };
    let e = line(&["render", "sphere"]);
    assert!(e.contains("not provided: --output"), "{e}");
    let e = line(&["render", "phantom", "--exact-normals", "-o", "x.png"]);
    assert!(
        e.contains("--exact-normals: only the generated solids"),
        "{e}"
    );
    let e = line(&["hwsim", "sphere:size=16", "--index", "cube"]);
    assert!(e.starts_with("error: --index:"), "{e}");
    let e = line(&["render", "sphere:size=1290", "-o", "x.png"]);
    assert!(
        e.contains("size 1290 is outside 1..=1024") && !e.contains("volume '"),
        "{e}"
    );
    let e = line(&[
        "render",
        "sphere:size=16",
        "--orient",
        "none",
        "-o",
        "x.png",
    ]);
    assert!(
        e.contains("--orient: INPUT sphere:size=16 is a generated volume"),
        "{e}"
    );
    // A write error names the OS error once.
    let full = std::fs::OpenOptions::new()
        .write(true)
        .open("/dev/full")
        .unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args(["render", "sphere:size=16", "-o", "-"])
        .stdout(full)
        .output()
        .unwrap();
    let e = stderr(&o);
    assert!(!o.status.success());
    assert_eq!(e.matches("os error 28").count(), 1, "{e}");
}

#[test]
fn issue37_17_info_describes_the_gradient_vector_image() {
    let g = scratch("vector-info.nii.gz");
    let o = volshade(&["gradient", "sphere:size=16", "-o", g.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = volshade(&["info", g.to_str().unwrap(), "--json"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let line: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(line["components"], 3);
    assert_eq!(line["dims"], serde_json::json!([16, 16, 16]));
    assert_eq!(line["type"], "i16");
    let o = volshade(&["info", g.to_str().unwrap()]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("vector image") && text.contains("3 components"),
        "{text}"
    );
}
