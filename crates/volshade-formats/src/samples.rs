//! Reading the sample block of a file: exact length, optional compression,
//! byte order to little-endian. Shared by every reader.

use crate::error::FormatError;
use flate2::read::{GzDecoder, ZlibDecoder};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

/// How the sample block is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    None,
    Gzip,
    Zlib,
}

/// Read `expected` bytes of samples from `path` starting at `offset`.
/// Uncompressed: the file size is checked first, so a header that declares
/// more than the file holds is refused before any allocation. Compressed:
/// the buffer grows only as data actually decompresses, up to `expected`.
pub fn read_block(
    path: &Path,
    offset: u64,
    expected: usize,
    compression: Compression,
) -> Result<Vec<u8>, FormatError> {
    let mut file = File::open(path).map_err(|e| FormatError::read(path, e))?;
    let length = file
        .metadata()
        .map_err(|e| FormatError::read(path, e))?
        .len();
    if offset > length {
        return Err(FormatError::Truncated {
            path: path.to_path_buf(),
            expected: expected as u64,
            found: 0,
        });
    }
    if compression == Compression::None && length - offset < expected as u64 {
        return Err(FormatError::Truncated {
            path: path.to_path_buf(),
            expected: expected as u64,
            found: length - offset,
        });
    }
    file.seek(SeekFrom::Start(offset))
        .map_err(|e| FormatError::read(path, e))?;
    let limited = file.take(if compression == Compression::None {
        expected as u64
    } else {
        length - offset
    });
    read_all(path, limited, expected, compression)
}

/// Check that a detached data file named by `header`'s field exists.
pub fn check_data_file(header: &Path, field: &'static str, data: &Path) -> Result<(), FormatError> {
    match std::fs::metadata(data) {
        Ok(m) if m.is_file() => Ok(()),
        Ok(_) => Err(FormatError::header(
            header,
            field,
            format!("{} is not a file", data.display()),
        )),
        Err(e) => Err(FormatError::header(
            header,
            field,
            format!("cannot read {}: {e}", data.display()),
        )),
    }
}

/// Read `expected` bytes from an in-memory or streamed source.
pub fn read_all(
    path: &Path,
    source: impl Read,
    expected: usize,
    compression: Compression,
) -> Result<Vec<u8>, FormatError> {
    let mut data = Vec::with_capacity(expected.min(64 << 20));
    let result = match compression {
        Compression::None => source.take(expected as u64).read_to_end(&mut data),
        Compression::Gzip => GzDecoder::new(source)
            .take(expected as u64)
            .read_to_end(&mut data),
        Compression::Zlib => ZlibDecoder::new(source)
            .take(expected as u64)
            .read_to_end(&mut data),
    };
    if let Err(e) = result {
        // A corrupt or cut compressed stream: report as truncated if nothing
        // else explains it.
        if data.len() < expected && compression != Compression::None {
            return Err(FormatError::Header {
                path: path.to_path_buf(),
                field: "compressed data",
                reason: format!("{e} after {} of {expected} bytes", data.len()),
            });
        }
        return Err(FormatError::read(path, e));
    }
    if data.len() < expected {
        return Err(FormatError::Truncated {
            path: path.to_path_buf(),
            expected: expected as u64,
            found: data.len() as u64,
        });
    }
    Ok(data)
}

/// Swap big-endian samples of `size` bytes in place to little-endian.
pub fn to_little_endian(data: &mut [u8], size: usize, big_endian: bool) {
    if big_endian && size > 1 {
        for sample in data.chunks_exact_mut(size) {
            sample.reverse();
        }
    }
}

/// Parse whitespace- (or comma-) separated numbers.
pub fn numbers(text: &str) -> Option<Vec<f64>> {
    text.split(|c: char| c.is_whitespace() || c == ',')
        .filter(|t| !t.is_empty())
        .map(|t| t.parse::<f64>().ok())
        .collect()
}

/// Parse exactly N whole numbers ≥ 0 as sizes.
pub fn sizes(text: &str) -> Option<Vec<usize>> {
    text.split_whitespace()
        .map(|t| t.parse::<usize>().ok())
        .collect()
}
