//! NRRD: `.nrrd` with the header attached, `.nhdr` with a detached data file.
//!
//! The header is the magic line `NRRD000N`, then `field: value` lines (and
//! `key:=value` pairs, ignored) up to a blank line; `#` lines are comments.
//! Read: `type` (all of NRRD's spellings of u8 … f64), `dimension` 2..=4
//! (the three spatial axes first, a fourth axis read as time points),
//! `sizes`, `spacings` or `space directions` with `space` (RAS or LPS) and
//! `space origin`, `endian`, `encoding` raw or gzip, `data file` (relative to
//! the header's folder; a name may hold spaces), `byte skip` (−1 with raw
//! encoding: the samples are the file's last bytes; with gzip it counts
//! decompressed bytes, at most the sample limit) and `line skip` (lines of
//! the data file, which must have them). Every offset is checked
//! arithmetic. Other encodings (ascii, bzip2, hex) and data-file lists are
//! refused by name. Written by hand: there is no maintained NRRD crate, and
//! the format is a page of text.
//!
//! Write: `.nrrd` (attached, raw) or `.nhdr` + `NAME.nhdr.raw` beside it, little
//! endian, geometry as `space: left-posterior-superior` with `space
//! directions` and `space origin` when oriented, else `spacings`. Numbers are
//! written in Rust's shortest round-trip form, so they read back exactly.

use crate::error::FormatError;
use crate::output::OutputPolicy;
use crate::samples::{check_whole, numbers, read_block, sizes, to_little_endian, Compression};
use crate::scalar_volume::{
    check_spacing, flip_ras_lps, split_direction, Format, Limits, Rescale, ScalarVolume, VoxelType,
    IDENTITY_DIRECTION,
};
use crate::slab::{as_part, samples_to_read, SlabChoice};
use crate::source::{SourceReader, Store};
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

/// Most header bytes read before the blank line: a header is text, not data.
const MAX_HEADER_BYTES: u64 = 1 << 20;

fn voxel_type_of(name: &str) -> Option<VoxelType> {
    Some(match name {
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => VoxelType::U8,
        "signed char" | "int8" | "int8_t" => VoxelType::I8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => {
            VoxelType::I16
        }
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => {
            VoxelType::U16
        }
        "int" | "signed int" | "int32" | "int32_t" => VoxelType::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => VoxelType::U32,
        "float" => VoxelType::F32,
        "double" => VoxelType::F64,
        _ => return None,
    })
}

fn type_name(t: VoxelType) -> &'static str {
    match t {
        VoxelType::U8 => "uint8",
        VoxelType::I8 => "int8",
        VoxelType::U16 => "uint16",
        VoxelType::I16 => "int16",
        VoxelType::U32 => "uint32",
        VoxelType::I32 => "int32",
        VoxelType::F32 => "float",
        VoxelType::F64 => "double",
    }
}

/// Parse "(a,b,c) (d,e,f) none …" into vectors (None for "none").
fn vectors(text: &str) -> Option<Vec<Option<Vec<f64>>>> {
    let mut out = Vec::new();
    let mut rest = text.trim();
    while !rest.is_empty() {
        if let Some(r) = rest.strip_prefix("none") {
            out.push(None);
            rest = r.trim_start();
        } else if rest.starts_with('(') {
            let end = rest.find(')')?;
            out.push(Some(numbers(&rest[1..end])?));
            rest = rest[end + 1..].trim_start();
        } else {
            return None;
        }
    }
    Some(out)
}

/// Read a NRRD file (attached or detached header).
pub fn read(
    store: &Store<'_>,
    path: &Path,
    limits: &Limits,
    slab: Option<&SlabChoice>,
) -> Result<ScalarVolume, FormatError> {
    let source = store.open(path)?;
    let mut reader = BufReader::new(source.reader_at(0)?.take(MAX_HEADER_BYTES));
    let mut line = String::new();
    let mut header_bytes = 0u64;
    let mut next_line = |reader: &mut BufReader<std::io::Take<SourceReader<'_>>>,
                         line: &mut String|
     -> Result<bool, FormatError> {
        line.clear();
        let n = reader
            .read_line(line)
            .map_err(|e| FormatError::header(path, "header", e.to_string()))?;
        header_bytes += n as u64;
        Ok(n > 0)
    };
    if !next_line(&mut reader, &mut line)? || !line.starts_with("NRRD000") {
        return Err(FormatError::header(
            path,
            "magic",
            "the file does not start with NRRD000N",
        ));
    }
    let mut fields: Vec<(String, String)> = Vec::new();
    let mut ended = false;
    while next_line(&mut reader, &mut line)? {
        let text = line.trim_end_matches(['\n', '\r']);
        if text.is_empty() {
            ended = true;
            break;
        }
        if text.starts_with('#') || text.contains(":=") {
            continue;
        }
        let (key, value) = text.split_once(": ").ok_or_else(|| {
            FormatError::header(
                path,
                "header",
                format!("line '{text}' is not 'field: value'"),
            )
        })?;
        fields.push((key.trim().to_ascii_lowercase(), value.trim().to_string()));
    }
    let get = |key: &str| {
        fields
            .iter()
            .rev()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    };
    let require =
        |key: &'static str| get(key).ok_or_else(|| FormatError::header(path, key, "is missing"));

    let type_text = require("type")?;
    let voxel_type = voxel_type_of(type_text)
        .ok_or_else(|| FormatError::unsupported(path, format!("type '{type_text}'")))?;
    let dimension: usize = require("dimension")?
        .parse()
        .map_err(|_| FormatError::header(path, "dimension", "is not a whole number"))?;
    if !(2..=4).contains(&dimension) {
        return Err(FormatError::unsupported(
            path,
            format!("dimension {dimension} (2, 3 or 4 are read)"),
        ));
    }
    let sz = sizes(require("sizes")?)
        .ok_or_else(|| FormatError::header(path, "sizes", "is not a list of whole numbers"))?;
    if sz.len() != dimension {
        return Err(FormatError::header(
            path,
            "sizes",
            format!("has {} entries; dimension is {dimension}", sz.len()),
        ));
    }
    let dims = [sz[0], sz[1], if dimension > 2 { sz[2] } else { 1 }];
    let time_points = if dimension == 4 { sz[3] } else { 1 };

    let encoding = get("encoding").unwrap_or("raw");
    let compression = match encoding {
        "raw" => Compression::None,
        "gzip" | "gz" => Compression::Gzip,
        other => {
            return Err(FormatError::unsupported(
                path,
                format!("encoding '{other}' (raw and gzip are read)"),
            ))
        }
    };
    let (part_skip, bytes, whole, part) =
        samples_to_read(path, limits, slab, &sz, voxel_type, compression)?;
    let big_endian = match get("endian") {
        Some("big") => true,
        Some("little") | None => false,
        Some(other) => {
            return Err(FormatError::header(
                path,
                "endian",
                format!("is '{other}'; little or big"),
            ))
        }
    };
    if voxel_type.bytes() > 1 && get("endian").is_none() {
        return Err(FormatError::header(
            path,
            "endian",
            "is missing for a multi-byte type",
        ));
    }

    // Geometry.
    let mut oriented = false;
    let mut direction = IDENTITY_DIRECTION;
    let mut origin = [0.0; 3];
    let spacing = if let Some(text) = get("space directions") {
        let v = vectors(text).ok_or_else(|| {
            FormatError::header(path, "space directions", "is not a list of (x,y,z) vectors")
        })?;
        if v.len() != dimension
            || v.iter()
                .take(dims_spatial(dimension))
                .any(|d| d.as_ref().is_none_or(|d| d.len() != 3))
        {
            return Err(FormatError::header(
                path,
                "space directions",
                "needs one (x,y,z) vector per spatial axis",
            ));
        }
        let mut scaled = [[0.0; 3]; 3];
        for axis in 0..dims_spatial(dimension) {
            let d = v[axis].as_ref().expect("checked above");
            for r in 0..3 {
                scaled[r][axis] = d[r];
            }
        }
        if dimension == 2 {
            scaled[2][2] = 1.0;
        }
        let (unit, lengths) = split_direction(path, "space directions", scaled)?;
        direction = unit;
        oriented = true;
        if let Some(o) = get("space origin") {
            let v = vectors(o)
                .and_then(|v| v.into_iter().next().flatten())
                .filter(|v| v.len() == 3);
            let v = v.ok_or_else(|| FormatError::header(path, "space origin", "is not (x,y,z)"))?;
            origin = [v[0], v[1], v[2]];
        }
        match get("space").unwrap_or("left-posterior-superior") {
            "left-posterior-superior" | "LPS" => {}
            "right-anterior-superior" | "RAS" => flip_ras_lps(&mut direction, &mut origin),
            other => {
                return Err(FormatError::unsupported(
                    path,
                    format!("space '{other}' (RAS and LPS are read)"),
                ))
            }
        }
        lengths
    } else if let Some(text) = get("spacings") {
        let v = numbers(&text.replace("nan", "1").replace("NaN", "1"))
            .filter(|v| v.len() == dimension)
            .ok_or_else(|| {
                FormatError::header(path, "spacings", format!("needs {dimension} numbers"))
            })?;
        [v[0], v[1], if dimension > 2 { v[2] } else { 1.0 }]
    } else {
        [1.0; 3]
    };
    let spacing = check_spacing(path, "spacings", spacing)?;

    // Where the samples are.
    let data_source;
    let (samples_file, offset) = match get("data file").or(get("datafile")) {
        Some(name) => {
            if is_file_list(name) {
                return Err(FormatError::unsupported(
                    path,
                    format!("data file lists ('{name}'); one data file is read"),
                ));
            }
            let detached = PathBuf::from(name);
            let detached = if detached.is_absolute() {
                detached
            } else {
                path.parent().unwrap_or(Path::new(".")).join(detached)
            };
            data_source = crate::samples::open_data_file(store, path, "data file", &detached)?;
            (&data_source, 0u64)
        }
        None => {
            if !ended {
                return Err(FormatError::header(
                    path,
                    "header",
                    "has no blank line before the data",
                ));
            }
            (&source, header_bytes)
        }
    };
    let skip_lines: u64 = get("line skip")
        .unwrap_or("0")
        .parse()
        .map_err(|_| FormatError::header(path, "line skip", "is not a whole number ≥ 0"))?;
    let byte_skip = match get("byte skip").unwrap_or("0") {
        "-1" if compression == Compression::None => None,
        "-1" => {
            return Err(FormatError::header(
                path,
                "byte skip",
                "is -1, which NRRD allows only with raw encoding",
            ))
        }
        text => Some(text.parse::<u64>().map_err(|_| {
            FormatError::header(path, "byte skip", "is not a whole number ≥ 0 (or -1)")
        })?),
    };
    let offset = if skip_lines > 0 {
        crate::samples::skip_lines(samples_file, path, "line skip", offset, skip_lines)?
    } else {
        offset
    };
    let mut data = match (compression, byte_skip) {
        (Compression::None, None) => {
            // -1: the samples are the file's last bytes.
            let start = samples_file.offset_of_last(whole)?.max(offset);
            if part.is_some() {
                check_whole(samples_file, start, whole)?;
            }
            read_block(samples_file, start + part_skip, bytes, compression)?
        }
        (Compression::None, Some(skip)) => {
            let start = offset.checked_add(skip).ok_or_else(|| {
                FormatError::header(path, "byte skip", format!("{skip} is past any file's end"))
            })?;
            if part.is_some() {
                check_whole(samples_file, start, whole)?;
            }
            read_block(samples_file, start + part_skip, bytes, compression)?
        }
        (_, skip) => {
            // Byte skip counts decompressed bytes; inflating them is bounded
            // by the limit on sample bytes.
            let skip = skip.unwrap_or(0);
            if skip > limits.max_bytes {
                return Err(FormatError::header(
                    path,
                    "byte skip",
                    format!("is {skip}; at most {} with gzip encoding", limits.max_bytes),
                ));
            }
            crate::samples::read_decompressed_block(samples_file, offset, skip, bytes, compression)?
        }
    };
    let sources = if samples_file.path() == path {
        vec![path.to_path_buf()]
    } else {
        vec![path.to_path_buf(), samples_file.path().to_path_buf()]
    };
    to_little_endian(&mut data, voxel_type.bytes(), big_endian);
    Ok(as_part(
        ScalarVolume {
            dims,
            time_points,
            spacing,
            voxel_type,
            data,
            rescale: Rescale::IDENTITY,
            direction,
            origin,
            oriented,
            format: Format::Nrrd,
            sources,
            nifti_codes: None,
            part: None,
        },
        part,
    ))
}

/// Whether a `data file` value is one of NRRD's multi-file forms: `LIST`,
/// or `<format> <min> <max> <step> [<subdim>]` with a printf pattern. Any
/// other value, spaces included, is one file name.
fn is_file_list(value: &str) -> bool {
    if value == "LIST" || value.starts_with("LIST ") {
        return true;
    }
    let words: Vec<&str> = value.split_whitespace().collect();
    words.len() >= 4
        && words[0].contains('%')
        && words[1..].iter().all(|w| w.parse::<i64>().is_ok())
}

fn dims_spatial(dimension: usize) -> usize {
    dimension.min(3)
}

fn vector(v: [f64; 3]) -> String {
    format!("({},{},{})", v[0], v[1], v[2])
}

/// Write `.nrrd` (attached) or `.nhdr` with its data file beside it
/// ([`crate::output::detached_data_path`]).
pub fn write(path: &Path, volume: &ScalarVolume, policy: &OutputPolicy) -> Result<(), FormatError> {
    let detached = crate::output::is_detached(path, ".nrrd", ".nhdr", ".nrrd or .nhdr")?;
    let volume = crate::window::bake_rescale(volume);
    let four = volume.time_points > 1;
    let mut h = String::from("NRRD0004\n# written by volshade\n");
    h += &format!("type: {}\n", type_name(volume.voxel_type));
    h += &format!("dimension: {}\n", if four { 4 } else { 3 });
    let [nx, ny, nz] = volume.dims;
    h += &format!(
        "sizes: {nx} {ny} {nz}{}\n",
        if four {
            format!(" {}", volume.time_points)
        } else {
            String::new()
        }
    );
    if volume.oriented {
        h += "space: left-posterior-superior\n";
        let axis = |a: usize| vector([0, 1, 2].map(|r| volume.direction[r][a] * volume.spacing[a]));
        h += &format!(
            "space directions: {} {} {}{}\n",
            axis(0),
            axis(1),
            axis(2),
            if four { " none" } else { "" }
        );
        h += &format!("space origin: {}\n", vector(volume.origin));
    } else {
        let [sx, sy, sz] = volume.spacing;
        h += &format!(
            "spacings: {sx} {sy} {sz}{}\n",
            if four { " nan" } else { "" }
        );
    }
    h += "endian: little\nencoding: raw\n";
    crate::output::write_header_and_samples(path, policy, h, &volume.data, detached, |raw| {
        if raw.is_empty() {
            "\n".to_string()
        } else {
            format!("data file: {raw}\n\n")
        }
    })
}
