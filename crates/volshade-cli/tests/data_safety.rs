//! Issue 13, the writers' half, on the real program: no output replaces
//! anything but the intended regular file, and only with a complete file.
//! Each writer (render, animate, convert to every format, gradient, hwsim's
//! waveform, experiment's figures) is aimed at a symbolic link, a device, a
//! FIFO, a directory, its own input, a detached data file that is not its
//! own and a full disk; afterwards the folder must be exactly as it was.

use std::collections::BTreeMap;
use std::os::unix::fs::{FileTypeExt, MetadataExt};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn volshade_in(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("the volshade binary runs")
}

fn ok(o: &Output, what: &str) {
    assert!(
        o.status.success(),
        "{what}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// A refusal: non-zero exit, one line on stderr containing `needle`.
fn refused(o: &Output, what: &str, needle: &str) {
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{what} succeeded");
    assert_eq!(e.trim_end().lines().count(), 1, "{what}: {e}");
    assert!(
        e.contains(needle),
        "{what}: '{}' lacks '{needle}'",
        e.trim_end()
    );
}

fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("volshade-safety-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Everything in a folder, recursively: kind and content (or link target,
/// or device number), so that any change shows.
fn snapshot(dir: &Path) -> BTreeMap<PathBuf, String> {
    let mut out = BTreeMap::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let p = entry.unwrap().path();
            let m = std::fs::symlink_metadata(&p).unwrap();
            let t = m.file_type();
            let what = if t.is_symlink() {
                format!("link to {}", std::fs::read_link(&p).unwrap().display())
            } else if t.is_dir() {
                stack.push(p.clone());
                "directory".into()
            } else if t.is_fifo() {
                "fifo".into()
            } else if t.is_char_device() {
                format!("device {}", m.rdev())
            } else {
                let bytes = std::fs::read(&p).unwrap();
                format!(
                    "file of {} bytes, sum {}",
                    bytes.len(),
                    bytes.iter().map(|&b| b as u64).sum::<u64>()
                )
            };
            out.insert(p, what);
        }
    }
    out
}

fn mkfifo(path: &Path) -> bool {
    Command::new("mkfifo")
        .arg(path)
        .status()
        .is_ok_and(|s| s.success())
}

/// A small scan to read: a NIfTI made from a generated volume.
fn input_scan(dir: &Path) -> PathBuf {
    let input = dir.join("in.nii.gz");
    ok(
        &volshade_in(
            dir,
            &[
                "convert",
                "sphere:size=16,radius=6",
                "-o",
                input.to_str().unwrap(),
            ],
        ),
        "making the input",
    );
    input
}

/// Every writer, as the arguments that make it write to OUTPUT (an output
/// name with the writer's own extension).
fn writers(input: &str) -> Vec<(&'static str, &'static str, Vec<String>)> {
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let mut w = vec![
        (
            "render",
            ".png",
            s(&["render", input, "--size", "32x32", "-o", "OUTPUT"]),
        ),
        (
            "animate apng",
            ".png",
            s(&[
                "animate",
                input,
                "--turntable",
                "90",
                "--frames",
                "2",
                "--size",
                "16x16",
                "-o",
                "OUTPUT",
            ]),
        ),
        (
            "animate gif",
            ".gif",
            s(&[
                "animate",
                input,
                "--turntable",
                "90",
                "--frames",
                "2",
                "--size",
                "16x16",
                "-o",
                "OUTPUT",
            ]),
        ),
        (
            "gradient",
            ".nii.gz",
            s(&["gradient", input, "-o", "OUTPUT"]),
        ),
        (
            "hwsim --vcd",
            ".vcd",
            s(&["hwsim", "sphere:size=8,radius=3", "--vcd", "OUTPUT"]),
        ),
    ];
    for ext in [".nii", ".nii.gz", ".nrrd", ".nhdr", ".mhd", ".mha", ".raw"] {
        w.push(("convert", ext, s(&["convert", input, "-o", "OUTPUT"])));
    }
    w.push((
        "convert --grey",
        ".den",
        s(&["convert", input, "--grey", "-o", "OUTPUT"]),
    ));
    w
}

fn with_output(args: &[String], output: &Path) -> Vec<String> {
    args.iter()
        .map(|a| {
            if a == "OUTPUT" {
                output.to_str().unwrap().to_string()
            } else {
                a.clone()
            }
        })
        .collect()
}

fn run(dir: &Path, args: &[String]) -> Output {
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    volshade_in(dir, &refs)
}

/// Items 1, 3 and 5: links, devices, FIFOs, folders and the input are
/// refused by every writer, and nothing in the folder changes.
#[test]
fn issue13_1_no_writer_replaces_a_link_device_fifo_folder_or_input() {
    let dir = scratch("targets");
    let input = input_scan(&dir);
    let device_ok = Command::new("mknod")
        .arg(dir.join("null-device"))
        .args(["c", "1", "3"])
        .status()
        .is_ok_and(|s| s.success());
    if !device_ok {
        eprintln!("skipped the device-node target: mknod is not permitted here");
    }
    for (k, (name, ext, args)) in writers(input.to_str().unwrap()).into_iter().enumerate() {
        let case = dir.join(format!("case{k}"));
        std::fs::create_dir_all(&case).unwrap();
        let precious = case.join("precious.txt");
        std::fs::write(&precious, b"the user's data").unwrap();
        let mut targets: Vec<(PathBuf, &str, bool)> = Vec::new();
        // A link to a regular file: refused unless links are followed.
        let link = case.join(format!("link{ext}"));
        std::os::unix::fs::symlink(&precious, &link).unwrap();
        targets.push((link.clone(), "symbolic link", false));
        // A link to a device: refused even when following links.
        if device_ok {
            let to_device = case.join(format!("to-device{ext}"));
            std::os::unix::fs::symlink(dir.join("null-device"), &to_device).unwrap();
            targets.push((to_device.clone(), "symbolic link", false));
            targets.push((to_device, "a device", true));
        }
        let fifo = case.join(format!("fifo{ext}"));
        if mkfifo(&fifo) {
            targets.push((fifo, "a FIFO", false));
        }
        let folder = case.join(format!("folder{ext}"));
        std::fs::create_dir(&folder).unwrap();
        targets.push((folder, "a directory", false));
        // The input itself, under its own name and through a hard link.
        if ext == ".nii.gz" {
            targets.push((input.clone(), "is the input", false));
            let hard = case.join(format!("hard{ext}"));
            std::fs::hard_link(&input, &hard).unwrap();
            targets.push((hard, "is the input", false));
        }
        let before = snapshot(&dir);
        for (target, needle, follow) in &targets {
            let mut a = with_output(&args, target);
            if *follow {
                a.insert(0, "--follow-symlinks".into());
            }
            let o = run(&case, &a);
            refused(&o, &format!("{name} → {}", target.display()), needle);
            assert_eq!(
                snapshot(&dir),
                before,
                "{name} → {} changed the folder",
                target.display()
            );
        }
        // Following the link replaces the file it leads to, and keeps the link.
        let mut a = with_output(&args, &link);
        a.insert(0, "--follow-symlinks".into());
        ok(&run(&case, &a), &format!("{name} --follow-symlinks"));
        assert!(std::fs::symlink_metadata(&link)
            .unwrap()
            .file_type()
            .is_symlink());
        assert_ne!(
            std::fs::read(&precious).unwrap(),
            b"the user's data",
            "{name}"
        );
        let leftovers: Vec<_> = std::fs::read_dir(&case)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(".partial") || n.contains(".scratch"))
            .collect();
        assert!(leftovers.is_empty(), "{name}: {leftovers:?}");
    }
}

/// Item 3: every command checks the extension against what it writes;
/// `-o -` is standard output where the format can stream there.
#[test]
fn issue13_3_outputs_are_named_for_what_is_written_and_dash_is_stdout() {
    let dir = scratch("names");
    let input = input_scan(&dir);
    let i = input.to_str().unwrap();
    let before = snapshot(&dir);
    // The scan used to become a PNG, exit 0.
    refused(
        &volshade_in(&dir, &["render", i, "-o", i]),
        "render -o the scan",
        ".png",
    );
    refused(
        &volshade_in(&dir, &["render", i, "-o", "x.jpg"]),
        "render -o x.jpg",
        ".png",
    );
    refused(
        &volshade_in(&dir, &["convert", i, "-o", "x.png"]),
        "convert -o x.png",
        ".nii, .nii.gz",
    );
    refused(
        &volshade_in(&dir, &["gradient", i, "-o", "g.nrrd"]),
        "gradient -o g.nrrd",
        ".nii",
    );
    refused(
        &volshade_in(&dir, &["gradient", i, "-o", "-"]),
        "gradient -o -",
        ".nii",
    );
    refused(
        &volshade_in(&dir, &["hwsim", "sphere:size=8", "--vcd", "w.txt"]),
        "hwsim --vcd w.txt",
        ".vcd",
    );
    refused(
        &volshade_in(&dir, &["animate", i, "--turntable", "10", "-o", "a.avi"]),
        "animate -o a.avi",
        ".gif",
    );
    refused(
        &volshade_in(&dir, &["view", i, "--screenshot", "s.jpg"]),
        "view --screenshot s.jpg",
        ".png",
    );
    assert_eq!(snapshot(&dir), before);
    // `-o -`: the bytes on standard output, no file named "-".
    let file = dir.join("r.png");
    ok(
        &volshade_in(
            &dir,
            &["render", i, "--size", "40x30", "-o", file.to_str().unwrap()],
        ),
        "render",
    );
    let piped = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args(["render", i, "--size", "40x30", "-o", "-"])
        .current_dir(&dir)
        .stdout(Stdio::piped())
        .output()
        .unwrap();
    ok(&piped, "render -o -");
    assert_eq!(piped.stdout, std::fs::read(&file).unwrap());
    let raw = dir.join("v.raw");
    ok(
        &volshade_in(&dir, &["convert", i, "-o", raw.to_str().unwrap()]),
        "convert -o v.raw",
    );
    let piped = volshade_in(&dir, &["convert", i, "-o", "-"]);
    ok(&piped, "convert -o -");
    assert_eq!(piped.stdout, std::fs::read(&raw).unwrap());
    let piped = volshade_in(
        &dir,
        &[
            "animate",
            i,
            "--turntable",
            "90",
            "--frames",
            "2",
            "--size",
            "8x8",
            "-o",
            "-",
        ],
    );
    ok(&piped, "animate -o -");
    assert_eq!(&piped.stdout[1..4], b"PNG");
    assert!(!dir.join("-").exists());
}

/// A NRRD header of 4×3×2 i16 samples with its data file `ct.raw`.
fn nrrd_with_data(dir: &Path) -> (PathBuf, PathBuf) {
    let header = dir.join("ct.nhdr");
    std::fs::write(
        &header,
        "NRRD0004\ntype: int16\ndimension: 3\nsizes: 4 3 2\nendian: little\nencoding: raw\nspacings: 1 1 2\ndata file: ct.raw\n\n",
    )
    .unwrap();
    let data = dir.join("ct.raw");
    let samples: Vec<u8> = (0..24i16)
        .flat_map(|v| (v * 100 - 900).to_le_bytes())
        .collect();
    std::fs::write(&data, samples).unwrap();
    (header, data)
}

/// Item 4: detached data files are named after the whole header name and
/// never overwrite an input or another header's data.
#[test]
fn issue13_4_detached_outputs_never_overwrite_an_input_or_each_other() {
    let dir = scratch("detached");
    let (header, data) = nrrd_with_data(&dir);
    let h = header.to_str().unwrap();
    let original = std::fs::read(&data).unwrap();
    // ct.nhdr → ct.mhd used to rewrite ct.raw, the input's own data, as u8.
    ok(
        &volshade_in(&dir, &["convert", h, "-o", "ct.mhd"]),
        "convert → ct.mhd",
    );
    assert_eq!(std::fs::read(&data).unwrap(), original);
    assert!(dir.join("ct.mhd.raw").is_file());
    let back = volshade_in(&dir, &["info", "ct.mhd", "--json"]);
    ok(&back, "info ct.mhd");
    let before = snapshot(&dir);
    refused(
        &volshade_in(&dir, &["convert", h, "-o", "ct.raw"]),
        "convert -o the input's data file",
        "is the input",
    );
    refused(
        &volshade_in(&dir, &["convert", h, "-o", h]),
        "convert -o the input",
        "is the input",
    );
    // Another header's data file of the name this one would use.
    std::fs::write(dir.join("new.nhdr.raw"), b"someone else's samples").unwrap();
    let before_foreign = snapshot(&dir);
    refused(
        &volshade_in(&dir, &["convert", h, "-o", "new.nhdr"]),
        "convert over a foreign data file",
        "not the data file",
    );
    assert_eq!(snapshot(&dir), before_foreign);
    std::fs::remove_file(dir.join("new.nhdr.raw")).unwrap();
    assert_eq!(snapshot(&dir), before);
    // Two outputs in one folder keep their own data; rewriting one header
    // replaces its own data file.
    ok(
        &volshade_in(&dir, &["convert", h, "-o", "a.nhdr"]),
        "a.nhdr",
    );
    ok(
        &volshade_in(&dir, &["convert", "sphere:size=5", "-o", "a.mhd"]),
        "a.mhd",
    );
    ok(
        &volshade_in(&dir, &["convert", h, "-o", "a.nhdr"]),
        "a.nhdr again",
    );
    let a = volshade_formats::open(&dir.join("a.nhdr"), &Default::default()).unwrap();
    let m = volshade_formats::open(&dir.join("a.mhd"), &Default::default()).unwrap();
    assert_eq!((a.dims, a.data), ([4, 3, 2], original));
    assert_eq!(m.dims, [5, 5, 5]);
}

/// Item 5: a failure late in writing leaves nothing: a full disk.
#[ignore = "needs root, to mount a small tmpfs as a full disk; run with --run-ignored all"]
#[test]
fn issue13_5_a_full_disk_leaves_no_partial_file() {
    let dir = scratch("full");
    let disk = dir.join("disk");
    std::fs::create_dir(&disk).unwrap();
    assert!(
        mount_tmpfs(&disk, "16k"),
        "this test needs root, to mount a small tmpfs as a full disk"
    );
    let keep = disk.join("kept.png");
    std::fs::write(&keep, b"old image").unwrap();
    // Fill it to within a page.
    std::fs::write(disk.join("filler"), vec![7u8; 8 << 10]).unwrap();
    let before = snapshot(&disk);
    let mut failures = Vec::new();
    for args in [
        vec!["render", "sphere", "--size", "512x512", "-o", "kept.png"],
        vec!["render", "sphere", "--size", "512x512", "-o", "new.png"],
        vec!["convert", "sphere:size=64", "-o", "v.nii"],
        vec!["convert", "sphere:size=64", "-o", "v.nhdr"],
        vec![
            "animate",
            "sphere",
            "--turntable",
            "90",
            "--frames",
            "4",
            "-o",
            "a.gif",
        ],
    ] {
        let o = volshade_in(&disk, &args);
        if o.status.success() {
            failures.push(format!("{args:?} succeeded on a full disk"));
        } else {
            let e = String::from_utf8_lossy(&o.stderr);
            assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
            assert!(
                e.contains("No space left") || e.contains("space"),
                "{args:?}: {e}"
            );
        }
        assert_eq!(snapshot(&disk), before, "{args:?} left something behind");
    }
    let _ = Command::new("umount").arg(&disk).status();
    assert!(failures.is_empty(), "{failures:?}");
}

/// The experiment's figures go through the same path: a planted link or
/// FIFO among them is refused, and nothing else in the folder is written.
#[test]
fn issue13_1_experiment_figures_are_never_written_through_links_or_fifos() {
    let dir = scratch("figures");
    let precious = dir.join("precious.txt");
    std::fs::write(&precious, b"keep").unwrap();
    let figure = dir.join("figure10-exact-normals.png");
    std::os::unix::fs::symlink(&precious, &figure).unwrap();
    let before = snapshot(&dir);
    let o = volshade_in(
        &dir,
        &["experiment", "sphere", "--size", "32", "--out-dir", "."],
    );
    refused(&o, "experiment → a link", "symbolic link");
    assert_eq!(snapshot(&dir), before);
    std::fs::remove_file(&figure).unwrap();
    if mkfifo(&figure) {
        let before = snapshot(&dir);
        let o = volshade_in(
            &dir,
            &["experiment", "sphere", "--size", "32", "--out-dir", "."],
        );
        refused(&o, "experiment → a FIFO", "a FIFO");
        assert_eq!(snapshot(&dir), before);
    }
}

/// Start a long animation, wait until its temporary appears, send it
/// `number`, and check that it exits as the signal would (128 + number)
/// leaving nothing behind.
fn signal_removes_the_output_being_written(name: &str, number: i32) {
    let dir = scratch(&format!("signal-{name}"));
    let mut child = Command::new(env!("CARGO_BIN_EXE_volshade"))
        .args([
            "animate",
            "sphere:size=64",
            "--turntable",
            "360",
            "--frames",
            "3600",
            "-o",
            "spin.gif",
        ])
        .current_dir(&dir)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let started = Instant::now();
    let partial = loop {
        let found = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .find(|n| n.ends_with(".partial"));
        if let Some(n) = found {
            break n;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "animate ended before writing"
        );
        assert!(
            started.elapsed() < Duration::from_secs(60),
            "no temporary appeared"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: kill(2) with the pid of a child this test spawned and has
    // not yet waited for, so the pid cannot have been reused.
    let sent = unsafe { libc::kill(child.id() as libc::pid_t, number) };
    assert_eq!(sent, 0);
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(128 + number), "SIG{name}: {status:?}");
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(
        left.is_empty(),
        "SIG{name} left {left:?} (the temporary was {partial})"
    );
}

/// Item 5: SIGTERM and SIGINT while an output is being written remove it.
#[test]
fn issue13_5_a_signal_removes_the_output_being_written() {
    signal_removes_the_output_being_written("TERM", libc::SIGTERM);
    signal_removes_the_output_being_written("INT", libc::SIGINT);
}

/// Items 7 and 12: inputs that are not regular files are refused at once,
/// and flags are checked before any file is read.
#[test]
fn issue13_7_and_12_nothing_is_read_before_the_flags_and_the_input_are_known_good() {
    let dir = scratch("flags");
    let fifo = dir.join("in.nii");
    if mkfifo(&fifo) {
        // A FIFO used to hang every reader.
        let mut child = Command::new(env!("CARGO_BIN_EXE_volshade"))
            .args(["info", fifo.to_str().unwrap()])
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let started = Instant::now();
        while child.try_wait().unwrap().is_none() {
            if started.elapsed() > Duration::from_secs(20) {
                let _ = child.kill();
                panic!("info on a FIFO hangs");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        let o = child.wait_with_output().unwrap();
        refused(&o, "info FIFO", "a FIFO");
    }
    let zero = dir.join("z.dcm");
    std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
    refused(
        &volshade_in(&dir, &["info", zero.to_str().unwrap()]),
        "info → /dev/zero",
        "a device",
    );
    // A bad flag is named even when the input does not exist: it is checked first.
    for (flag, value, needle) in [
        ("--axis-lights", "+w", "--axis-lights"),
        ("--cut", "box:1,2", "--cut"),
        ("--light", "0,0,0", "--light"),
        ("--window", "-1e308:1e308", "--window"),
        ("--raw-spacing", "1e-200,1,1", "--raw-spacing"),
    ] {
        let mut args = vec!["render", "/no/such/scan.nii", flag, value, "-o", "x.png"];
        if flag == "--raw-spacing" {
            args.extend(["--raw-dims", "2,2,2"]);
        }
        let o = volshade_in(&dir, &args);
        refused(&o, flag, needle);
        assert!(
            !String::from_utf8_lossy(&o.stderr).contains("scan.nii"),
            "{flag} was checked after the input"
        );
    }
    // A huge but finite light direction is a direction: the light toward 1,1,1.
    let a = volshade_in(
        &dir,
        &[
            "render",
            "--light",
            "1e308,1e308,1e308",
            "--size",
            "48x48",
            "-o",
            "a.png",
        ],
    );
    ok(&a, "--light 1e308,1e308,1e308");
    ok(
        &volshade_in(
            &dir,
            &[
                "render", "--light", "1,1,1", "--size", "48x48", "-o", "b.png",
            ],
        ),
        "--light 1,1,1",
    );
    assert_eq!(
        std::fs::read(dir.join("a.png")).unwrap(),
        std::fs::read(dir.join("b.png")).unwrap()
    );
    assert!(!dir.join("x.png").exists());
}

/// A small tmpfs at `disk` (needs root); false where it cannot be mounted.
fn mount_tmpfs(disk: &Path, size: &str) -> bool {
    Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
        .arg(disk)
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// Issue 37 (1): a `.nhdr` and its data file are committed together. On
/// a disk with room for the data file but not the header, neither a new
/// pair nor a replaced pair may change: the header used to sit in a
/// buffer until after the data file had been renamed into place.
#[ignore = "needs root, to mount a small tmpfs as a full disk; run with --run-ignored all"]
#[test]
fn issue37_1_a_header_and_its_data_file_are_committed_together_on_a_full_disk() {
    let dir = scratch("pair-full");
    let disk = dir.join("disk");
    std::fs::create_dir(&disk).unwrap();
    // Three pages: one for the 16³ samples' temporary, two filled below.
    assert!(
        mount_tmpfs(&disk, "12k"),
        "this test needs root, to mount a small tmpfs as a full disk"
    );
    let unmount = || {
        let _ = Command::new("umount").arg(&disk).status();
    };
    // The replaced pair: a cube's header and samples, then the filler.
    ok(
        &volshade_in(&disk, &["convert", "box:size=16", "-o", "old.nhdr"]),
        "convert the pair to be replaced",
    );
    let used: u64 = std::fs::read_dir(&disk)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len().div_ceil(4096) * 4096)
        .sum();
    std::fs::write(disk.join("filler"), vec![7u8; (8192 - used) as usize]).unwrap();
    let before = snapshot(&disk);
    let mut failures = Vec::new();
    for (what, output) in [
        ("new pair", "v.nhdr"),
        ("replaced pair", "old.nhdr"),
        ("mhd", "v.mhd"),
    ] {
        let o = volshade_in(&disk, &["convert", "sphere:size=16", "-o", output]);
        if o.status.success() {
            failures.push(format!("{what}: succeeded on a full disk"));
        } else {
            let e = String::from_utf8_lossy(&o.stderr);
            if e.trim_end().lines().count() != 1 || !e.contains("space") {
                failures.push(format!("{what}: {e}"));
            }
        }
        if snapshot(&disk) != before {
            failures.push(format!("{what}: the folder changed"));
        }
    }
    unmount();
    assert!(failures.is_empty(), "{failures:?}");
}

/// Issue 37 (3): under a file-size limit the write fails with EFBIG and a
/// one-line message; SIGXFSZ no longer kills the process with the
/// temporary left behind.
#[test]
fn issue37_3_a_file_size_limit_is_a_one_line_error_and_leaves_nothing() {
    let dir = scratch("ulimit");
    for (args, what) in [
        ("render sphere --size 1024x1024 -o big.png", "render"),
        ("convert sphere:size=64 -o v.nhdr", "convert .nhdr"),
        ("animate sphere:size=64 --frames 40 -o a.gif", "animate"),
    ] {
        let o = Command::new("sh")
            .arg("-c")
            .arg(format!(
                "ulimit -f 8 && exec '{}' {args}",
                env!("CARGO_BIN_EXE_volshade")
            ))
            .current_dir(&dir)
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{what}: {:?} {e}", o.status);
        assert_eq!(e.trim_end().lines().count(), 1, "{what}: {e}");
        assert!(e.contains("File too large"), "{what}: {e}");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert!(left.is_empty(), "{what} left {left:?}");
    }
}

/// Issue 37 (3): SIGUSR1, SIGUSR2 and SIGALRM, which end the process by
/// default, remove the output being written as SIGTERM does.
#[test]
fn issue37_3_every_fatal_signal_removes_the_output_being_written() {
    for (name, number) in [
        ("USR1", libc::SIGUSR1),
        ("USR2", libc::SIGUSR2),
        ("ALRM", libc::SIGALRM),
        ("HUP", libc::SIGHUP),
    ] {
        signal_removes_the_output_being_written(name, number);
    }
}

/// Issue 37 (4, 5): `--json` cannot share standard output with the image,
/// and a closed standard output is refused rather than written to nowhere.
#[test]
fn issue37_4_and_5_standard_output_carries_one_thing_and_must_be_open() {
    let dir = scratch("stdout37");
    for args in [
        vec!["render", "sphere:size=32", "--json", "-o", "-"],
        vec![
            "animate",
            "sphere:size=32",
            "--frames",
            "2",
            "--json",
            "-o",
            "-",
        ],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_volshade"))
            .args(&args)
            .current_dir(&dir)
            .stdout(Stdio::piped())
            .output()
            .unwrap();
        refused(&o, &format!("{args:?}"), "--json");
        assert!(o.stdout.is_empty(), "{args:?} wrote to standard output");
    }
    // Closed (the runtime puts /dev/null read-write in its place).
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "exec '{}' render sphere:size=32 -o - >&-",
            env!("CARGO_BIN_EXE_volshade")
        ))
        .output()
        .unwrap();
    refused(
        &o,
        "-o - with standard output closed",
        "standard output is closed",
    );
    // A redirect to /dev/null is the user's choice and still works.
    let o = Command::new("sh")
        .arg("-c")
        .arg(format!(
            "exec '{}' render sphere:size=32 -o - >/dev/null",
            env!("CARGO_BIN_EXE_volshade")
        ))
        .output()
        .unwrap();
    ok(&o, "-o - > /dev/null");
}

/// Issue 37 (6): any name the file system takes (up to 255 bytes) can be
/// written; the temporary's name is shortened, not the output's.
#[test]
fn issue37_6_output_names_up_to_255_bytes_are_written() {
    let dir = scratch("long-names");
    for length in [230, 250, 255] {
        let name = format!(
            "{}.png",
            "é".repeat((length - 4) / 2) + &"x".repeat((length - 4) % 2)
        );
        assert_eq!(name.len(), length);
        let o = volshade_in(&dir, &["render", "sphere:size=32", "-o", &name]);
        ok(&o, &format!("a {length}-byte name"));
        let names: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names, vec![name.clone()], "{length} bytes");
        std::fs::remove_file(dir.join(&name)).unwrap();
    }
    let name = format!("{}.png", "x".repeat(252));
    let o = volshade_in(&dir, &["render", "sphere:size=32", "-o", &name]);
    refused(&o, "a 256-byte name", "too long");
}
