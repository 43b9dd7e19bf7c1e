//! The one output path: nothing but the intended regular file is ever
//! replaced, and it is replaced only by a complete file.
//!
//! Every writer of volshade (images, animations, volumes, gradients,
//! waveforms, screenshots) goes through [`PendingOutput`]:
//!
//! 1. **The target is checked.** A path that exists must be a regular,
//!    writable file. A directory, FIFO, device node or socket is refused; so
//!    is a symbolic link, unless the policy says to follow links, in which
//!    case the link's final target (which must itself be a regular file) is
//!    the file replaced and the link is kept. An output that is the same file
//!    as one of the inputs (by device and inode, so hard links and other
//!    spellings count) is refused.
//! 2. **The bytes go to a temporary beside the target**, in the same folder
//!    (so the final rename is atomic), named `.NAME.<64 random bits>.partial`
//!    and opened with `create_new` (O_EXCL): an existing file or a planted
//!    symbolic link at that name makes the open fail rather than be followed.
//!    It takes the permissions of the file it replaces.
//! 3. **Commit** flushes, syncs, checks the target once more and renames the
//!    temporary over it. Any failure before the rename (a write error, a full
//!    disk, a target that became a directory) removes the temporary; so does
//!    dropping an uncommitted output, and so does [`remove_pending`], which
//!    the command line's SIGINT/SIGTERM handler calls before it exits.
//!
//! `-` names standard output for the formats that can stream there (PNG,
//! raw): the bytes are kept in memory and written only on commit, so a
//! failure leaves nothing half-written on the pipe either. A terminal is
//! refused as standard output for binary data.
//!
//! Two-file formats (NRRD `.nhdr`, MetaImage `.mhd`) name their data file
//! after the header's full name: `ct.nhdr` → `ct.nhdr.raw`, so that two
//! headers in one folder never share a data file (see
//! [`detached_data_path`]).

use crate::error::FormatError;
use std::fs::{self, File, OpenOptions};
use std::hash::{BuildHasher, Hasher};
use std::io::{BufWriter, IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// How an output may be placed.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct OutputPolicy {
    /// Write through a symbolic link to the regular file it names (the
    /// link stays); without it a link is refused.
    pub follow_symlinks: bool,
    /// Files that were read to make the output: none of them may be replaced.
    pub inputs: Vec<PathBuf>,
}

impl OutputPolicy {
    /// The same policy with these inputs added.
    pub fn with_inputs(&self, inputs: &[PathBuf]) -> OutputPolicy {
        let mut p = self.clone();
        p.inputs.extend(inputs.iter().cloned());
        p
    }
}

/// Where the bytes of a pending output collect.
pub enum Sink {
    /// The temporary file beside the target.
    File(File),
    /// Standard output's bytes, written on commit.
    Memory(Vec<u8>),
}

impl Write for Sink {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self {
            Sink::File(f) => f.write(buf),
            Sink::Memory(m) => m.write(buf),
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match self {
            Sink::File(f) => f.flush(),
            Sink::Memory(_) => Ok(()),
        }
    }
}

/// The writer an output's contents go to.
pub type OutputWriter = BufWriter<Sink>;

enum Target {
    /// `final_path` is replaced by `temporary` on commit.
    File {
        final_path: PathBuf,
        temporary: PathBuf,
    },
    Stdout,
}

/// An output being written; see the module docs. Create it before long
/// work so that an unusable destination fails at once.
pub struct PendingOutput {
    /// The path as the caller named it (for messages).
    path: PathBuf,
    target: Target,
    writer: Option<OutputWriter>,
}

/// Temporaries (files or scratch folders) not yet committed or removed:
/// what a signal handler must remove before the process exits.
static PENDING: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn register(path: &Path) {
    if let Ok(mut p) = PENDING.lock() {
        p.push(path.to_path_buf());
    }
}

fn unregister(path: &Path) {
    if let Ok(mut p) = PENDING.lock() {
        p.retain(|q| q != path);
    }
}

/// Remove every temporary file and scratch folder still pending. For a
/// signal handler that is about to end the process.
pub fn remove_pending() {
    let pending = match PENDING.lock() {
        Ok(mut p) => std::mem::take(&mut *p),
        Err(_) => return,
    };
    for path in pending {
        if path.is_dir() {
            let _ = fs::remove_dir_all(&path);
        } else {
            let _ = fs::remove_file(&path);
        }
    }
}

fn refused(path: &Path, reason: impl Into<String>) -> FormatError {
    FormatError::Refused {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

/// 64 bits no other process can predict: std's per-process random hash
/// keys (seeded from the operating system), the time and a counter.
fn random_u64() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u64(COUNTER.fetch_add(1, Ordering::Relaxed));
    h.write_u32(std::process::id());
    if let Ok(t) = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH) {
        h.write_u128(t.as_nanos());
    }
    h.finish()
}

/// What kind of thing a file is, for messages.
/// The longest file name most file systems take (`NAME_MAX`).
const NAME_MAX: usize = 255;

/// A name beside `path` for one of its temporaries:
/// `.NAME.<64 random bits>.SUFFIX`, with NAME shortened (never the random
/// part) so that the whole stays within [`NAME_MAX`] bytes and a target
/// whose own name is up to 255 bytes long can still be written.
fn temporary_named(path: &Path, name: &std::ffi::OsStr, suffix: &str) -> PathBuf {
    let tail = format!(".{:016x}.{suffix}", random_u64());
    let room = NAME_MAX - 1 - tail.len();
    let mut temporary_name = std::ffi::OsString::from(".");
    let bytes = name.as_encoded_bytes();
    if bytes.len() <= room {
        temporary_name.push(name);
    } else {
        // Cut at a character boundary, so a UTF-8 name stays UTF-8.
        let text = name.to_string_lossy();
        let mut end = room.min(text.len());
        while !text.is_char_boundary(end) {
            end -= 1;
        }
        temporary_name.push(&text[..end]);
    }
    temporary_name.push(tail);
    path.with_file_name(temporary_name)
}

/// [`temporary_named`] for `path`'s own file name.
fn temporary_beside(path: &Path, suffix: &str) -> PathBuf {
    temporary_named(path, path.file_name().unwrap_or_default(), suffix)
}

/// Whether standard output was closed when the process started. Rust's
/// runtime then opens `/dev/null` read-write on it, so every write would
/// vanish and the command would report success; a redirect to `/dev/null`
/// (`> /dev/null`) is opened write-only and is still honoured.
fn stdout_was_closed() -> bool {
    let stdout = std::io::stdout();
    let (Ok(out), Ok(null)) = (rustix::fs::fstat(&stdout), rustix::fs::stat("/dev/null")) else {
        return false;
    };
    let same = out.st_dev == null.st_dev && out.st_ino == null.st_ino;
    same && rustix::fs::fcntl_getfl(&stdout)
        .is_ok_and(|flags| flags & rustix::fs::OFlags::RWMODE == rustix::fs::OFlags::RDWR)
}

fn kind_of(file_type: &fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if file_type.is_fifo() {
            return "a FIFO";
        }
        if file_type.is_char_device() || file_type.is_block_device() {
            return "a device";
        }
        if file_type.is_socket() {
            return "a socket";
        }
    }
    if file_type.is_dir() {
        "a directory"
    } else if file_type.is_symlink() {
        "a symbolic link"
    } else {
        "not a regular file"
    }
}

/// Whether two paths name the same existing file (same device and inode;
/// elsewhere, the same canonical path).
pub fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        match (fs::metadata(a), fs::metadata(b)) {
            (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
            _ => false,
        }
    }
    #[cfg(not(unix))]
    {
        match (fs::canonicalize(a), fs::canonicalize(b)) {
            (Ok(x), Ok(y)) => x == y,
            _ => false,
        }
    }
}

/// The file an output named `path` replaces: `path` itself, or with
/// `follow_symlinks` the regular file a link leads to. Refuses anything
/// that is not (or does not lead to) a regular, writable file.
fn resolve_target(path: &Path, policy: &OutputPolicy) -> Result<PathBuf, FormatError> {
    if path.file_name().is_none() {
        return Err(refused(path, "is not a file name"));
    }
    let meta = match fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(path.to_path_buf()),
        Err(e) => {
            return Err(FormatError::Write {
                path: path.to_path_buf(),
                source: e,
            })
        }
    };
    let (final_path, meta) = if meta.file_type().is_symlink() {
        if !policy.follow_symlinks {
            return Err(refused(
                path,
                "is a symbolic link; volshade replaces only regular files (name the file itself, or give --follow-symlinks to write to the file it leads to)",
            ));
        }
        let target = fs::canonicalize(path)
            .map_err(|e| refused(path, format!("is a symbolic link that leads nowhere ({e})")))?;
        let meta = fs::metadata(&target).map_err(|e| FormatError::Write {
            path: target.clone(),
            source: e,
        })?;
        (target, meta)
    } else {
        (path.to_path_buf(), meta)
    };
    if !meta.file_type().is_file() {
        let kind = kind_of(&meta.file_type());
        let hint = if kind == "a directory" {
            "; name a file inside it"
        } else {
            "; volshade replaces only regular files (use -o - for standard output where the format allows it)"
        };
        return Err(refused(&final_path, format!("is {kind}{hint}")));
    }
    if meta.permissions().readonly() {
        return Err(refused(
            &final_path,
            "is read-only; volshade does not replace it",
        ));
    }
    Ok(final_path)
}

/// Refuse `target` if it is the same file as any input.
fn refuse_inputs_at(path: &Path, target: &Path, inputs: &[PathBuf]) -> Result<(), FormatError> {
    if let Some(input) = inputs.iter().find(|i| same_file(i, target)) {
        return Err(refused(
            path,
            format!(
                "is the input {}; write the output to another file",
                input.display()
            ),
        ));
    }
    Ok(())
}

impl PendingOutput {
    /// An output to the file `path`. `-` is refused (this output cannot go
    /// to standard output); see [`PendingOutput::create_or_stdout`].
    pub fn create(path: &Path, policy: &OutputPolicy) -> Result<Self, FormatError> {
        if path == Path::new("-") {
            return Err(refused(
                path,
                "standard output (-) takes only PNG images and raw samples; name a file",
            ));
        }
        let final_path = resolve_target(path, policy)?;
        refuse_inputs_at(path, &final_path, &policy.inputs)?;
        let name = final_path
            .file_name()
            .ok_or_else(|| refused(path, "is not a file name"))?
            .to_os_string();
        let permissions = fs::metadata(&final_path).ok().map(|m| m.permissions());
        let mut attempts = 0;
        let (temporary, file) = loop {
            let temporary = temporary_named(&final_path, &name, "partial");
            match OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&temporary)
            {
                Ok(file) => break (temporary, file),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && attempts < 16 => {
                    attempts += 1;
                }
                Err(source) => {
                    return Err(FormatError::Write {
                        path: path.to_path_buf(),
                        source,
                    })
                }
            }
        };
        register(&temporary);
        let out = PendingOutput {
            path: path.to_path_buf(),
            target: Target::File {
                final_path,
                temporary,
            },
            writer: Some(BufWriter::new(Sink::File(file))),
        };
        if let (Some(p), Some(Sink::File(f))) =
            (permissions, out.writer.as_ref().map(|w| w.get_ref()))
        {
            f.set_permissions(p).map_err(|e| out.error(e))?;
        }
        Ok(out)
    }

    /// Like [`PendingOutput::create`], but `-` is standard output (which
    /// must not be a terminal).
    pub fn create_or_stdout(path: &Path, policy: &OutputPolicy) -> Result<Self, FormatError> {
        if path != Path::new("-") {
            return Self::create(path, policy);
        }
        if std::io::stdout().is_terminal() {
            return Err(refused(
                path,
                "standard output is a terminal; redirect it to a file or a pipe",
            ));
        }
        if stdout_was_closed() {
            return Err(refused(
                path,
                "standard output is closed; redirect it to a file or a pipe",
            ));
        }
        Ok(PendingOutput {
            path: path.to_path_buf(),
            target: Target::Stdout,
            writer: Some(BufWriter::new(Sink::Memory(Vec::new()))),
        })
    }

    /// The path as named.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the output goes to standard output.
    pub fn is_stdout(&self) -> bool {
        matches!(self.target, Target::Stdout)
    }

    /// The writer for the contents.
    pub fn writer(&mut self) -> &mut OutputWriter {
        self.writer
            .as_mut()
            .expect("writer is present until commit")
    }

    /// An I/O error on this output, named by its path.
    pub fn error(&self, source: std::io::Error) -> FormatError {
        FormatError::Write {
            path: self.path.clone(),
            source,
        }
    }

    /// Refuse this output if its target is one of `inputs` (for outputs
    /// opened before the inputs were known).
    pub fn refuse_inputs(&self, inputs: &[PathBuf]) -> Result<(), FormatError> {
        match &self.target {
            Target::File { final_path, .. } => refuse_inputs_at(&self.path, final_path, inputs),
            Target::Stdout => Ok(()),
        }
    }

    /// Flush the buffered bytes and sync the temporary, so that what is
    /// left to do is the rename (standard output's bytes stay in memory).
    fn seal(&mut self) -> Result<(), FormatError> {
        let writer = self.writer.as_mut().expect("sealed before commit");
        writer.flush().map_err(|e| FormatError::Write {
            path: self.path.clone(),
            source: e,
        })?;
        if let Sink::File(file) = writer.get_ref() {
            file.sync_all().map_err(|e| self.error(e))?;
        }
        Ok(())
    }

    /// Flush, sync and rename into place (or write standard output).
    pub fn commit(mut self) -> Result<(), FormatError> {
        self.seal()?;
        let writer = self.writer.take().expect("commit runs once");
        let sink = writer
            .into_inner()
            .map_err(|e| self.error(e.into_error()))?;
        match (&self.target, sink) {
            (Target::Stdout, Sink::Memory(bytes)) => {
                let mut stdout = std::io::stdout().lock();
                stdout
                    .write_all(&bytes)
                    .and_then(|()| stdout.flush())
                    .map_err(|e| self.error(e))
            }
            (
                Target::File {
                    final_path,
                    temporary,
                },
                Sink::File(file),
            ) => {
                drop(file);
                // The target may have changed kind since it was checked.
                let policy = OutputPolicy {
                    follow_symlinks: false,
                    inputs: Vec::new(),
                };
                if fs::symlink_metadata(final_path).is_ok() {
                    let now = resolve_target(final_path, &policy)?;
                    if now != *final_path {
                        return Err(refused(&self.path, "changed while it was written"));
                    }
                }
                fs::rename(temporary, final_path).map_err(|e| self.error(e))?;
                unregister(temporary);
                if let Some(dir) = final_path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    // Make the rename durable; not every file system allows it.
                    if let Ok(d) = File::open(dir) {
                        let _ = d.sync_all();
                    }
                }
                Ok(())
            }
            _ => unreachable!("a file target writes to a file, stdout to memory"),
        }
    }
}

impl Drop for PendingOutput {
    fn drop(&mut self) {
        // Uncommitted, or a commit that failed before its rename: the
        // temporary goes (after a successful rename it no longer exists).
        if let Target::File { temporary, .. } = &self.target {
            self.writer = None;
            if fs::symlink_metadata(temporary).is_ok() {
                let _ = fs::remove_file(temporary);
            }
            unregister(temporary);
        }
    }
}

/// Write a whole file atomically with `fill`.
pub fn write_atomically(
    path: &Path,
    policy: &OutputPolicy,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), FormatError> {
    let mut out = PendingOutput::create(path, policy)?;
    fill(out.writer()).map_err(|e| out.error(e))?;
    out.commit()
}

/// A private folder beside an output, for a helper program's scratch file
/// (ffmpeg): created with `create_dir` (mode 0700 on Unix), so nobody else
/// can plant a link inside it; removed on drop and by [`remove_pending`].
pub struct ScratchDir {
    path: PathBuf,
}

impl ScratchDir {
    pub fn beside(output: &Path) -> Result<Self, FormatError> {
        let name = output.file_name().unwrap_or_default();
        let mut attempts = 0;
        loop {
            let path = temporary_named(output, name, "scratch");
            let mut builder = fs::DirBuilder::new();
            #[cfg(unix)]
            {
                use std::os::unix::fs::DirBuilderExt;
                builder.mode(0o700);
            }
            match builder.create(&path) {
                Ok(()) => {
                    register(&path);
                    return Ok(ScratchDir { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && attempts < 16 => {
                    attempts += 1
                }
                Err(source) => {
                    return Err(FormatError::Write {
                        path: output.to_path_buf(),
                        source,
                    })
                }
            }
        }
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for ScratchDir {
    fn drop(&mut self) {
        let _ = fs::remove_dir_all(&self.path);
        unregister(&self.path);
    }
}

/// The lower-case file name of a path ("" if it has none).
pub fn lower_file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

/// Check that `path` ends in one of `extensions` (lower-case, with the
/// dot); the error names them all.
pub fn check_extension(
    path: &Path,
    extensions: &[&str],
    expected: &'static str,
) -> Result<(), FormatError> {
    let name = lower_file_name(path);
    if extensions
        .iter()
        .any(|e| name.ends_with(e) && name.len() > e.len())
    {
        Ok(())
    } else {
        Err(FormatError::Extension {
            path: path.to_path_buf(),
            expected,
        })
    }
}

/// For a two-file format: `Ok(false)` if the name ends in `attached`,
/// `Ok(true)` if in `detached`, else an error naming both.
pub fn is_detached(
    path: &Path,
    attached: &str,
    detached: &str,
    expected: &'static str,
) -> Result<bool, FormatError> {
    let name = lower_file_name(path);
    if name.ends_with(detached) {
        Ok(true)
    } else if name.ends_with(attached) {
        Ok(false)
    } else {
        Err(FormatError::Extension {
            path: path.to_path_buf(),
            expected,
        })
    }
}

/// The data file of a detached header: the header's full name and `.raw`
/// (`ct.nhdr` → `ct.nhdr.raw`), so every header has a data file of its own.
pub fn detached_data_path(header: &Path) -> PathBuf {
    let mut name = header.file_name().unwrap_or_default().to_os_string();
    name.push(".raw");
    header.with_file_name(name)
}

/// The data file an existing detached header names (`data file:` in NRRD,
/// `ElementDataFile =` in MetaImage), resolved beside it; `None` if the
/// header cannot be read or names none.
fn data_file_named_by(header: &Path) -> Option<PathBuf> {
    let meta = fs::metadata(header).ok()?;
    if !meta.is_file() || meta.len() > 1 << 20 {
        return None;
    }
    let text = fs::read(header).ok()?;
    let text = String::from_utf8_lossy(&text);
    let name = text.lines().find_map(|line| {
        let line = line.trim();
        for key in ["data file:", "datafile:"] {
            if let Some(v) = line.strip_prefix(key) {
                return Some(v.trim().to_string());
            }
        }
        let (k, v) = line.split_once('=')?;
        (k.trim() == "ElementDataFile").then(|| v.trim().to_string())
    })?;
    let p = PathBuf::from(name);
    Some(if p.is_absolute() {
        p
    } else {
        header.parent().unwrap_or(Path::new(".")).join(p)
    })
}

/// Write a text header and the samples: both in `path`, or (detached) the
/// samples in [`detached_data_path`] beside it, whose file name
/// `data_line` turns into the header's last line. The data file may be
/// replaced only if it does not exist or is the data file of the header
/// being replaced; both files are written completely before either is
/// renamed into place.
pub fn write_header_and_samples(
    path: &Path,
    policy: &OutputPolicy,
    mut header: String,
    samples: &[u8],
    detached: bool,
    data_line: impl Fn(&str) -> String,
) -> Result<(), FormatError> {
    if !detached {
        header += &data_line("");
        return write_atomically(path, policy, |w| {
            w.write_all(header.as_bytes())?;
            w.write_all(samples)
        });
    }
    let raw = detached_data_path(path);
    if fs::symlink_metadata(&raw).is_ok()
        && !data_file_named_by(path).is_some_and(|named| same_file(&named, &raw))
    {
        return Err(refused(
            &raw,
            format!(
                "exists and is not the data file of {}; volshade does not replace it (remove it or name another output)",
                path.display()
            ),
        ));
    }
    let raw_name = raw
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    header += &data_line(&raw_name);
    let mut header_out = PendingOutput::create(path, policy)?;
    let mut raw_out = PendingOutput::create(&raw, policy)?;
    raw_out
        .writer()
        .write_all(samples)
        .map_err(|e| raw_out.error(e))?;
    header_out
        .writer()
        .write_all(header.as_bytes())
        .map_err(|e| header_out.error(e))?;
    commit_pair(raw_out, header_out)
}

/// Commit a detached data file and its header together: both are flushed
/// and synced before either is renamed, and if the header's rename fails
/// after the data file's, the data file is put back as it was (the old one
/// restored from a hard link taken before, a new one removed). A full disk
/// or any write error therefore leaves both files as they were.
pub(crate) fn commit_pair(
    mut data: PendingOutput,
    mut header: PendingOutput,
) -> Result<(), FormatError> {
    data.seal()?;
    header.seal()?;
    let data_path = match &data.target {
        Target::File { final_path, .. } => final_path.clone(),
        Target::Stdout => return Err(refused(&data.path, "a data file cannot be standard output")),
    };
    // The data file being replaced, kept under a private name until the
    // header is in place.
    let previous = match fs::symlink_metadata(&data_path) {
        Ok(_) => {
            let backup = temporary_beside(&data_path, "previous");
            match fs::hard_link(&data_path, &backup) {
                Ok(()) => {
                    register(&backup);
                    Some(backup)
                }
                Err(source) => {
                    return Err(FormatError::Write {
                        path: data.path.clone(),
                        source,
                    })
                }
            }
        }
        Err(_) => None,
    };
    if let Err(e) = data.commit() {
        if let Some(backup) = &previous {
            let _ = fs::remove_file(backup);
            unregister(backup);
        }
        return Err(e);
    }
    let result = header.commit();
    match (&result, &previous) {
        (Ok(()), Some(backup)) => {
            let _ = fs::remove_file(backup);
        }
        (Err(_), Some(backup)) => {
            let _ = fs::rename(backup, &data_path);
        }
        (Err(_), None) => {
            let _ = fs::remove_file(&data_path);
        }
        (Ok(()), None) => {}
    }
    if let Some(backup) = &previous {
        unregister(backup);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("volshade-output-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&dir);
        fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn failure_leaves_no_file_and_success_renames() {
        let dir = scratch("basic");
        let policy = OutputPolicy::default();
        let target = dir.join("x.bin");
        let r = write_atomically(&target, &policy, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("boom"))
        });
        assert!(r.is_err());
        assert!(names(&dir).is_empty(), "no partial file left");
        write_atomically(&target, &policy, |w| w.write_all(b"whole")).unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"whole");
        assert_eq!(names(&dir), vec!["x.bin"]);
        let e = write_atomically(&dir.join("missing/x.bin"), &policy, |_| Ok(())).unwrap_err();
        assert!(e.to_string().starts_with("cannot write "), "{e}");
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn temporaries_are_unpredictable_and_never_follow_a_planted_link() {
        let dir = scratch("names");
        let policy = OutputPolicy::default();
        let a = PendingOutput::create(&dir.join("x.png"), &policy).unwrap();
        let b = PendingOutput::create(&dir.join("x.png"), &policy).unwrap();
        let listed = names(&dir);
        assert_eq!(listed.len(), 2);
        assert_ne!(listed[0], listed[1]);
        for n in &listed {
            let random = n
                .strip_prefix(".x.png.")
                .and_then(|r| r.strip_suffix(".partial"))
                .unwrap_or_else(|| panic!("{n}"));
            assert!(
                random.len() == 16 && random.chars().all(|c| c.is_ascii_hexdigit()),
                "{n}"
            );
        }
        drop((a, b));
        assert!(names(&dir).is_empty());
        fs::remove_dir_all(&dir).unwrap();
    }

    /// Issue 13 (2): the temporary was `.NAME.PID.partial`, opened with
    /// `File::create`, so a link planted at that name made volshade write
    /// through it into any file the user could write.
    #[test]
    fn issue13_2_a_link_planted_at_a_predictable_temporary_name_is_not_followed() {
        let dir = scratch("planted");
        let victim = dir.join("victim.txt");
        fs::write(&victim, b"not yours").unwrap();
        let planted = dir.join(format!(".x.png.{}.partial", std::process::id()));
        std::os::unix::fs::symlink(&victim, &planted).unwrap();
        write_atomically(&dir.join("x.png"), &OutputPolicy::default(), |w| {
            w.write_all(b"image")
        })
        .unwrap();
        assert_eq!(fs::read(&victim).unwrap(), b"not yours");
        assert_eq!(fs::read(dir.join("x.png")).unwrap(), b"image");
        assert!(fs::symlink_metadata(&planted)
            .unwrap()
            .file_type()
            .is_symlink());
        fs::remove_dir_all(&dir).unwrap();
    }

    /// Issue 37 (1): when the header cannot be put in place after its data
    /// file was, the data file goes back to what it was — the old samples
    /// of a replaced pair, nothing for a new one.
    #[test]
    fn issue37_1_a_pair_whose_header_fails_leaves_its_data_file_as_it_was() {
        for replaced in [true, false] {
            let dir = scratch(if replaced {
                "pair-replaced"
            } else {
                "pair-new"
            });
            let header = dir.join("v.nhdr");
            let data = detached_data_path(&header);
            if replaced {
                fs::write(&header, b"old header").unwrap();
                fs::write(&data, b"old samples").unwrap();
            }
            let policy = OutputPolicy::default();
            let mut header_out = PendingOutput::create(&header, &policy).unwrap();
            let mut data_out = PendingOutput::create(&data, &policy).unwrap();
            data_out.writer().write_all(b"new samples").unwrap();
            header_out.writer().write_all(b"new header").unwrap();
            // The header's target turns into a folder: its rename is refused
            // after the data file's has been made.
            let _ = fs::remove_file(&header);
            fs::create_dir(&header).unwrap();
            assert!(commit_pair(data_out, header_out).is_err());
            if replaced {
                assert_eq!(fs::read(&data).unwrap(), b"old samples");
                assert_eq!(names(&dir), vec!["v.nhdr", "v.nhdr.raw"]);
            } else {
                assert_eq!(names(&dir), vec!["v.nhdr"]);
            }
            assert!(header.is_dir());
            assert!(PENDING.lock().unwrap().iter().all(|p| !p.starts_with(&dir)));
            fs::remove_dir_all(&dir).unwrap();
        }
    }

    /// Issue 37 (6): a temporary's name stays within NAME_MAX, cut at a
    /// character boundary, and keeps its random part and suffix.
    #[test]
    fn issue37_6_temporary_names_fit_the_file_system() {
        for name in [
            "x.png".to_string(),
            "é".repeat(125) + "x.png",
            "y".repeat(255),
        ] {
            let t = temporary_beside(&Path::new("/d").join(&name), "partial");
            let t = t.file_name().unwrap().to_str().unwrap().to_string();
            assert!(t.len() <= NAME_MAX, "{} bytes", t.len());
            assert!(t.starts_with('.') && t.ends_with(".partial"), "{t}");
            if name.len() < 200 {
                assert!(t.starts_with(&format!(".{name}.")), "{t}");
            }
        }
    }

    #[test]
    fn a_failed_commit_removes_its_temporary() {
        let dir = scratch("commit");
        let target = dir.join("t.raw");
        let mut out = PendingOutput::create(&target, &OutputPolicy::default()).unwrap();
        out.writer().write_all(b"bytes").unwrap();
        // The target becomes a directory while the output is written.
        fs::create_dir(&target).unwrap();
        let e = out.commit().unwrap_err().to_string();
        assert!(e.contains("directory"), "{e}");
        assert_eq!(names(&dir), vec!["t.raw"]);
        assert!(target.is_dir());
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn remove_pending_removes_what_a_signal_would_leave() {
        let dir = scratch("pending");
        let out = PendingOutput::create(&dir.join("p.png"), &OutputPolicy::default()).unwrap();
        let scratch_dir = ScratchDir::beside(&dir.join("p.mp4")).unwrap();
        assert_eq!(names(&dir).len(), 2);
        remove_pending();
        assert!(names(&dir).is_empty());
        drop((out, scratch_dir));
        fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn detached_data_files_are_named_after_the_whole_header_name() {
        assert_eq!(
            detached_data_path(Path::new("/a/ct.nhdr")),
            PathBuf::from("/a/ct.nhdr.raw")
        );
        let dir = scratch("detached");
        let policy = OutputPolicy::default();
        let header = dir.join("v.mhd");
        let line = |raw: &str| format!("ElementDataFile = {raw}\n");
        write_header_and_samples(&header, &policy, "NDims = 3\n".into(), b"abc", true, line)
            .unwrap();
        // Replacing the header replaces its own data file.
        write_header_and_samples(&header, &policy, "NDims = 3\n".into(), b"xyz", true, line)
            .unwrap();
        assert_eq!(fs::read(dir.join("v.mhd.raw")).unwrap(), b"xyz");
        // A data file that belongs to no header being replaced is kept.
        fs::write(dir.join("w.mhd.raw"), b"someone's").unwrap();
        let e =
            write_header_and_samples(&dir.join("w.mhd"), &policy, String::new(), b"1", true, line)
                .unwrap_err()
                .to_string();
        assert!(
            e.contains("w.mhd.raw") && e.contains("not the data file"),
            "{e}"
        );
        assert_eq!(fs::read(dir.join("w.mhd.raw")).unwrap(), b"someone's");
        assert!(!dir.join("w.mhd").exists());
        fs::remove_dir_all(&dir).unwrap();
    }
}
