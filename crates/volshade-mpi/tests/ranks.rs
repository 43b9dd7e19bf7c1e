//! `mpirun -np N volshade-mpi …` against single-process `volshade`: the
//! same bytes for any rank count, volumes larger than one rank's memory
//! limit, and failures that end every rank with one line.
//!
//! Needs `mpirun` (Debian's openmpi-bin) and the `volshade` binary of the
//! main workspace (`VOLSHADE_BIN`, or `target/debug/volshade` beside this
//! crate). The tests are `#[ignore]`d with those needs, so a run without
//! them reports them as not run; `--run-ignored all` (as `.ci/run`) runs
//! them, and a missing mpirun fails.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn mpi_available() -> bool {
    let found = Command::new("mpirun")
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        found,
        "this test needs mpirun (apt-get install openmpi-bin)"
    );
    found
}

fn volshade() -> PathBuf {
    let path = std::env::var_os("VOLSHADE_BIN")
        .map(PathBuf::from)
        .unwrap_or_else(|| {
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/debug/volshade")
        });
    assert!(
        path.exists(),
        "{} is missing: build the main workspace first (cargo build), or set VOLSHADE_BIN",
        path.display()
    );
    path
}

fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("volshade-mpi-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Run `command`, killing it after `limit`; the output and how long it took.
fn run_within(mut command: Command, limit: Duration) -> (Output, Duration) {
    let started = Instant::now();
    let mut child = command
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the command starts");
    while child.try_wait().unwrap().is_none() {
        if started.elapsed() > limit {
            let _ = child.kill();
            panic!("{command:?} did not end within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    (child.wait_with_output().unwrap(), started.elapsed())
}

fn mpirun_command(ranks: usize) -> Command {
    let mut c = Command::new("mpirun");
    c.env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .args(["--oversubscribe", "-np", &ranks.to_string()]);
    c
}

/// `mpirun -np ranks volshade-mpi args…`.
fn mpi(ranks: usize, args: &[&str]) -> Output {
    let mut c = mpirun_command(ranks);
    c.arg(env!("CARGO_BIN_EXE_volshade-mpi")).args(args);
    run_within(c, Duration::from_secs(300)).0
}

/// `volshade` with `args`; a render draws the paper's voxel surfaces and
/// composites pre-classified, as separate processing elements do.
fn single(args: &[&str]) -> Output {
    let mut c = Command::new(volshade());
    c.args(args);
    if args.first() == Some(&"render") {
        c.args(["--surface", "voxel"]);
        if args.iter().any(|a| *a == "composite" || *a == "--preset") {
            c.args(["--integration", "pre-classified"]);
        }
    }
    run_within(c, Duration::from_secs(300)).0
}

/// A failed run's one line of its own on standard error (mpirun adds its
/// notice around it), checked to be the only one.
fn failure_line(run: &Output, what: &str) -> String {
    assert!(!run.status.success(), "{what}: the run failed");
    let e = String::from_utf8_lossy(&run.stderr);
    let ours: Vec<&str> = e
        .lines()
        .filter(|l| l.starts_with("volshade-mpi:"))
        .collect();
    assert_eq!(ours.len(), 1, "{what}: one line of ours: {e}");
    ours[0].to_string()
}

fn ok(output: &Output, what: &str) {
    assert!(
        output.status.success(),
        "{what}: {}\n{}",
        output.status,
        String::from_utf8_lossy(&output.stderr)
    );
}

/// Render `input` with `flags` by `volshade render` and by `volshade-mpi
/// render` on each rank count: the same bytes.
fn same_bytes(dir: &Path, input: &str, flags: &[&str], rank_counts: &[usize]) {
    let expected = dir.join("single.png");
    let mut args = vec!["render", input, "-o", expected.to_str().unwrap()];
    args.extend_from_slice(flags);
    ok(
        &single(&args),
        &format!("volshade render {input} {flags:?}"),
    );
    let expected = std::fs::read(&expected).unwrap();
    for &n in rank_counts {
        let out = dir.join(format!("ranks{n}.png"));
        let mut args = vec!["render", input, "-o", out.to_str().unwrap()];
        args.extend_from_slice(flags);
        ok(&mpi(n, &args), &format!("{n} ranks: {input} {flags:?}"));
        assert!(
            std::fs::read(&out).unwrap() == expected,
            "{n} ranks: {input} {flags:?}: the image differs from volshade render's"
        );
    }
}

#[ignore = "needs mpirun (apt-get install openmpi-bin); run with --run-ignored all"]
#[test]
fn generated_volumes_give_one_process_bytes_on_one_to_four_ranks() {
    if !mpi_available() {
        return;
    }
    let dir = scratch("generated");
    let cases: [(&str, &[&str]); 10] = [
        (
            "phantom:size=72",
            &["--blend", "composite", "--rotate", "20,-30,0"],
        ),
        (
            "vessels:size=64,72,80",
            &[
                "--preset",
                "ct-angio",
                "--rotate",
                "0,80,10",
                "--termination",
                "0.9",
            ],
        ),
        ("vessels:size=80", &["--blend", "mip"]),
        (
            "vessels:size=72,64,90",
            &[
                "--blend",
                "mip",
                "--colour",
                "hot",
                "--depth-cue",
                "0.3",
                "--rotate",
                "0,80,10",
            ],
        ),
        (
            "phantom:size=64",
            &["--blend", "minip", "--rotate", "75,0,20"],
        ),
        ("sphere", &[]),
        (
            "torus:size=96,80,72",
            &["--rotate", "30,-40,10", "--estimator", "cubic"],
        ),
        (
            "phantom:size=96",
            &[
                "--rotate",
                "10,100,-20",
                "--axis-lights",
                "+z,-x",
                "--shadows",
            ],
        ),
        (
            "phantom:size=80,72,90",
            &[
                "--view",
                "left",
                "--axis-lights",
                "-z,+y",
                "--shadows",
                "--cut",
                "box:0,0,0,40,36,45",
                "--cut-units",
                "voxels",
                "--zoom",
                "2",
            ],
        ),
        (
            "vessels:size=64",
            &[
                "--rotate",
                "-60,20,45",
                "--cut",
                "halfspace:1,1,0,70",
                "--cut-shows",
                "surface",
                "--lut",
                "off",
            ],
        ),
    ];
    for (input, flags) in cases {
        same_bytes(&dir, input, flags, &[1, 2, 3, 4]);
    }
}

#[ignore = "needs mpirun (apt-get install openmpi-bin) and VOLSHADE_DATA; run with --run-ignored all"]
#[test]
fn real_scans_give_one_process_bytes_on_several_ranks() {
    if !mpi_available() {
        return;
    }
    let Some(data) = std::env::var_os("VOLSHADE_DATA").map(PathBuf::from) else {
        panic!("this test needs VOLSHADE_DATA: the folder of the real scans");
    };
    let ct = data.join("ct-head/ct-head.nhdr");
    let colin = data.join("colin27/ch2.nii.gz");
    let dicom = data.join("mr-dicom-series");
    for path in [&ct, &colin, &dicom] {
        assert!(
            path.exists(),
            "VOLSHADE_DATA is set but {} is missing",
            path.display()
        );
    }
    let dir = scratch("scans");
    let (ct, colin, dicom) = (
        ct.to_str().unwrap(),
        colin.to_str().unwrap(),
        dicom.to_str().unwrap(),
    );
    // The CT streams a slab per rank (planes inserted on each); colin27
    // (gzip) and the DICOM series are scattered by rank 0.
    same_bytes(&dir, ct, &[], &[2, 3, 4]);
    same_bytes(
        &dir,
        ct,
        &[
            "--view",
            "left",
            "--axis-lights",
            "anterior,superior",
            "--shadows",
            "--cut",
            "box:0,0,0,128,128,60",
            "--cut-units",
            "voxels",
        ],
        &[3],
    );
    same_bytes(
        &dir,
        ct,
        &[
            "--view",
            "superior",
            "--axis-lights",
            "superior",
            "--shadows",
            "--interpolate",
            "cubic",
        ],
        &[4],
    );
    same_bytes(&dir, colin, &["--rotate", "20,30,0"], &[2, 3]);
    same_bytes(&dir, ct, &["--blend", "mip", "--view", "left"], &[3]);
    same_bytes(
        &dir,
        ct,
        &["--preset", "ct-skin-over-bone", "--view", "left"],
        &[2, 4],
    );
    same_bytes(
        &dir,
        dicom,
        &["--blend", "composite", "--colour", "viridis"],
        &[3],
    );
    same_bytes(
        &dir,
        colin,
        &[
            "--blend", "minip", "--rotate", "75,0,20", "--colour", "viridis",
        ],
        &[2],
    );
    same_bytes(
        &dir,
        dicom,
        &["--estimator", "cubic", "--view", "posterior"],
        &[3],
    );
}

#[ignore = "needs mpirun (apt-get install openmpi-bin); run with --run-ignored all"]
#[test]
fn a_volume_over_one_ranks_memory_limit_renders_on_four() {
    if !mpi_available() {
        return;
    }
    let dir = scratch("limit");
    // 160³ voxels, 4 MB: read from a .nii a slab at a time, and generated.
    let nii = dir.join("phantom.nii");
    let nii = nii.to_str().unwrap();
    ok(
        &single(&["convert", "phantom:size=160", "-o", nii]),
        "convert",
    );
    let limit = "2000000";
    for input in [nii, "phantom:size=160"] {
        let one = mpi(
            1,
            &[
                "render",
                input,
                "-o",
                dir.join("one.png").to_str().unwrap(),
                "--memory-limit",
                limit,
            ],
        );
        let line = failure_line(&one, &format!("{input}: one rank holds it all"));
        assert!(
            line.contains("rank 0:") && line.contains("--memory-limit 2000000"),
            "{line}"
        );
        assert!(!dir.join("one.png").exists(), "no output after a failure");
        same_bytes(
            &dir,
            input,
            &["--rotate", "15,60,0", "--axis-lights", "-z", "--shadows"],
            &[],
        );
        let four = dir.join("four.png");
        ok(
            &mpi(
                4,
                &[
                    "render",
                    input,
                    "-o",
                    four.to_str().unwrap(),
                    "--memory-limit",
                    limit,
                    "--rotate",
                    "15,60,0",
                    "--axis-lights",
                    "-z",
                    "--shadows",
                ],
            ),
            "four ranks under the limit",
        );
        assert!(std::fs::read(&four).unwrap() == std::fs::read(dir.join("single.png")).unwrap());
    }
}

#[ignore = "needs mpirun (apt-get install openmpi-bin); run with --run-ignored all"]
#[test]
fn a_compressed_file_over_the_limit_says_how_to_stream_it() {
    if !mpi_available() {
        return;
    }
    let dir = scratch("gz-limit");
    let gz = dir.join("phantom.nii.gz");
    ok(
        &single(&["convert", "phantom:size=160", "-o", gz.to_str().unwrap()]),
        "convert",
    );
    let out = dir.join("out.png");
    let run = mpi(
        4,
        &[
            "render",
            gz.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--memory-limit",
            "2000000",
        ],
    );
    let line = failure_line(&run, "the run");
    assert!(
        line.contains("rank 0:")
            && line.contains("--memory-limit 2000000")
            && line.contains("volshade convert"),
        "{}",
        line
    );
    assert!(!out.exists());
    // Under a limit that holds it, rank 0 scatters it: volshade render's bytes.
    same_bytes(&dir, gz.to_str().unwrap(), &["--rotate", "10,20,0"], &[3]);
}

#[ignore = "needs mpirun (apt-get install openmpi-bin); run with --run-ignored all"]
#[test]
fn a_file_only_one_rank_cannot_hold_ends_every_rank_naming_it() {
    if !mpi_available() {
        return;
    }
    let dir = scratch("one-rank");
    // 10 planes on 3 ranks: owned 3, 3, 4; held with 4 ghosts a side
    // (farid5's two, and two for inserted planes): 7, 10 and 8 planes.
    let nii = dir.join("v.nii");
    ok(
        &single(&[
            "convert",
            "phantom:size=40,40,10",
            "-o",
            nii.to_str().unwrap(),
        ]),
        "convert",
    );
    let plane = 40 * 40;
    let limit = (9 * plane).to_string();
    let out = dir.join("out.png");
    let started = Instant::now();
    let run = mpi(
        3,
        &[
            "render",
            nii.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--memory-limit",
            &limit,
        ],
    );
    assert!(started.elapsed() < Duration::from_secs(60));
    let line = failure_line(&run, "the run");
    assert!(
        line.contains("rank 1:") && line.contains("v.nii"),
        "{}",
        line
    );
    assert!(!out.exists());
}

#[ignore = "needs mpirun (apt-get install openmpi-bin); run with --run-ignored all"]
#[test]
fn a_rank_that_dies_ends_the_run_without_a_hang() {
    if !mpi_available() {
        return;
    }
    // Rank 1 is killed a second into a long benchmark; the others are
    // blocked in a collective waiting for it.
    let script = format!(
        "if [ \"$OMPI_COMM_WORLD_RANK\" = 1 ]; then (sleep 1; kill -9 $$) & fi; exec {} bench phantom:size=192 --frames 1000 --timeout 60",
        env!("CARGO_BIN_EXE_volshade-mpi")
    );
    let mut c = mpirun_command(3);
    c.args(["sh", "-c", &script]);
    let (run, took) = run_within(c, Duration::from_secs(120));
    assert!(!run.status.success());
    assert!(took < Duration::from_secs(90), "ended after {took:?}");
    let e = String::from_utf8_lossy(&run.stderr);
    assert!(
        e.contains("rank 1") && (e.contains("signal 9") || e.contains("Killed")),
        "{e}"
    );
}

#[ignore = "needs mpirun (apt-get install openmpi-bin); run with --run-ignored all"]
#[test]
fn bad_flags_give_one_line_and_no_output() {
    if !mpi_available() {
        return;
    }
    let dir = scratch("flags");
    let out = dir.join("x.png");
    for args in [
        vec![
            "render",
            "sphere",
            "-o",
            out.to_str().unwrap(),
            "--memory-limit",
            "0",
        ],
        vec![
            "render",
            "sphere",
            "-o",
            out.to_str().unwrap(),
            "--estimator",
            "nope",
        ],
        vec![
            "render",
            "sphere",
            "-o",
            dir.join("x.txt").to_str().unwrap(),
        ],
        vec!["render", "/no/such/file.nii", "-o", out.to_str().unwrap()],
        vec![
            "render",
            "sphere",
            "-o",
            out.to_str().unwrap(),
            "--depth-cue",
            "0.5",
        ],
    ] {
        failure_line(&mpi(2, &args), &format!("{args:?}"));
        assert!(!out.exists());
    }
    // Issue 37 (13): standard output under mpirun is a terminal of
    // mpirun's, so `-o -` says that, for render and animate alike; an
    // average does not merge across ranks and says so.
    for args in [
        vec!["render", "sphere:size=16", "-o", "-"],
        vec!["animate", "sphere:size=16", "--frames", "2", "-o", "-"],
    ] {
        let run = mpi(2, &args);
        let e = failure_line(&run, &format!("{args:?}"));
        assert!(e.contains("not available under mpirun"), "{e}");
        assert!(run.stdout.is_empty(), "{args:?} wrote to standard output");
    }
    let run = mpi(
        2,
        &[
            "render",
            "sphere:size=16",
            "--blend",
            "average",
            "-o",
            out.to_str().unwrap(),
        ],
    );
    let e = failure_line(&run, "--blend average");
    assert!(e.contains("average"), "{e}");
    assert!(!out.exists());
    // More ranks than planes.
    let run = mpi(3, &["render", "sphere:size=2", "-o", out.to_str().unwrap()]);
    let e = String::from_utf8_lossy(&run.stderr);
    assert!(e.contains("2 planes cannot be split among 3 ranks"), "{e}");
}

#[ignore = "needs mpirun (apt-get install openmpi-bin); run with --run-ignored all"]
#[test]
fn a_turntable_on_ranks_is_volshade_animates() {
    if !mpi_available() {
        return;
    }
    let dir = scratch("animate");
    let one = dir.join("one.png");
    let flags = [
        "--turntable",
        "360",
        "--frames",
        "6",
        "--size",
        "128x128",
        "--axis-lights",
        "+x,-z",
        "--shadows",
    ];
    let mut args = vec!["animate", "phantom:size=64", "-o", one.to_str().unwrap()];
    args.extend_from_slice(&flags);
    ok(&single(&args), "volshade animate");
    let three = dir.join("three.png");
    let mut args = vec!["animate", "phantom:size=64", "-o", three.to_str().unwrap()];
    args.extend_from_slice(&flags);
    ok(&mpi(3, &args), "volshade-mpi animate");
    assert!(std::fs::read(&one).unwrap() == std::fs::read(&three).unwrap());
}

#[ignore = "needs mpirun (apt-get install openmpi-bin); run with --run-ignored all"]
#[test]
fn bench_reports_each_stage() {
    if !mpi_available() {
        return;
    }
    let run = mpi(
        2,
        &[
            "bench",
            "phantom:size=64",
            "--frames",
            "3",
            "--size",
            "128x128",
        ],
    );
    ok(&run, "bench");
    let line = String::from_utf8_lossy(&run.stdout);
    let v: serde_json::Value = serde_json::from_str(line.trim()).unwrap();
    assert_eq!(v["ranks"], 2);
    for key in [
        "frame_ms",
        "element_ms_max",
        "exchange_ms",
        "gather_ms",
        "load_ms",
    ] {
        assert!(v[key].as_f64().is_some_and(|t| t >= 0.0), "{key}: {v}");
    }
    assert!(v["bytes_sent_per_frame"].as_u64().unwrap() > 0);
}

#[ignore = "needs mpirun (apt-get install openmpi-bin); run with --run-ignored all"]
#[test]
fn a_1024_cubed_sphere_made_per_rank_renders_under_a_quarter_of_its_size_a_rank() {
    if !mpi_available() {
        return;
    }
    // 1 GiB of voxels; each of four ranks makes and holds 256 planes and
    // its ghosts (under 300 MB), and the frame is volshade render's.
    let dir = scratch("sphere1024");
    let flags = [
        "--size",
        "256x256",
        "--rotate",
        "30,20,0",
        "--axis-lights",
        "+x,-z",
        "--shadows",
    ];
    let four = dir.join("four.png");
    let mut args = vec![
        "render",
        "sphere:size=1024",
        "-o",
        four.to_str().unwrap(),
        "--memory-limit",
        "300000000",
    ];
    args.extend_from_slice(&flags);
    ok(&mpi(4, &args), "four ranks");
    let one = dir.join("one.png");
    let mut args = vec!["render", "sphere:size=1024", "-o", one.to_str().unwrap()];
    args.extend_from_slice(&flags);
    ok(&single(&args), "volshade render");
    assert!(std::fs::read(&four).unwrap() == std::fs::read(&one).unwrap());
}

#[ignore = "needs mpirun (apt-get install openmpi-bin); run with --run-ignored all"]
#[test]
fn a_run_past_its_timeout_ends_with_one_line() {
    if !mpi_available() {
        return;
    }
    // A benchmark far longer than two seconds: every rank's watchdog ends it.
    let started = Instant::now();
    let run = mpi(
        2,
        &[
            "bench",
            "phantom:size=160",
            "--frames",
            "1000",
            "--timeout",
            "2",
        ],
    );
    assert!(!run.status.success());
    assert!(
        started.elapsed() < Duration::from_secs(60),
        "{:?}",
        started.elapsed()
    );
    let e = String::from_utf8_lossy(&run.stderr);
    assert!(
        e.lines()
            .any(|l| l.starts_with("volshade-mpi: rank ")
                && l.contains("no result after --timeout 2 s")),
        "{e}"
    );
}
