//! NRRD: `.nrrd` with the header attached, `.nhdr` with a detached data file.
//!
//! The header is the magic line `NRRD000N`, then `field: value` lines (and
//! `key:=value` pairs, ignored) up to a blank line; `#` lines are comments.
//! Read: `type` (all of NRRD's spellings of u8 … f64), `dimension` 2..=4
//! (the three spatial axes first, a fourth axis read as time points),
//! `sizes`, `spacings` or `space directions` with `space` (RAS or LPS) and
//! `space origin`, `endian`, `encoding` raw or gzip, `data file` (relative to
//! the header's folder), `byte skip` and `line skip`. Other encodings
//! (ascii, bzip2, hex), data-file lists and `byte skip: -1` are refused by
//! name. Written by hand: there is no maintained NRRD crate, and the format
//! is a page of text.
//!
//! Write: `.nrrd` (attached, raw) or `.nhdr` + `.raw` beside it, little
//! endian, geometry as `space: left-posterior-superior` with `space
//! directions` and `space origin` when oriented, else `spacings`. Numbers are
//! written in Rust's shortest round-trip form, so they read back exactly.

use crate::error::FormatError;
use crate::samples::{numbers, read_block, sizes, to_little_endian, Compression};
use crate::scalar_volume::{
    check_spacing, flip_ras_lps, split_direction, Format, Limits, Rescale, ScalarVolume, VoxelType,
    IDENTITY_DIRECTION,
};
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
pub fn read(path: &Path, limits: &Limits) -> Result<ScalarVolume, FormatError> {
    let file = std::fs::File::open(path).map_err(|e| FormatError::read(path, e))?;
    let mut reader = BufReader::new(file.take(MAX_HEADER_BYTES));
    let mut line = String::new();
    let mut header_bytes = 0u64;
    let mut next_line = |reader: &mut BufReader<std::io::Take<std::fs::File>>,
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
    let bytes = limits.check(path, &sz, voxel_type)?;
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
    let (data_path, offset) = match get("data file").or(get("datafile")) {
        Some(name) => {
            if name.starts_with("LIST") || name.split_whitespace().count() > 1 {
                return Err(FormatError::unsupported(path, "data file lists"));
            }
            let detached = PathBuf::from(name);
            let detached = if detached.is_absolute() {
                detached
            } else {
                path.parent().unwrap_or(Path::new(".")).join(detached)
            };
            (detached, 0u64)
        }
        None => {
            if !ended {
                return Err(FormatError::header(
                    path,
                    "header",
                    "has no blank line before the data",
                ));
            }
            (path.to_path_buf(), header_bytes)
        }
    };
    crate::samples::check_data_file(path, "data file", &data_path)?;
    let skip_lines: u64 = get("line skip")
        .unwrap_or("0")
        .parse()
        .map_err(|_| FormatError::header(path, "line skip", "is not a whole number"))?;
    let byte_skip = get("byte skip").unwrap_or("0");
    if byte_skip == "-1" {
        return Err(FormatError::unsupported(path, "byte skip -1"));
    }
    let byte_skip: u64 = byte_skip
        .parse()
        .map_err(|_| FormatError::header(path, "byte skip", "is not a whole number"))?;
    let mut offset = offset;
    if skip_lines > 0 {
        let mut f = BufReader::new(
            std::fs::File::open(&data_path).map_err(|e| FormatError::read(&data_path, e))?,
        );
        let mut skipped = Vec::new();
        std::io::Read::by_ref(&mut f)
            .take(offset)
            .read_to_end(&mut skipped)
            .map_err(|e| FormatError::read(&data_path, e))?;
        for _ in 0..skip_lines {
            skipped.clear();
            let n = f
                .read_until(b'\n', &mut skipped)
                .map_err(|e| FormatError::read(&data_path, e))?;
            offset += n as u64;
        }
    }
    let mut data = if compression == Compression::None {
        read_block(&data_path, offset + byte_skip, bytes, compression)?
    } else {
        // byte skip applies after decompression for gzip.
        let all = read_block(&data_path, offset, bytes + byte_skip as usize, compression)?;
        all[byte_skip as usize..].to_vec()
    };
    to_little_endian(&mut data, voxel_type.bytes(), big_endian);
    Ok(ScalarVolume {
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
    })
}

fn dims_spatial(dimension: usize) -> usize {
    dimension.min(3)
}

fn vector(v: [f64; 3]) -> String {
    format!("({},{},{})", v[0], v[1], v[2])
}

/// Write `.nrrd` (attached) or `.nhdr` with a `.raw` beside it.
pub fn write(path: &Path, volume: &ScalarVolume) -> Result<(), FormatError> {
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
    crate::output::write_header_and_samples(path, h, &volume.data, detached, |raw| {
        if raw.is_empty() {
            "\n".to_string()
        } else {
            format!("data file: {raw}\n\n")
        }
    })
}
