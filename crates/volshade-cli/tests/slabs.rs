//! Rendering straight from the file, one slab of planes at a time
//! (`--slabs`, `--memory-limit`): the same bytes as the file loaded whole
//! and rendered as separate elements draw (voxel surfaces, pre-classified
//! composites), for every blend, format and slab count.

use std::process::Output;

mod support;

use support::{scratch, volshade};

fn ok(args: &[&str]) -> Output {
    let o = volshade(args);
    assert!(
        o.status.success(),
        "volshade {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn json(o: &Output) -> serde_json::Value {
    serde_json::from_slice(&o.stdout).expect("one line of JSON")
}

/// Signed 16-bit samples of a CT-like volume (air −1000, a shell and a
/// core), little-endian, x fastest.
fn ct_like(dims: [usize; 3]) -> Vec<u8> {
    let mut out = Vec::with_capacity(2 * dims.iter().product::<usize>());
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                let c = |v: usize, n: usize| (v as f64 + 0.5) / n as f64 - 0.5;
                let r =
                    (c(x, dims[0]).powi(2) + c(y, dims[1]).powi(2) + c(z, dims[2]).powi(2)).sqrt();
                let ripple = ((x * 7 + y * 3 + z * 5) % 13) as f64 * 9.0;
                let hu = if r < 0.2 {
                    900.0 + ripple
                } else if r < 0.4 {
                    40.0 + ripple
                } else {
                    -1000.0 + ripple
                };
                out.extend_from_slice(&(hu as i16).to_le_bytes());
            }
        }
    }
    out
}

/// `render` of `input` with `flags`, whole and in `slabs` slabs: the PNG
/// bytes and the JSON lines.
fn whole_and_slabs(
    input: &[&str],
    flags: &[&str],
    slabs: &[&str],
) -> [(Vec<u8>, serde_json::Value); 2] {
    [&[][..], slabs].map(|extra| {
        let out = scratch(&format!("out-{}.png", extra.len()));
        let out_text = out.display().to_string();
        let mut args = vec!["render"];
        args.extend_from_slice(input);
        args.extend_from_slice(flags);
        args.extend_from_slice(extra);
        args.extend_from_slice(&["-o", &out_text, "--json", "--threads", "2"]);
        let o = ok(&args);
        (std::fs::read(&out).unwrap(), json(&o))
    })
}

#[test]
fn every_blend_from_the_file_a_slab_at_a_time_equals_the_file_loaded_whole() {
    let dims = [40, 36, 30];
    let raw = scratch("ct.raw");
    std::fs::write(&raw, ct_like(dims)).unwrap();
    let raw_text = raw.display().to_string();
    let raw_input = |spacing: &'static str| {
        vec![
            raw_text.clone(),
            "--raw-dims".into(),
            "40,36,30".into(),
            "--raw-type".into(),
            "i16".into(),
            "--raw-spacing".into(),
            spacing.into(),
        ]
    };
    // The same samples as .nii, NRRD with a detached header, MetaImage,
    // raw, and with thick slices (planes inserted) — and a generated volume.
    let mut inputs: Vec<Vec<String>> = Vec::new();
    for name in ["ct.nii", "ct.nhdr", "ct.mha"] {
        let path = scratch(name).display().to_string();
        let mut args: Vec<String> = vec!["convert".into()];
        args.extend(raw_input("0.8,0.8,0.8"));
        args.extend(["-o".into(), path.clone()]);
        ok(&args.iter().map(String::as_str).collect::<Vec<_>>());
        inputs.push(vec![path]);
    }
    inputs.push(raw_input("0.8,0.8,0.8"));
    inputs.push(raw_input("0.7,0.7,2.3"));
    inputs.push(vec!["phantom:size=48,44,40".into()]);
    let blends: [&[&str]; 7] = [
        &["--surface", "voxel"],
        &[
            "--surface",
            "voxel",
            "--rotate",
            "160,-30,20",
            "--estimator",
            "cubic",
        ],
        &[
            "--surface",
            "voxel",
            "--axis-lights",
            "+z,-x",
            "--shadows",
            "--rotate",
            "20,70,0",
        ],
        &["--blend", "mip", "--rotate", "10,100,0", "--zoom", "3"],
        &["--blend", "minip", "--rotate", "-40,0,170"],
        &[
            "--preset",
            "ct-bone",
            "--integration",
            "pre-classified",
            "--rotate",
            "0,-80,30",
        ],
        &[
            "--blend",
            "composite",
            "--integration",
            "pre-classified",
            "--opacity",
            "100:0,200:0.8",
            "--window",
            "-1000:1000",
            "--threshold",
            "90",
            "--framing",
            "volume",
        ],
    ];
    let mut compared = 0;
    for (i, input) in inputs.iter().enumerate() {
        let input: Vec<&str> = input.iter().map(String::as_str).collect();
        let generated = input[0].starts_with("phantom");
        for (b, flags) in blends.iter().enumerate() {
            if generated && flags.contains(&"--window") {
                continue;
            }
            let slabs = ["1", "3", "7"][(i + b) % 3];
            let [(whole, w), (slabbed, s)] = whole_and_slabs(&input, flags, &["--slabs", slabs]);
            assert_eq!(whole, slabbed, "{input:?} {flags:?}, {slabs} slabs");
            assert_eq!(s["slabs"], slabs.parse::<u64>().unwrap(), "{input:?}");
            for key in [
                "threshold",
                "window",
                "volume",
                "spacing",
                "framing",
                "interpolated",
                "assumed_orientation",
            ] {
                assert_eq!(w[key], s[key], "{input:?} {flags:?}: {key}");
            }
            assert!(
                w["pixels_covered"].as_u64().unwrap() > 500,
                "{input:?} {flags:?} draws"
            );
            compared += 1;
        }
    }
    assert_eq!(compared, 6 * 7 - 1);
}

#[test]
fn the_memory_limit_chooses_the_slabs_or_refuses_in_one_line() {
    let input = "phantom:size=64";
    // 64 × 64 planes of 1 + 1 bytes, two 3-plane ghosts, a 128² image.
    let flags = ["--surface", "voxel", "--size", "128x128"];
    let [(whole, w), (slabbed, s)] =
        whole_and_slabs(&[input], &flags, &["--memory-limit", "1500000"]);
    assert_eq!(whole, slabbed);
    assert!(w["slabs"].is_null());
    let slabs = s["slabs"].as_u64().unwrap();
    assert!((2..=64).contains(&slabs), "{slabs} slabs");
    // Within the limit the volume is loaded whole.
    let [_, (_, within)] = whole_and_slabs(&[input], &flags, &["--memory-limit", "100000000"]);
    assert!(within["slabs"].is_null());

    let out = scratch("refused.png");
    let out_text = out.display().to_string();
    let gz = scratch("p.nii.gz");
    ok(&[
        "convert",
        "phantom:size=128",
        "-o",
        &gz.display().to_string(),
    ]);
    let gz_text = gz.display().to_string();
    for (args, says) in [
        (
            vec![input, "--memory-limit", "1048576", "--size", "2048x2048"],
            "--memory-limit 1048576",
        ),
        (
            vec![input, "--slabs", "65"],
            "--slabs 65: INPUT phantom:size=64 has 64 planes",
        ),
        (
            vec![
                input,
                "--slabs",
                "2",
                "--memory-limit",
                "1500000",
                "--size",
                "128x128",
            ],
            "needs at least",
        ),
        (
            vec![&gz_text, "--slabs", "2"],
            "cannot be read a slab at a time",
        ),
        (
            vec![&gz_text, "--memory-limit", "1048576"],
            "--memory-limit 1048576 (a compressed file is read whole",
        ),
        (vec![input, "--slabs", "0"], "--slabs"),
    ] {
        let mut a = vec!["render"];
        a.extend_from_slice(&args);
        a.extend_from_slice(&["-o", &out_text]);
        let o = volshade(&a);
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}");
        assert_eq!(e.trim().lines().count(), 1, "{args:?}: {e}");
        assert!(e.contains(says), "{args:?}: {e}");
        assert!(!out.exists(), "{args:?}: no output");
    }
}
