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
use crate::text_header::TextFields;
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

/// Read a NRRD file (attached or detached header): the header's fields,
/// then the layout and geometry they state, checked, then the samples.
pub fn read(
    store: &Store<'_>,
    path: &Path,
    limits: &Limits,
    slab: Option<&SlabChoice>,
) -> Result<ScalarVolume, FormatError> {
    let source = store.open(path)?;
    let header = Header::parse(&source, path)?;
    let layout = Layout::of(&header, path)?;
    let geometry = Geometry::of(&header, path, layout.dimension)?;
    let (part_skip, bytes, whole, part) = samples_to_read(
        path,
        limits,
        slab,
        &layout.sizes,
        layout.voxel_type,
        layout.compression,
    )?;
    let data_source;
    let (samples_file, offset) = match header.data_file(path)? {
        Some(detached) => {
            data_source = crate::samples::open_data_file(store, path, "data file", &detached)?;
            (&data_source, 0u64)
        }
        None => (&source, header.bytes),
    };
    let start = header.samples_start(samples_file, path, offset, &layout)?;
    let mut data = match start {
        SamplesStart::Raw(start) => {
            if part.is_some() {
                check_whole(samples_file, start, whole)?;
            }
            read_block(samples_file, start + part_skip, bytes, layout.compression)?
        }
        SamplesStart::LastBytes => {
            let start = samples_file.offset_of_last(whole)?.max(offset);
            if part.is_some() {
                check_whole(samples_file, start, whole)?;
            }
            read_block(samples_file, start + part_skip, bytes, layout.compression)?
        }
        SamplesStart::Decompressed { offset, skip } => {
            // Byte skip counts decompressed bytes; inflating them is bounded
            // by the limit on sample bytes.
            if skip > limits.max_bytes {
                return Err(FormatError::header(
                    path,
                    "byte skip",
                    format!("is {skip}; at most {} with gzip encoding", limits.max_bytes),
                ));
            }
            crate::samples::read_decompressed_block(
                samples_file,
                offset,
                skip,
                bytes,
                layout.compression,
            )?
        }
    };
    let sources = if samples_file.path() == path {
        vec![path.to_path_buf()]
    } else {
        vec![path.to_path_buf(), samples_file.path().to_path_buf()]
    };
    to_little_endian(&mut data, layout.voxel_type.bytes(), layout.big_endian);
    Ok(as_part(
        ScalarVolume {
            notes: Vec::new(),
            dims: layout.dims,
            time_points: layout.time_points,
            spacing: geometry.spacing,
            voxel_type: layout.voxel_type,
            data,
            rescale: Rescale::IDENTITY,
            direction: geometry.direction,
            origin: geometry.origin,
            oriented: geometry.oriented,
            format: Format::Nrrd,
            sources,
            nifti: None,
            colour: None,
            part: None,
        },
        part,
    ))
}

/// The header's `field: value` lines, as read up to the blank line.
struct Header {
    /// Lower-case field names with their trimmed values, in file order.
    fields: TextFields,
    /// Bytes up to and including the blank line (or the header's end).
    bytes: u64,
    /// Whether the blank line that ends an attached header was seen.
    ended: bool,
}

impl Header {
    fn parse(source: &crate::source::Source, path: &Path) -> Result<Self, FormatError> {
        let mut reader = BufReader::new(source.reader_at(0)?.take(MAX_HEADER_BYTES));
        let mut line = String::new();
        let mut bytes = 0u64;
        let mut next_line = |reader: &mut BufReader<std::io::Take<SourceReader<'_>>>,
                             line: &mut String|
         -> Result<bool, FormatError> {
            line.clear();
            let n = reader
                .read_line(line)
                .map_err(|e| FormatError::header(path, "header", e.to_string()))?;
            bytes += n as u64;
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
        Ok(Header {
            fields: TextFields(fields),
            bytes,
            ended,
        })
    }

    fn get(&self, key: &str) -> Option<&str> {
        self.fields.get(key)
    }

    fn require(&self, path: &Path, key: &'static str) -> Result<&str, FormatError> {
        self.fields.require(path, key)
    }

    /// The detached data file, relative to the header's folder; `None` when
    /// the samples follow the header (which must then end in a blank line).
    fn data_file(&self, path: &Path) -> Result<Option<PathBuf>, FormatError> {
        let Some(name) = self.get("data file").or(self.get("datafile")) else {
            if !self.ended {
                return Err(FormatError::header(
                    path,
                    "header",
                    "has no blank line before the data",
                ));
            }
            return Ok(None);
        };
        if is_file_list(name) {
            return Err(FormatError::unsupported(
                path,
                format!("data file lists ('{name}'); one data file is read"),
            ));
        }
        let detached = PathBuf::from(name);
        Ok(Some(if detached.is_absolute() {
            detached
        } else {
            path.parent().unwrap_or(Path::new(".")).join(detached)
        }))
    }

    /// Where the samples start in `samples_file`, after `line skip` and
    /// `byte skip`, every offset checked.
    fn samples_start(
        &self,
        samples_file: &crate::source::Source,
        path: &Path,
        offset: u64,
        layout: &Layout,
    ) -> Result<SamplesStart, FormatError> {
        let skip_lines: u64 = self
            .get("line skip")
            .unwrap_or("0")
            .parse()
            .map_err(|_| FormatError::header(path, "line skip", "is not a whole number ≥ 0"))?;
        let raw = layout.compression == Compression::None;
        let byte_skip = match self.get("byte skip").unwrap_or("0") {
            "-1" if raw => None,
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
        Ok(match byte_skip {
            None => SamplesStart::LastBytes,
            Some(skip) if raw => SamplesStart::Raw(offset.checked_add(skip).ok_or_else(|| {
                FormatError::header(path, "byte skip", format!("{skip} is past any file's end"))
            })?),
            Some(skip) => SamplesStart::Decompressed { offset, skip },
        })
    }
}

/// Where a NRRD's samples begin.
enum SamplesStart {
    /// Raw samples at this byte.
    Raw(u64),
    /// Raw samples that are the file's last bytes (`byte skip: -1`).
    LastBytes,
    /// Compressed samples from `offset`, after `skip` decompressed bytes.
    Decompressed { offset: u64, skip: u64 },
}

/// The sample layout the header states: type, sizes, encoding, byte order.
struct Layout {
    voxel_type: VoxelType,
    dimension: usize,
    sizes: Vec<usize>,
    dims: [usize; 3],
    time_points: usize,
    compression: Compression,
    big_endian: bool,
}

impl Layout {
    fn of(header: &Header, path: &Path) -> Result<Self, FormatError> {
        let type_text = header.require(path, "type")?;
        let voxel_type = voxel_type_of(type_text)
            .ok_or_else(|| FormatError::unsupported(path, format!("type '{type_text}'")))?;
        let dimension = header.fields.dimension(path, "dimension")?;
        let sz = sizes(header.require(path, "sizes")?)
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
        let compression = match header.get("encoding").unwrap_or("raw") {
            "raw" => Compression::None,
            "gzip" | "gz" => Compression::Gzip,
            other => {
                return Err(FormatError::unsupported(
                    path,
                    format!("encoding '{other}' (raw and gzip are read)"),
                ))
            }
        };
        let big_endian = match header.get("endian") {
            Some("big") => true,
            Some("little") => false,
            None if voxel_type.bytes() > 1 => {
                return Err(FormatError::header(
                    path,
                    "endian",
                    "is missing for a multi-byte type",
                ))
            }
            None => false,
            Some(other) => {
                return Err(FormatError::header(
                    path,
                    "endian",
                    format!("is '{other}'; little or big"),
                ))
            }
        };
        Ok(Layout {
            voxel_type,
            dimension,
            sizes: sz,
            dims,
            time_points,
            compression,
            big_endian,
        })
    }
}

/// Where the samples are in space: spacing, and direction and origin when
/// the header states them.
struct Geometry {
    spacing: [f64; 3],
    direction: [[f64; 3]; 3],
    origin: [f64; 3],
    oriented: bool,
}

impl Geometry {
    fn of(header: &Header, path: &Path, dimension: usize) -> Result<Self, FormatError> {
        let mut geometry = Geometry {
            spacing: [1.0; 3],
            direction: IDENTITY_DIRECTION,
            origin: [0.0; 3],
            oriented: false,
        };
        if let Some(text) = header.get("space directions") {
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
            geometry.direction = unit;
            geometry.oriented = true;
            geometry.spacing = lengths;
            if let Some(o) = header.get("space origin") {
                let v = vectors(o)
                    .and_then(|v| v.into_iter().next().flatten())
                    .filter(|v| v.len() == 3);
                let v =
                    v.ok_or_else(|| FormatError::header(path, "space origin", "is not (x,y,z)"))?;
                geometry.origin = [v[0], v[1], v[2]];
            }
            match header.get("space").unwrap_or("left-posterior-superior") {
                "left-posterior-superior" | "LPS" => {}
                "right-anterior-superior" | "RAS" => {
                    flip_ras_lps(&mut geometry.direction, &mut geometry.origin)
                }
                other => {
                    return Err(FormatError::unsupported(
                        path,
                        format!("space '{other}' (RAS and LPS are read)"),
                    ))
                }
            }
        } else if let Some(text) = header.get("spacings") {
            let v = numbers(&text.replace("nan", "1").replace("NaN", "1"))
                .filter(|v| v.len() == dimension)
                .ok_or_else(|| {
                    FormatError::header(path, "spacings", format!("needs {dimension} numbers"))
                })?;
            geometry.spacing = [v[0], v[1], if dimension > 2 { v[2] } else { 1.0 }];
        }
        geometry.spacing = check_spacing(path, "spacings", geometry.spacing)?;
        Ok(geometry)
    }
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
