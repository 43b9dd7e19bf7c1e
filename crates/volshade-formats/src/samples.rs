//! Reading the sample block of a file: exact length, optional compression,
//! byte order to little-endian. Shared by every reader.

use crate::error::FormatError;
use crate::source::Source;
use flate2::read::{MultiGzDecoder, ZlibDecoder};
use std::io::{BufRead, Read};
use std::path::Path;

/// How the sample block is stored.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Compression {
    None,
    Gzip,
    Zlib,
}

/// Most decompressed bytes accepted after the declared samples: a stream
/// may carry a little padding, but not a second volume's worth.
pub const MAX_TRAILING_BYTES: u64 = 1 << 20;

/// Read `expected` bytes of samples from `source` starting at `offset`.
/// Uncompressed: the file's length is checked first, so a header that
/// declares more than the file holds is refused before any allocation.
/// Compressed: the buffer grows only as data actually decompresses, never
/// past `expected`, and the stream is then read to its end (bounded by
/// [`MAX_TRAILING_BYTES`]) so that its checksums and lengths are checked.
pub fn read_block(
    source: &Source<'_>,
    offset: u64,
    expected: usize,
    compression: Compression,
) -> Result<Vec<u8>, FormatError> {
    let path = source.path();
    let length = source.len();
    if compression == Compression::None {
        if offset > length || length - offset < expected as u64 {
            return Err(FormatError::Truncated {
                path: path.to_path_buf(),
                expected: expected as u64,
                found: length.saturating_sub(offset),
            });
        }
        return source.read_exact_at(offset, expected);
    }
    read_decompressed_block(source, offset, 0, expected, compression)
}

/// Decompress the stream that starts at `offset`, skip its first `skip`
/// decompressed bytes without keeping them (a `.nii.gz`'s header and
/// extensions, NRRD's byte skip under gzip), then read `expected` bytes and
/// check the stream's end, as [`read_block`] does.
pub fn read_decompressed_block(
    source: &Source<'_>,
    offset: u64,
    skip: u64,
    expected: usize,
    compression: Compression,
) -> Result<Vec<u8>, FormatError> {
    let path = source.path();
    if offset > source.len() {
        return Err(FormatError::Truncated {
            path: path.to_path_buf(),
            expected: expected as u64,
            found: 0,
        });
    }
    let raw = source.reader_at(offset)?;
    match compression {
        Compression::None => {
            let mut r = raw;
            skip_decompressed(path, &mut r, skip)?;
            read_counted(path, r, expected, false)
        }
        Compression::Gzip => {
            let mut r = MultiGzDecoder::new(raw);
            skip_decompressed(path, &mut r, skip)?;
            read_counted(path, r, expected, true)
        }
        Compression::Zlib => {
            let mut r = ZlibDecoder::new(raw);
            skip_decompressed(path, &mut r, skip)?;
            read_counted(path, r, expected, true)
        }
    }
}

/// Check that a detached data file named by `header`'s field is a regular file.
pub fn open_data_file<'a>(
    store: &crate::source::Store<'a>,
    header: &Path,
    field: &'static str,
    data: &Path,
) -> Result<Source<'a>, FormatError> {
    store.open(data).map_err(|e| match e {
        FormatError::Refused { reason, .. } => {
            FormatError::header(header, field, format!("{} {reason}", data.display()))
        }
        FormatError::Read { source, .. } => FormatError::header(
            header,
            field,
            format!("cannot read {}: {source}", data.display()),
        ),
        other => other,
    })
}

/// Skip `n` bytes of a decompressed stream without keeping them.
fn skip_decompressed(path: &Path, source: &mut impl Read, n: u64) -> Result<(), FormatError> {
    let skipped = std::io::copy(&mut source.by_ref().take(n), &mut std::io::sink())
        .map_err(|e| stream_error(path, e, 0, n as usize))?;
    if skipped < n {
        return Err(FormatError::Truncated {
            path: path.to_path_buf(),
            expected: n,
            found: skipped,
        });
    }
    Ok(())
}

fn stream_error(path: &Path, e: std::io::Error, got: usize, expected: usize) -> FormatError {
    FormatError::Header {
        path: path.to_path_buf(),
        field: "compressed data",
        reason: format!("{e} after {got} of {expected} bytes"),
    }
}

/// Read exactly `expected` bytes of the stream; compressed, then check that
/// it ends properly: every gzip member (or the zlib stream) is read to its
/// trailer, whose CRC and length are verified, and at most
/// [`MAX_TRAILING_BYTES`] more follow the declared samples.
fn read_counted(
    path: &Path,
    mut source: impl Read,
    expected: usize,
    compressed: bool,
) -> Result<Vec<u8>, FormatError> {
    let mut data = Vec::with_capacity(expected.min(64 << 20));
    let result = source.by_ref().take(expected as u64).read_to_end(&mut data);
    if let Err(e) = result {
        return Err(if compressed {
            stream_error(path, e, data.len(), expected)
        } else {
            FormatError::read(path, e)
        });
    }
    if data.len() < expected {
        return Err(FormatError::Truncated {
            path: path.to_path_buf(),
            expected: expected as u64,
            found: data.len() as u64,
        });
    }
    if compressed {
        // Read to the end of the stream: the trailers are checked only there.
        let trailing = std::io::copy(
            &mut source.by_ref().take(MAX_TRAILING_BYTES + 1),
            &mut std::io::sink(),
        )
        .map_err(|e| stream_error(path, e, expected, expected))?;
        if trailing > MAX_TRAILING_BYTES {
            return Err(FormatError::Header {
                path: path.to_path_buf(),
                field: "compressed data",
                reason: format!(
                    "the stream holds more than {MAX_TRAILING_BYTES} bytes past the {expected} the header declares"
                ),
            });
        }
    }
    Ok(data)
}

/// Skip `lines` lines from `offset` of a file, keeping nothing: the offset
/// of the byte after the last one skipped. A file that ends first is an
/// error naming `field`.
pub fn skip_lines(
    source: &Source<'_>,
    header: &Path,
    field: &'static str,
    offset: u64,
    lines: u64,
) -> Result<u64, FormatError> {
    let mut reader = std::io::BufReader::new(source.reader_at(offset)?);
    let mut position = offset;
    for done in 0..lines {
        loop {
            let buf = reader
                .fill_buf()
                .map_err(|e| FormatError::read(source.path(), e))?;
            if buf.is_empty() {
                return Err(FormatError::header(
                    header,
                    field,
                    format!(
                        "is {lines}, but {} ends after {done} lines",
                        source.path().display()
                    ),
                ));
            }
            match buf.iter().position(|&b| b == b'\n') {
                Some(k) => {
                    reader.consume(k + 1);
                    position += k as u64 + 1;
                    break;
                }
                None => {
                    let n = buf.len();
                    reader.consume(n);
                    position += n as u64;
                }
            }
        }
    }
    Ok(position)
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

/// Refuse a file too short for `whole` bytes of samples from `offset`: a
/// slab read checks the whole file's length, so that every processing
/// element refuses a truncated file alike, whichever planes it reads.
pub fn check_whole(source: &Source<'_>, offset: u64, whole: usize) -> Result<(), FormatError> {
    let length = source.len();
    if offset > length || length - offset < whole as u64 {
        return Err(FormatError::Truncated {
            path: source.path().to_path_buf(),
            expected: whole as u64,
            found: length.saturating_sub(offset),
        });
    }
    Ok(())
}

/// ITU-R BT.601 luminance of interleaved RGB, in the samples' type.
pub fn luminance(rgb: &[u8], voxel_type: crate::scalar_volume::VoxelType) -> Vec<u8> {
    let b = voxel_type.bytes();
    let mut out = Vec::with_capacity(rgb.len() / 3);
    for px in rgb.chunks_exact(3 * b) {
        let c = |k: usize| voxel_type.decode_le(&px[k * b..(k + 1) * b]);
        let y = (0.299 * c(0) + 0.587 * c(1) + 0.114 * c(2)).round();
        match b {
            1 => out.push(y as u8),
            2 => out.extend_from_slice(&(y as u16).to_le_bytes()),
            _ => out.extend_from_slice(&(y as u32).to_le_bytes()),
        }
    }
    out
}
