//! The synthesisable Verilog of the pipeline, and its co-simulation against
//! this model, clock by clock.
//!
//! The RTL is written by hand and lives beside this crate, in `rtl/`: one
//! Verilog-2005 module per model module, same names (`plane_buffer`,
//! `gradient_calculator`, `shading_table`, `axonometric_projection`,
//! `control_unit`, and `volshade_pe`, the element). The table is a ROM read
//! from a hex file that [`table_hex`] makes from the same
//! `ShadingTable` the library builds. By hand rather than generated: the
//! modules are small, a designer reads and synthesises them as they are, and
//! a generator would be a second program to trust. Volume dimensions, the
//! estimator, the index format, the view and the threshold are input ports
//! (constant through a frame), so one simulator build serves every volume up
//! to `max_nx × max_ny` planes; only the table size B and the RAM sizes are
//! parameters.
//!
//! [`cosimulate`] builds the simulator with Verilator (cached by a hash of
//! the sources and parameters), streams a volume through it and through the
//! model in lockstep, and compares every output on every clock — valid,
//! stream index, grey value, gradient components, table index, shade,
//! projected X, Y, D, and the control unit's opaque flag, visibility key and
//! depth-compare decision — reporting the first mismatch with its clock and
//! signal.

use crate::control_unit::DepthCompare;
use crate::{HwError, Pipeline};
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use volshade_core::axonometric_projection::AxonometricProjection;
use volshade_core::{GradientEstimator, ShadingTable, TableIndex, Volume};

/// The RTL sources, embedded so that an installed `volshade` can build them.
pub const SOURCES: [(&str, &str); 8] = [
    ("plane_buffer.v", include_str!("../rtl/plane_buffer.v")),
    (
        "gradient_calculator.v",
        include_str!("../rtl/gradient_calculator.v"),
    ),
    ("shading_table.v", include_str!("../rtl/shading_table.v")),
    (
        "axonometric_projection.v",
        include_str!("../rtl/axonometric_projection.v"),
    ),
    ("control_unit.v", include_str!("../rtl/control_unit.v")),
    ("volshade_pe.v", include_str!("../rtl/volshade_pe.v")),
    ("volshade_tb.cpp", include_str!("../rtl/tb/volshade_tb.cpp")),
    ("tb_io.h", include_str!("../rtl/tb/tb_io.h")),
];

/// Bytes of one clock's record from the testbench.
const RECORD: usize = 56;

/// The simulator's build parameters.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RtlBuild {
    /// Largest plane the plane buffer holds (powers of two).
    pub max_nx: usize,
    pub max_ny: usize,
    /// Table bits per component.
    pub bits: u32,
}

impl RtlBuild {
    /// The smallest power-of-two plane that holds `dims`' planes, at least
    /// 256 × 256 (so that one build serves every volume up to that size).
    pub fn for_volume(dims: [usize; 3], bits: u32) -> Self {
        let up = |n: usize| n.max(256).next_power_of_two();
        RtlBuild {
            max_nx: up(dims[0]),
            max_ny: up(dims[1]),
            bits,
        }
    }
}

/// A signal that differed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mismatch {
    pub cycle: u64,
    pub signal: &'static str,
    pub model: String,
    pub rtl: String,
}

impl std::fmt::Display for Mismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "clock {}: {} is {} in the model, {} in the RTL",
            self.cycle, self.signal, self.model, self.rtl
        )
    }
}

/// What a co-simulation found.
#[derive(Clone, Debug, PartialEq)]
pub struct Cosimulation {
    pub cycles: u64,
    /// Clocks on which a voxel left stage 5 (all its fields compared).
    pub outputs: u64,
    /// Clocks on which the control unit decided to write the depth image
    /// (so that its compare was exercised both ways).
    pub depth_writes: u64,
    /// Clocks on which any signal differed.
    pub mismatches: u64,
    pub first_mismatch: Option<Mismatch>,
    /// Seconds spent building the simulator (0 when cached).
    pub build_seconds: f64,
    /// Seconds of simulation and comparison.
    pub run_seconds: f64,
}

fn missing(tool: &'static str) -> HwError {
    HwError::MissingTool {
        tool,
        install: "apt-get install verilator",
    }
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> HwError {
    let what = what.into();
    move |source| HwError::Io { what, source }
}

/// Where simulators are cached: `VOLSHADE_RTL_CACHE`, else
/// `$XDG_CACHE_HOME/volshade/rtl`, else `~/.cache/volshade/rtl` — a folder
/// of the user's own, never one in the shared temporary directory, since a
/// cached simulator is executed. The folder is made with mode 0700 and
/// checked by [`private_folder`] before anything in it is trusted.
fn cache_root() -> Result<PathBuf, HwError> {
    let root = cache_location(|name| std::env::var_os(name)).ok_or_else(|| HwError::Rtl {
        stage: "simulator cache",
        reason: "neither VOLSHADE_RTL_CACHE, XDG_CACHE_HOME nor HOME names a folder for the simulator cache".into(),
    })?;
    let mut builder = std::fs::DirBuilder::new();
    builder.recursive(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::DirBuilderExt;
        builder.mode(0o700);
    }
    builder
        .create(&root)
        .map_err(io(format!("creating {}", root.display())))?;
    private_folder(&root)?;
    Ok(root)
}

/// The cache folder the environment names (see [`cache_root`]), looked up
/// through `var`; relative XDG_CACHE_HOME and HOME are ignored, as the XDG
/// specification says.
fn cache_location(var: impl Fn(&str) -> Option<std::ffi::OsString>) -> Option<PathBuf> {
    let absolute = |v: std::ffi::OsString| {
        let p = PathBuf::from(v);
        p.is_absolute().then_some(p)
    };
    if let Some(p) = var("VOLSHADE_RTL_CACHE").filter(|v| !v.is_empty()) {
        Some(PathBuf::from(p))
    } else if let Some(p) = var("XDG_CACHE_HOME").and_then(absolute) {
        Some(p.join("volshade").join("rtl"))
    } else {
        var("HOME")
            .and_then(absolute)
            .map(|p| p.join(".cache").join("volshade").join("rtl"))
    }
}

/// The simulator cached in `dir`, if there is one — and only if it and
/// the folders it sits in pass [`private_entry`].
fn cached_simulator(dir: &Path, binary_name: &str) -> Result<Option<PathBuf>, HwError> {
    let obj = dir.join("obj");
    let binary = obj.join(binary_name);
    if std::fs::symlink_metadata(&binary).is_err() {
        return Ok(None);
    }
    private_folder(dir)?;
    private_folder(&obj)?;
    private_entry(&binary, false)?;
    Ok(Some(binary))
}

/// Refuse `path` unless it is the user's own: not a symbolic link, owned
/// by the effective user, and writable by nobody else. Everything the RTL
/// flow executes or writes lies under folders that pass this check.
fn private_entry(path: &Path, want_dir: bool) -> Result<(), HwError> {
    let meta =
        std::fs::symlink_metadata(path).map_err(io(format!("checking {}", path.display())))?;
    let refuse = |why: &str| {
        HwError::Rtl {
        stage: "simulator cache",
        reason: format!(
            "{} {why}; volshade runs and writes only what the user owns (remove it or set VOLSHADE_RTL_CACHE)",
            path.display()
        ),
    }
    };
    let kind = meta.file_type();
    if kind.is_symlink() {
        return Err(refuse("is a symbolic link"));
    }
    if want_dir && !kind.is_dir() {
        return Err(refuse("is not a folder"));
    }
    if !want_dir && !kind.is_file() {
        return Err(refuse("is not a regular file"));
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if meta.uid() != rustix::process::geteuid().as_raw() {
            return Err(refuse("belongs to another user"));
        }
        if meta.mode() & 0o022 != 0 {
            return Err(refuse("is writable by other users"));
        }
    }
    Ok(())
}

/// [`private_entry`] for a folder.
fn private_folder(path: &Path) -> Result<(), HwError> {
    private_entry(path, true)
}

/// A fresh folder under `parent` named `PREFIX.<random>`, made by
/// `create_dir` with mode 0700 (so it cannot be one planted before).
fn fresh_folder(parent: &Path, prefix: &str) -> Result<PathBuf, HwError> {
    use std::hash::{BuildHasher, Hasher};
    let mut attempts = 0;
    loop {
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u32(std::process::id());
        h.write_u32(attempts);
        let path = parent.join(format!("{prefix}.{:016x}", h.finish()));
        let mut builder = std::fs::DirBuilder::new();
        #[cfg(unix)]
        {
            use std::os::unix::fs::DirBuilderExt;
            builder.mode(0o700);
        }
        match builder.create(&path) {
            Ok(()) => return Ok(path),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && attempts < 16 => {
                attempts += 1
            }
            Err(e) => return Err(io(format!("creating {}", path.display()))(e)),
        }
    }
}

/// FNV-1a, for the cache key.
fn fnv(bytes: &[u8], mut h: u64) -> u64 {
    for &b in bytes {
        h ^= b as u64;
        h = h.wrapping_mul(0x100_0000_01b3);
    }
    h
}

/// The sources as files: (name, text).
pub type Sources<'s> = [(&'s str, &'s str)];

/// Build (or find cached) the Verilator simulator of `sources` (normally
/// [`SOURCES`]); returns its path and the seconds the build took (0 if
/// cached).
pub fn build(config: RtlBuild, sources: &Sources<'_>) -> Result<(PathBuf, f64), HwError> {
    let parameters = [
        format!("-GMAX_NX={}", config.max_nx),
        format!("-GMAX_NY={}", config.max_ny),
        format!("-GB={}", config.bits),
    ];
    build_top("volshade_pe", "volshade_rtl_sim", &parameters, sources)
}

/// Build (or find cached) a Verilator simulator of module `top` with
/// parameters given as `-GNAME=VALUE`.
fn build_top(
    top: &str,
    binary_name: &str,
    parameters: &[String],
    sources: &Sources<'_>,
) -> Result<(PathBuf, f64), HwError> {
    let version = Command::new("verilator")
        .arg("--version")
        .output()
        .map_err(|_| missing("verilator"))?;
    let mut h = fnv(&version.stdout, 0xcbf2_9ce4_8422_2325);
    for (name, text) in sources {
        h = fnv(name.as_bytes(), h);
        h = fnv(text.as_bytes(), h);
    }
    h = fnv(top.as_bytes(), h);
    for p in parameters {
        h = fnv(p.as_bytes(), h);
    }
    let root = cache_root()?;
    let dir = root.join(format!("{h:016x}"));
    if let Some(binary) = cached_simulator(&dir, binary_name)? {
        return Ok((binary, 0.0));
    }
    let started = std::time::Instant::now();
    // Build in a private folder, then rename it into place: concurrent
    // builds of one configuration cannot see each other's half-built files.
    let work = fresh_folder(&root, &format!("{h:016x}.building"))?;
    for (name, text) in sources {
        std::fs::write(work.join(name), text).map_err(io(format!("writing {name}")))?;
    }
    let mut verilator = Command::new("verilator");
    verilator
        .current_dir(&work)
        .args([
            "--cc",
            "--exe",
            "--build",
            "-j",
            "2",
            "-O3",
            "--x-assign",
            "fast",
        ])
        .args([
            "--x-initial",
            "fast",
            "-Wno-fatal",
            "-Wno-lint",
            "-DVOLSHADE_SIM",
        ])
        .args(["--top-module", top, "--Mdir", "obj", "-o", binary_name])
        .args(parameters)
        .arg("-CFLAGS")
        .arg("-O2")
        // Headers are written beside the sources and included, not compiled.
        .args(
            sources
                .iter()
                .map(|(name, _)| *name)
                .filter(|name| !name.ends_with(".h")),
        );
    let out = verilator.output().map_err(|_| missing("verilator"))?;
    if !out.status.success() {
        let text = String::from_utf8_lossy(&out.stderr);
        let first = text
            .lines()
            .find(|l| l.contains("%Error") || l.contains("error"))
            .unwrap_or("no message");
        return Err(HwError::Rtl {
            stage: "verilator build",
            reason: first.trim().to_string(),
        });
    }
    match std::fs::rename(&work, &dir) {
        Ok(()) => {}
        // Another process finished the same build first.
        Err(_) if dir.join("obj").join(binary_name).is_file() => {
            let _ = std::fs::remove_dir_all(&work);
            if let Some(binary) = cached_simulator(&dir, binary_name)? {
                return Ok((binary, started.elapsed().as_secs_f64()));
            }
        }
        Err(e) => return Err(io(format!("moving the build to {}", dir.display()))(e)),
    }
    let binary = dir.join("obj").join(binary_name);
    Ok((binary, started.elapsed().as_secs_f64()))
}

/// The table as `$readmemh` reads it: one two-digit hex byte a line.
pub fn table_hex(table: &ShadingTable) -> String {
    let mut text = String::with_capacity(table.shades().len() * 3);
    for s in table.shades() {
        text.push_str(&format!("{s:02x}\n"));
    }
    text
}

/// Write [`table_hex`] into the co-simulation's private work folder.
fn write_table_hex(table: &ShadingTable, path: &Path) -> Result<(), HwError> {
    std::fs::write(path, table_hex(table)).map_err(io(format!("writing {}", path.display())))
}

/// The testbench's configuration record.
fn config_bytes(
    dims: [usize; 3],
    estimator: GradientEstimator,
    index: TableIndex,
    threshold: u8,
    projection: &AxonometricProjection,
    cycles: u64,
) -> Vec<u8> {
    let mut c = Vec::with_capacity(120);
    for d in dims {
        c.extend_from_slice(&(d as u16).to_le_bytes());
    }
    c.extend_from_slice(&[0, 0]);
    c.extend_from_slice(&((dims[0] * dims[1]) as u32).to_le_bytes());
    c.push((estimator == GradientEstimator::Cubic) as u8);
    c.push((index == TableIndex::BlockFloatingPoint) as u8);
    c.push(threshold);
    c.push(0);
    for axis in projection.step {
        for v in axis {
            c.extend_from_slice(&v.to_le_bytes());
        }
    }
    for v in projection.origin {
        c.extend_from_slice(&v.to_le_bytes());
    }
    c.extend_from_slice(&cycles.to_le_bytes());
    c
}

/// One clock of the RTL's outputs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct RtlOutputs {
    valid: bool,
    grey: u8,
    shade: u8,
    key_valid: bool,
    opaque: bool,
    write: bool,
    index: u32,
    gradient: [i16; 3],
    table_index: u32,
    position: [i64; 3],
    key: u64,
}

fn parse(r: &[u8; RECORD]) -> RtlOutputs {
    let i16_at = |at: usize| i16::from_le_bytes([r[at], r[at + 1]]);
    let u32_at = |at: usize| u32::from_le_bytes(r[at..at + 4].try_into().expect("4 bytes"));
    let i64_at = |at: usize| i64::from_le_bytes(r[at..at + 8].try_into().expect("8 bytes"));
    RtlOutputs {
        valid: r[0] != 0,
        grey: r[1],
        shade: r[2],
        opaque: r[3] & 1 != 0,
        write: r[3] & 2 != 0,
        key_valid: r[3] & 4 != 0,
        index: u32_at(4),
        gradient: [i16_at(8), i16_at(10), i16_at(12)],
        table_index: u32_at(16),
        position: [i64_at(20), i64_at(28), i64_at(36)],
        key: i64_at(44) as u64,
    }
}

/// Stream `volume` through the RTL and the model together and compare
/// every output on every clock. `threshold` classifies voxels for the
/// control unit's compare.
pub fn cosimulate(
    volume: &Volume,
    estimator: GradientEstimator,
    table: &ShadingTable,
    projection: &AxonometricProjection,
    threshold: u8,
) -> Result<Cosimulation, HwError> {
    cosimulate_sources(&SOURCES, volume, estimator, table, projection, threshold)
}

/// [`cosimulate`] with other sources: a mutated RTL, to show that the
/// comparison catches it.
pub fn cosimulate_sources(
    sources: &Sources<'_>,
    volume: &Volume,
    estimator: GradientEstimator,
    table: &ShadingTable,
    projection: &AxonometricProjection,
    threshold: u8,
) -> Result<Cosimulation, HwError> {
    let dims = volume.dims();
    // A Volume has at most 65535 voxels an axis: the RTL's 16-bit counters hold that.
    let mut pipeline = Pipeline::new(dims, estimator, table, projection)?;
    let format = *table.format();
    let (binary, build_seconds) = build(RtlBuild::for_volume(dims, format.bits), sources)?;
    let started = std::time::Instant::now();
    let cycles = Pipeline::cycles_per_volume(dims);
    in_work_dir(|work| {
        let config = work.join("config.bin");
        let voxels = work.join("voxels.bin");
        let lut = work.join("lut.hex");
        std::fs::write(
            &config,
            config_bytes(dims, estimator, format.index, threshold, projection, cycles),
        )
        .map_err(io("writing the testbench configuration"))?;
        std::fs::write(&voxels, volume.voxels()).map_err(io("writing the voxel stream"))?;
        write_table_hex(table, &lut)?;
        let mut child = Command::new(&binary)
            .arg(&config)
            .arg(&voxels)
            .arg(format!("+lut={}", lut.display()))
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(io(format!("starting {}", binary.display())))?;
        let mut reader = BufReader::with_capacity(1 << 20, child.stdout.take().expect("piped"));
        let mut record = [0u8; RECORD];
        let stream = volume.voxels();
        let (mut outputs, mut mismatches, mut depth_writes) = (0u64, 0u64, 0u64);
        let mut first: Option<Mismatch> = None;
        let mut depth = DepthCompare::default();
        // The depth image's key given with the key held (as the testbench
        // drives it: the key held before), and the last key held.
        let (mut stored_key, mut last_key) = (u64::MAX, u64::MAX);
        let mut previous: Option<crate::PipelineOutput> = None;
        for t in 0..cycles {
            let voxel = stream.get(t as usize).copied().unwrap_or(0);
            let model = pipeline.clock(voxel);
            // The control unit takes the stage-5 voxel of the clock before.
            depth.clock(previous.as_ref(), threshold, stored_key);
            previous = model;
            reader.read_exact(&mut record).map_err(|e| HwError::Rtl {
                stage: "co-simulation",
                reason: format!("the simulator stopped after {t} of {cycles} clocks ({e})"),
            })?;
            let rtl = parse(&record);
            let differ = compare(t, model.as_ref(), &depth, &rtl);
            depth_writes += depth.write as u64;
            if depth.key_valid {
                stored_key = last_key;
                last_key = depth.key;
            }
            if let Some(m) = differ {
                mismatches += 1;
                first.get_or_insert(m);
            }
            outputs += model.is_some() as u64;
        }
        finish(child)?;
        Ok(Cosimulation {
            cycles,
            outputs,
            depth_writes,
            mismatches,
            first_mismatch: first,
            build_seconds,
            run_seconds: started.elapsed().as_secs_f64(),
        })
    })
}

/// Run `f` in a fresh private folder under the cache (its inputs for the
/// simulator), removed afterwards whatever `f` returned.
fn in_work_dir<T>(f: impl FnOnce(&Path) -> Result<T, HwError>) -> Result<T, HwError> {
    let work = fresh_folder(&cache_root()?, "run")?;
    let result = f(&work);
    let _ = std::fs::remove_dir_all(&work);
    result
}

/// Wait for the simulator; a failure is reported with its first line of
/// standard error.
fn finish(mut child: std::process::Child) -> Result<(), HwError> {
    let status = child.wait().map_err(io("waiting for the simulator"))?;
    if status.success() {
        return Ok(());
    }
    let mut text = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut text);
    }
    Err(HwError::Rtl {
        stage: "co-simulation",
        reason: format!(
            "the simulator failed ({status}): {}",
            text.lines().next().unwrap_or("")
        ),
    })
}

/// The first signal of one clock that differs between model and RTL:
/// stage 5's outputs against the model's stage 5, the control unit's
/// against the model's [`DepthCompare`] (one and two clocks behind). Values are
/// compared as numbers; only a mismatch is formatted.
fn compare(
    cycle: u64,
    model: Option<&crate::PipelineOutput>,
    depth: &DepthCompare,
    rtl: &RtlOutputs,
) -> Option<Mismatch> {
    let mismatch = |signal: &'static str, m: i128, r: i128| Mismatch {
        cycle,
        signal,
        model: if signal == "out_key" {
            format!("{m:#018x}")
        } else {
            m.to_string()
        },
        rtl: if signal == "out_key" {
            format!("{r:#018x}")
        } else {
            r.to_string()
        },
    };
    let mut checks: Vec<(&'static str, i128, i128)> = Vec::with_capacity(16);
    checks.push(("out_valid", model.is_some() as i128, rtl.valid as i128));
    if let Some(m) = model {
        checks.extend([
            ("out_index", m.stream_index as i128, rtl.index as i128),
            ("out_grey", m.grey as i128, rtl.grey as i128),
            ("out_gx", m.gradient[0] as i128, rtl.gradient[0] as i128),
            ("out_gy", m.gradient[1] as i128, rtl.gradient[1] as i128),
            ("out_gz", m.gradient[2] as i128, rtl.gradient[2] as i128),
            (
                "out_table_index",
                m.table_index as i128,
                rtl.table_index as i128,
            ),
            ("out_shade", m.shade as i128, rtl.shade as i128),
            ("out_x", m.position[0] as i128, rtl.position[0] as i128),
            ("out_y", m.position[1] as i128, rtl.position[1] as i128),
            ("out_d", m.position[2] as i128, rtl.position[2] as i128),
        ]);
    }
    checks.push((
        "out_key_valid",
        depth.key_valid as i128,
        rtl.key_valid as i128,
    ));
    if depth.key_valid {
        checks.extend([
            ("out_opaque", depth.opaque as i128, rtl.opaque as i128),
            ("out_key", depth.key as i128, rtl.key as i128),
        ]);
    }
    checks.push(("out_write", depth.write as i128, rtl.write as i128));
    checks
        .iter()
        .find(|(_, m, r)| m != r)
        .map(|&(s, m, r)| mismatch(s, m, r))
}

/// The 5×5×5 gradient calculator's RTL sources (the delay lines and the
/// stream counter come from the cubic window's files).
pub const WIDE_SOURCES: [(&str, &str); 5] = [
    ("plane_buffer.v", include_str!("../rtl/plane_buffer.v")),
    (
        "gradient_calculator.v",
        include_str!("../rtl/gradient_calculator.v"),
    ),
    (
        "wide_gradient_calculator.v",
        include_str!("../rtl/wide_gradient_calculator.v"),
    ),
    ("wide_tb.cpp", include_str!("../rtl/tb/wide_tb.cpp")),
    ("tb_io.h", include_str!("../rtl/tb/tb_io.h")),
];

/// Bytes of one clock's record from the wide testbench.
const WIDE_RECORD: usize = 16;

/// The Verilog parameters of a separable estimator: its weights and shift.
pub fn wide_parameters(estimator: GradientEstimator) -> Result<Vec<String>, HwError> {
    let (d, s) = estimator
        .taps()
        .ok_or(HwError::UnsupportedEstimator(estimator))?;
    Ok(vec![
        format!("-GD1={}", d[3]),
        format!("-GD2={}", d[4]),
        format!("-GS0={}", s[2]),
        format!("-GS1={}", s[3]),
        format!("-GS2={}", s[4]),
        format!("-GSHIFT={}", estimator.output_shift()),
    ])
}

/// Stream `volume` through the 5×5×5 RTL and the model together and
/// compare the valid flag, stream index and gradient on every clock.
pub fn cosimulate_wide(
    volume: &Volume,
    estimator: GradientEstimator,
) -> Result<Cosimulation, HwError> {
    cosimulate_wide_sources(&WIDE_SOURCES, volume, estimator)
}

/// [`cosimulate_wide`] with other sources (a mutated RTL).
pub fn cosimulate_wide_sources(
    sources: &Sources<'_>,
    volume: &Volume,
    estimator: GradientEstimator,
) -> Result<Cosimulation, HwError> {
    use crate::wide_gradient_calculator::WideGradientCalculator;
    let dims = volume.dims();
    let mut model = WideGradientCalculator::new(dims, estimator)?;
    let up = RtlBuild::for_volume(dims, 0);
    let mut parameters = vec![
        format!("-GMAX_NX={}", up.max_nx),
        format!("-GMAX_NY={}", up.max_ny),
    ];
    parameters.extend(wide_parameters(estimator)?);
    let (binary, build_seconds) = build_top(
        "wide_gradient_calculator",
        "volshade_wide_sim",
        &parameters,
        sources,
    )?;
    let started = std::time::Instant::now();
    let cycles = volume.voxel_count() as u64 + WideGradientCalculator::latency(dims);
    in_work_dir(|work| {
        let config = work.join("config.bin");
        let voxels = work.join("voxels.bin");
        let mut c = Vec::with_capacity(24);
        for d in dims {
            c.extend_from_slice(&(d as u16).to_le_bytes());
        }
        c.extend_from_slice(&[0, 0]);
        c.extend_from_slice(&((dims[0] * dims[1]) as u32).to_le_bytes());
        c.extend_from_slice(&[0; 4]);
        c.extend_from_slice(&cycles.to_le_bytes());
        std::fs::write(&config, c).map_err(io("writing the testbench configuration"))?;
        std::fs::write(&voxels, volume.voxels()).map_err(io("writing the voxel stream"))?;
        let mut child = Command::new(&binary)
            .arg(&config)
            .arg(&voxels)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(io(format!("starting {}", binary.display())))?;
        let mut reader = BufReader::with_capacity(1 << 20, child.stdout.take().expect("piped"));
        let mut record = [0u8; WIDE_RECORD];
        let stream = volume.voxels();
        let (mut outputs, mut mismatches) = (0u64, 0u64);
        let mut first: Option<Mismatch> = None;
        for t in 0..cycles {
            let voxel = stream.get(t as usize).copied().unwrap_or(0);
            let out = model.clock(voxel);
            reader.read_exact(&mut record).map_err(|e| HwError::Rtl {
                stage: "co-simulation",
                reason: format!("the simulator stopped after {t} of {cycles} clocks ({e})"),
            })?;
            let i16_at = |at: usize| i16::from_le_bytes([record[at], record[at + 1]]) as i128;
            let index = u32::from_le_bytes(record[4..8].try_into().expect("4 bytes")) as i128;
            let mut checks = vec![("out_valid", out.is_some() as i128, (record[0] != 0) as i128)];
            if let Some((i, g)) = out {
                checks.extend([
                    ("out_index", i as i128, index),
                    ("out_gx", g[0] as i128, i16_at(8)),
                    ("out_gy", g[1] as i128, i16_at(10)),
                    ("out_gz", g[2] as i128, i16_at(12)),
                ]);
            }
            if let Some(&(signal, m, r)) = checks.iter().find(|(_, m, r)| m != r) {
                mismatches += 1;
                first.get_or_insert(Mismatch {
                    cycle: t,
                    signal,
                    model: m.to_string(),
                    rtl: r.to_string(),
                });
            }
            outputs += out.is_some() as u64;
        }
        finish(child)?;
        Ok(Cosimulation {
            cycles,
            outputs,
            depth_writes: 0,
            mismatches,
            first_mismatch: first,
            build_seconds,
            run_seconds: started.elapsed().as_secs_f64(),
        })
    })
}

#[cfg(test)]
mod cache_tests {
    //! Issue 37 (2): the simulator cache is the user's own.
    use super::*;
    use std::os::unix::fs::PermissionsExt;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("volshade-hw-cache-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir(&dir).unwrap();
        std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).unwrap();
        dir
    }

    fn plant(dir: &Path) -> PathBuf {
        let obj = dir.join("obj");
        std::fs::create_dir_all(&obj).unwrap();
        for d in [dir, &obj] {
            std::fs::set_permissions(d, std::fs::Permissions::from_mode(0o700)).unwrap();
        }
        let binary = obj.join("sim");
        std::fs::write(&binary, b"#!/bin/sh\n").unwrap();
        std::fs::set_permissions(&binary, std::fs::Permissions::from_mode(0o700)).unwrap();
        binary
    }

    #[test]
    fn issue37_2_the_cache_is_never_in_the_shared_temporary_folder() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |name: &str| {
                pairs
                    .iter()
                    .find(|(k, _)| *k == name)
                    .map(|(_, v)| std::ffi::OsString::from(v))
            }
        };
        assert_eq!(
            cache_location(env(&[("HOME", "/home/u")])),
            Some(PathBuf::from("/home/u/.cache/volshade/rtl"))
        );
        assert_eq!(
            cache_location(env(&[("HOME", "/home/u"), ("XDG_CACHE_HOME", "/c")])),
            Some(PathBuf::from("/c/volshade/rtl"))
        );
        // A relative XDG_CACHE_HOME is ignored, as the specification says.
        assert_eq!(
            cache_location(env(&[("HOME", "/home/u"), ("XDG_CACHE_HOME", "c")])),
            Some(PathBuf::from("/home/u/.cache/volshade/rtl"))
        );
        assert_eq!(
            cache_location(env(&[("VOLSHADE_RTL_CACHE", "/x"), ("HOME", "/home/u")])),
            Some(PathBuf::from("/x"))
        );
        assert_eq!(cache_location(env(&[])), None);
    }

    #[test]
    fn issue37_2_a_planted_simulator_is_never_run() {
        let root = scratch("planted");
        // The user's own entry is used.
        let own = root.join("own");
        let binary = plant(&own);
        assert_eq!(cached_simulator(&own, "sim").unwrap(), Some(binary));
        assert_eq!(cached_simulator(&root.join("absent"), "sim").unwrap(), None);
        // Writable by others, at any level.
        for (level, path) in [
            ("entry", "open"),
            ("obj", "open-obj"),
            ("binary", "open-bin"),
        ] {
            let dir = root.join(path);
            let binary = plant(&dir);
            let loose = match level {
                "entry" => dir.clone(),
                "obj" => dir.join("obj"),
                _ => binary,
            };
            std::fs::set_permissions(&loose, std::fs::Permissions::from_mode(0o777)).unwrap();
            let e = cached_simulator(&dir, "sim").unwrap_err().to_string();
            assert!(e.contains("writable by other users"), "{level}: {e}");
        }
        // A symbolic link in place of the binary or of a folder.
        let linked = root.join("linked");
        let binary = plant(&linked);
        std::fs::remove_file(&binary).unwrap();
        std::os::unix::fs::symlink("/bin/true", &binary).unwrap();
        let e = cached_simulator(&linked, "sim").unwrap_err().to_string();
        assert!(e.contains("symbolic link"), "{e}");
        let elsewhere = root.join("elsewhere");
        plant(&elsewhere);
        std::os::unix::fs::symlink(&elsewhere, root.join("via-link")).unwrap();
        let e = cached_simulator(&root.join("via-link"), "sim")
            .unwrap_err()
            .to_string();
        assert!(e.contains("symbolic link"), "{e}");
        // Another user's entry (chown needs root; as anyone else the
        // ownership check is reached through the mode checks above).
        let theirs = root.join("theirs");
        plant(&theirs);
        if rustix::process::geteuid().is_root() {
            std::os::unix::fs::chown(&theirs, Some(65534), Some(65534)).unwrap();
            let e = cached_simulator(&theirs, "sim").unwrap_err().to_string();
            assert!(e.contains("another user"), "{e}");
        }
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn issue37_2_work_folders_are_fresh_private_and_unpredictable() {
        let root = scratch("fresh");
        let a = fresh_folder(&root, "run").unwrap();
        let b = fresh_folder(&root, "run").unwrap();
        assert_ne!(a, b);
        for d in [&a, &b] {
            let mode = std::fs::metadata(d).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o700, "{}", d.display());
            private_folder(d).unwrap();
        }
        let _ = std::fs::remove_dir_all(&root);
    }
}
