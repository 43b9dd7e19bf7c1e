//! Where a reader's bytes come from: the file system, or named buffers in
//! memory.
//!
//! Every reader takes a [`Store`] and a path, and asks the store for each
//! file it needs: the header, a detached data file, the slices of a DICOM
//! directory. [`Store::Disk`] is the file system; [`Store::Memory`] is a
//! list of named byte buffers, so that fuzz targets, unit tests and
//! bindings run every reader, detached headers and DICOM directories
//! included, without touching the disk (the byte-slice entry point
//! `open_bytes` in [`crate::read`]).
//!
//! A [`Source`] is one opened regular file and its length, taken once when
//! it is opened: every read is bounded by that length, so a file that grows
//! while it is read (or claims more than it has) cannot make a reader loop
//! or allocate past it. On disk, anything but a regular file (a FIFO, a
//! device such as `/dev/zero`, a socket) is refused before it is opened,
//! and opened non-blocking so that a FIFO swapped in at the last moment
//! cannot hang the process.

use crate::error::FormatError;
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Where files are looked up.
#[derive(Clone, Copy, Debug)]
pub enum Store<'a> {
    /// The file system.
    Disk,
    /// Named buffers; a path matches an entry exactly as written.
    Memory(&'a [(PathBuf, Vec<u8>)]),
}

/// One opened regular file.
pub struct Source<'a> {
    path: PathBuf,
    len: u64,
    kind: Kind<'a>,
}

enum Kind<'a> {
    File(File),
    Bytes(&'a [u8]),
}

/// A reader over part of a [`Source`].
pub enum SourceReader<'s> {
    File(std::io::Take<&'s File>),
    Bytes(&'s [u8]),
}

impl Read for SourceReader<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        match self {
            SourceReader::File(f) => f.read(buf),
            SourceReader::Bytes(b) => b.read(buf),
        }
    }
}

fn not_regular(path: &Path, file_type: &std::fs::FileType) -> FormatError {
    #[cfg(unix)]
    let kind = {
        use std::os::unix::fs::FileTypeExt;
        if file_type.is_fifo() {
            "a FIFO"
        } else if file_type.is_char_device() || file_type.is_block_device() {
            "a device"
        } else if file_type.is_socket() {
            "a socket"
        } else if file_type.is_dir() {
            "a directory"
        } else {
            "not a regular file"
        }
    };
    #[cfg(not(unix))]
    let kind = if file_type.is_dir() {
        "a directory"
    } else {
        "not a regular file"
    };
    FormatError::Refused {
        path: path.to_path_buf(),
        reason: format!("is {kind}; volshade reads regular files (and DICOM directories)"),
    }
}

impl<'a> Store<'a> {
    /// Open a regular file.
    pub fn open(&self, path: &Path) -> Result<Source<'a>, FormatError> {
        match self {
            Store::Disk => {
                let meta = std::fs::metadata(path).map_err(|e| FormatError::read(path, e))?;
                if !meta.is_file() {
                    return Err(not_regular(path, &meta.file_type()));
                }
                let mut options = std::fs::OpenOptions::new();
                options.read(true);
                #[cfg(unix)]
                {
                    use std::os::unix::fs::OpenOptionsExt;
                    options.custom_flags(libc::O_NONBLOCK | libc::O_NOCTTY);
                }
                let file = options.open(path).map_err(|e| FormatError::read(path, e))?;
                let meta = file.metadata().map_err(|e| FormatError::read(path, e))?;
                if !meta.is_file() {
                    return Err(not_regular(path, &meta.file_type()));
                }
                Ok(Source {
                    path: path.to_path_buf(),
                    len: meta.len(),
                    kind: Kind::File(file),
                })
            }
            Store::Memory(entries) => {
                let bytes = entries
                    .iter()
                    .find(|(p, _)| p == path)
                    .map(|(_, b)| b.as_slice())
                    .ok_or_else(|| FormatError::read(path, std::io::ErrorKind::NotFound.into()))?;
                Ok(Source {
                    path: path.to_path_buf(),
                    len: bytes.len() as u64,
                    kind: Kind::Bytes(bytes),
                })
            }
        }
    }

    /// Whether `path` is a directory.
    pub fn is_dir(&self, path: &Path) -> bool {
        match self {
            Store::Disk => path.is_dir(),
            Store::Memory(entries) => entries.iter().any(|(p, _)| p.parent() == Some(path)),
        }
    }

    /// The regular files directly inside `dir`, sorted by name.
    pub fn list_dir(&self, dir: &Path) -> Result<Vec<PathBuf>, FormatError> {
        let mut files: Vec<PathBuf> = match self {
            Store::Disk => std::fs::read_dir(dir)
                .map_err(|e| FormatError::read(dir, e))?
                .filter_map(|entry| entry.ok().map(|e| e.path()))
                .filter(|p| p.is_file())
                .collect(),
            Store::Memory(entries) => entries
                .iter()
                .filter(|(p, _)| p.parent() == Some(dir))
                .map(|(p, _)| p.clone())
                .collect(),
        };
        files.sort();
        Ok(files)
    }
}

impl<'a> Source<'a> {
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The file's length in bytes when it was opened.
    pub fn len(&self) -> u64 {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Where the file's last `n` bytes start (NRRD `byte skip: -1`,
    /// MetaImage `HeaderSize = -1`); a file shorter than `n` is truncated.
    pub fn offset_of_last(&self, n: usize) -> Result<u64, FormatError> {
        self.len
            .checked_sub(n as u64)
            .ok_or(FormatError::Truncated {
                path: self.path.clone(),
                expected: n as u64,
                found: self.len,
            })
    }

    /// A reader from `offset` to the end of the file (as it was opened).
    pub fn reader_at(&self, offset: u64) -> Result<SourceReader<'_>, FormatError> {
        let offset = offset.min(self.len);
        match &self.kind {
            Kind::File(file) => {
                let mut f = file;
                f.seek(SeekFrom::Start(offset))
                    .map_err(|e| FormatError::read(&self.path, e))?;
                Ok(SourceReader::File(f.take(self.len - offset)))
            }
            Kind::Bytes(b) => Ok(SourceReader::Bytes(&b[offset as usize..])),
        }
    }

    /// The first `n` bytes (fewer if the file is shorter).
    pub fn prefix(&self, n: u64) -> Result<Vec<u8>, FormatError> {
        let n = n.min(self.len);
        let mut out = Vec::with_capacity(n as usize);
        self.reader_at(0)?
            .take(n)
            .read_to_end(&mut out)
            .map_err(|e| FormatError::read(&self.path, e))?;
        Ok(out)
    }

    /// Exactly `n` bytes from `offset`; the file's length was checked by
    /// the caller, so a short read means the file shrank.
    pub fn read_exact_at(&self, offset: u64, n: usize) -> Result<Vec<u8>, FormatError> {
        let available = self.len.saturating_sub(offset);
        if (n as u64) > available {
            return Err(FormatError::Truncated {
                path: self.path.clone(),
                expected: n as u64,
                found: available,
            });
        }
        let mut out = buffer(n);
        match &self.kind {
            // A large read on several threads, each its own part of the
            // file by position: the copy from the page cache is the cost.
            Kind::File(file) if n >= PARALLEL_READ => {
                use std::os::unix::fs::FileExt;
                let threads = std::thread::available_parallelism().map_or(1, |t| t.get().min(8));
                let parts: Vec<(usize, &mut [u8])> = out
                    .chunks_mut(n.div_ceil(threads).next_multiple_of(4096))
                    .enumerate()
                    .collect();
                let chunk = parts.first().map_or(0, |(_, c)| c.len());
                let failed = std::sync::Mutex::new(None);
                volshade_core::processing_elements::for_each(threads, parts, |(k, part)| {
                    if let Err(e) = file.read_exact_at(part, offset + (k * chunk) as u64) {
                        *failed.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
                    }
                });
                if let Some(e) = failed.into_inner().unwrap_or_else(|p| p.into_inner()) {
                    return Err(FormatError::read(&self.path, e));
                }
            }
            _ => self
                .reader_at(offset)?
                .read_exact(&mut out)
                .map_err(|e| FormatError::read(&self.path, e))?,
        }
        Ok(out)
    }
}

/// Reads at least this large are split among threads.
const PARALLEL_READ: usize = 32 << 20;

/// Buffers at least this large are recycled (see [`recycle`]).
const RECYCLED: usize = 1 << 20;

thread_local! {
    /// The largest buffer given back on this thread, for the next large read.
    static SPARE: std::cell::RefCell<Vec<u8>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// Give a buffer no longer needed to the next large read on this thread:
/// a volume read a slab at a time reads each slab into the last one's
/// memory, whose pages are already mapped, instead of faulting in fresh
/// pages for every slab (which cost more than the copy). Only the largest
/// buffer is kept.
pub fn recycle(buffer: Vec<u8>) {
    if buffer.capacity() >= RECYCLED {
        SPARE.with(|spare| {
            let mut spare = spare.borrow_mut();
            if buffer.capacity() > spare.capacity() {
                *spare = buffer;
            }
        });
    }
}

/// A buffer of `n` bytes to be overwritten: the recycled buffer (its
/// mapped pages kept, its old bytes left where they are, only the growth
/// zeroed) unless it is much larger than `n` (a small read does not hold
/// a large buffer) or `n` is small; else `n` zero bytes.
pub(crate) fn buffer(n: usize) -> Vec<u8> {
    if n < RECYCLED {
        return vec![0u8; n];
    }
    let mut out = SPARE.with(|spare| std::mem::take(&mut *spare.borrow_mut()));
    if out.capacity() / 2 > n {
        SPARE.with(|spare| *spare.borrow_mut() = out);
        return vec![0u8; n];
    }
    if out.len() >= n {
        out.truncate(n);
    } else {
        out.reserve_exact(n - out.len());
        out.resize(n, 0);
    }
    out
}
