//! Atomic output: write beside the target, rename into place when complete.

use crate::error::FormatError;
use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// A temporary file beside `path` that becomes `path` on [`PendingOutput::commit`]
/// and is removed if dropped uncommitted. Create it before long work so an
/// unwritable destination fails at once.
pub struct PendingOutput {
    path: PathBuf,
    temporary: PathBuf,
    writer: Option<BufWriter<File>>,
}

impl PendingOutput {
    pub fn create(path: &Path) -> Result<Self, FormatError> {
        let name = path.file_name().ok_or_else(|| FormatError::Write {
            path: path.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidInput, "not a file name"),
        })?;
        let mut temporary_name = std::ffi::OsString::from(".");
        temporary_name.push(name);
        temporary_name.push(format!(".{}.partial", std::process::id()));
        let temporary = path.with_file_name(temporary_name);
        let file = File::create(&temporary).map_err(|source| FormatError::Write {
            path: path.to_path_buf(),
            source,
        })?;
        Ok(PendingOutput {
            path: path.to_path_buf(),
            temporary,
            writer: Some(BufWriter::new(file)),
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The writer for the contents.
    pub fn writer(&mut self) -> &mut BufWriter<File> {
        self.writer
            .as_mut()
            .expect("writer is present until commit")
    }

    /// An I/O error on this output, named by its final path.
    pub fn error(&self, source: std::io::Error) -> FormatError {
        FormatError::Write {
            path: self.path.clone(),
            source,
        }
    }

    /// Flush, sync and rename into place.
    pub fn commit(mut self) -> Result<(), FormatError> {
        let writer = self.writer.take().expect("commit runs once");
        let file = writer
            .into_inner()
            .map_err(|e| self.error(e.into_error()))?;
        file.sync_all().map_err(|e| self.error(e))?;
        drop(file);
        fs::rename(&self.temporary, &self.path).map_err(|e| self.error(e))
    }
}

impl Drop for PendingOutput {
    fn drop(&mut self) {
        if self.writer.is_some() {
            self.writer = None;
            let _ = fs::remove_file(&self.temporary);
        }
    }
}

/// Write a whole file atomically with `fill`.
pub fn write_atomically(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), FormatError> {
    let mut out = PendingOutput::create(path)?;
    fill(out.writer()).map_err(|e| out.error(e))?;
    out.commit()
}

/// The lower-case file name of a path ("" if it has none).
pub fn lower_file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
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

/// Write a text header and the samples: both in `path`, or (detached) the
/// samples in a `.raw` file beside it, whose file name `data_line` turns
/// into the header's last line.
pub fn write_header_and_samples(
    path: &Path,
    mut header: String,
    samples: &[u8],
    detached: bool,
    data_line: impl Fn(&str) -> String,
) -> Result<(), FormatError> {
    if detached {
        let raw = path.with_extension("raw");
        let raw_name = raw
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        header += &data_line(&raw_name);
        write_atomically(&raw, |w| w.write_all(samples))?;
        write_atomically(path, |w| w.write_all(header.as_bytes()))
    } else {
        header += &data_line("");
        write_atomically(path, |w| {
            w.write_all(header.as_bytes())?;
            w.write_all(samples)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failure_leaves_no_file_and_success_renames() {
        let dir = std::env::temp_dir().join(format!("volshade-output-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let target = dir.join("x.bin");
        let r = write_atomically(&target, |w| {
            w.write_all(b"half")?;
            Err(std::io::Error::other("boom"))
        });
        assert!(r.is_err());
        assert!(
            fs::read_dir(&dir).unwrap().next().is_none(),
            "no partial file left"
        );
        write_atomically(&target, |w| w.write_all(b"whole")).unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"whole");
        assert_eq!(fs::read_dir(&dir).unwrap().count(), 1);
        fs::remove_dir_all(&dir).unwrap();
        let e = write_atomically(&dir.join("missing/x.bin"), |_| Ok(())).unwrap_err();
        assert!(e.to_string().starts_with("cannot write "), "{e}");
    }
}
