//! MetaImage (ITK): `.mhd` with a separate data file, or `.mha` with the
//! data after the header (`ElementDataFile = LOCAL`).
//!
//! Read: `NDims` 2..=4, `DimSize`, `ElementType` (MET_UCHAR … MET_DOUBLE),
//! `ElementSpacing` (or `ElementSize`), byte order from
//! `BinaryDataByteOrderMSB` / `ElementByteOrderMSB`, `CompressedData`
//! (zlib), `HeaderSize` (−1: the data is the file's last bytes),
//! `TransformMatrix` (consecutive triples are the directions of the index
//! axes, LPS, as ITK writes them) and `Offset`/`Position`/`Origin`. One
//! channel only. Written by hand: a page of `Key = Value` text.
//!
//! Write: `.mhd` + `NAME.mhd.raw`, or `.mha`, little endian, uncompressed.

use crate::error::FormatError;
use crate::output::OutputPolicy;
use crate::samples::{check_whole, numbers, read_block, sizes, to_little_endian, Compression};
use crate::scalar_volume::{
    check_spacing, split_direction, Format, Limits, Placement, Rescale, ScalarVolume, VoxelType,
    IDENTITY_DIRECTION,
};
use crate::slab::{as_part, samples_to_read, SlabChoice};
use crate::source::Store;
use crate::text_header::TextFields;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};

const MAX_HEADER_BYTES: u64 = 1 << 20;

fn voxel_type_of(name: &str) -> Option<VoxelType> {
    Some(match name {
        "MET_UCHAR" => VoxelType::U8,
        "MET_CHAR" => VoxelType::I8,
        "MET_USHORT" => VoxelType::U16,
        "MET_SHORT" => VoxelType::I16,
        "MET_UINT" => VoxelType::U32,
        "MET_INT" => VoxelType::I32,
        "MET_FLOAT" => VoxelType::F32,
        "MET_DOUBLE" => VoxelType::F64,
        _ => return None,
    })
}

fn type_name(t: VoxelType) -> &'static str {
    match t {
        VoxelType::U8 => "MET_UCHAR",
        VoxelType::I8 => "MET_CHAR",
        VoxelType::U16 => "MET_USHORT",
        VoxelType::I16 => "MET_SHORT",
        VoxelType::U32 => "MET_UINT",
        VoxelType::I32 => "MET_INT",
        VoxelType::F32 => "MET_FLOAT",
        VoxelType::F64 => "MET_DOUBLE",
    }
}

/// Read a MetaImage file: the header's fields, then the layout and
/// geometry they state, checked, then the samples.
pub fn read(
    store: &Store<'_>,
    path: &Path,
    limits: &Limits,
    slab: Option<&SlabChoice>,
) -> Result<ScalarVolume, FormatError> {
    let source = store.open(path)?;
    let header = Header::parse(&source, path)?;
    let layout = Layout::of(&header, path)?;
    let (skip, bytes, whole, part) = samples_to_read(
        path,
        limits,
        slab,
        &layout.sizes,
        layout.voxel_type,
        layout.compression,
    )?;
    let placement = placement(&header, path, layout.sizes.len())?;

    let data_file = header.require(path, "ElementDataFile")?;
    let local = data_file == "LOCAL";
    let detached_source;
    let samples_file = if local {
        &source
    } else if data_file.starts_with("LIST") || data_file.contains('%') {
        return Err(FormatError::unsupported(
            path,
            format!("ElementDataFile '{data_file}' (one file or LOCAL)"),
        ));
    } else {
        let p = PathBuf::from(data_file);
        let p = if p.is_absolute() {
            p
        } else {
            path.parent().unwrap_or(Path::new(".")).join(p)
        };
        detached_source = crate::samples::open_data_file(store, path, "ElementDataFile", &p)?;
        &detached_source
    };
    let header_size: i64 = header
        .get("HeaderSize")
        .unwrap_or("0")
        .parse()
        .map_err(|_| FormatError::header(path, "HeaderSize", "is not a whole number"))?;
    let offset = if local {
        header.bytes
    } else if header_size == -1 {
        samples_file.offset_of_last(whole)?
    } else if header_size >= 0 {
        header_size as u64
    } else {
        return Err(FormatError::header(
            path,
            "HeaderSize",
            format!("is {header_size}; −1 or ≥ 0"),
        ));
    };
    if part.is_some() {
        check_whole(samples_file, offset, whole)?;
    }
    let mut data = read_block(samples_file, offset + skip, bytes, layout.compression)?;
    let sources = if local {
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
            spacing: layout.spacing,
            voxel_type: layout.voxel_type,
            data,
            rescale: Rescale::IDENTITY,
            direction: placement.direction,
            origin: placement.origin,
            oriented: placement.oriented,
            format: Format::MetaImage,
            sources,
            nifti: None,
            colour: None,
            part: None,
        },
        part,
    ))
}

/// The header's `Key = Value` lines, up to and including `ElementDataFile`.
struct Header {
    fields: TextFields,
    /// Bytes up to the end of the `ElementDataFile` line.
    bytes: u64,
}

impl Header {
    fn parse(source: &crate::source::Source, path: &Path) -> Result<Self, FormatError> {
        let mut reader = BufReader::new(source.reader_at(0)?.take(MAX_HEADER_BYTES));
        let mut fields: Vec<(String, String)> = Vec::new();
        let mut bytes = 0u64;
        let mut line = String::new();
        loop {
            line.clear();
            let n = reader
                .read_line(&mut line)
                .map_err(|e| FormatError::header(path, "header", e.to_string()))?;
            if n == 0 {
                break;
            }
            bytes += n as u64;
            let text = line.trim();
            if text.is_empty() {
                continue;
            }
            let (key, value) = text.split_once('=').ok_or_else(|| {
                FormatError::header(
                    path,
                    "header",
                    format!("line '{text}' is not 'Key = Value'"),
                )
            })?;
            let key = key.trim().to_string();
            let last = key == "ElementDataFile";
            fields.push((key, value.trim().to_string()));
            if last {
                break;
            }
        }
        if !fields
            .iter()
            .any(|(k, _)| k == "NDims" || k == "ObjectType")
        {
            return Err(FormatError::header(
                path,
                "NDims",
                "is missing: not a MetaImage header",
            ));
        }
        Ok(Header {
            fields: TextFields(fields),
            bytes,
        })
    }

    fn get(&self, key: &str) -> Option<&str> {
        self.fields.get(key)
    }

    fn require(&self, path: &Path, key: &'static str) -> Result<&str, FormatError> {
        self.fields.require(path, key)
    }

    fn truthy(&self, key: &str) -> bool {
        matches!(self.get(key), Some("True") | Some("true") | Some("1"))
    }
}

/// The sample layout the header states.
struct Layout {
    voxel_type: VoxelType,
    sizes: Vec<usize>,
    dims: [usize; 3],
    time_points: usize,
    spacing: [f64; 3],
    compression: Compression,
    big_endian: bool,
}

impl Layout {
    fn of(header: &Header, path: &Path) -> Result<Self, FormatError> {
        let ndims = header.fields.dimension(path, "NDims")?;
        let sz = sizes(header.require(path, "DimSize")?)
            .filter(|s| s.len() == ndims)
            .ok_or_else(|| {
                FormatError::header(path, "DimSize", format!("needs {ndims} whole numbers"))
            })?;
        let type_text = header.require(path, "ElementType")?;
        let voxel_type = voxel_type_of(type_text)
            .ok_or_else(|| FormatError::unsupported(path, format!("ElementType {type_text}")))?;
        if let Some(c) = header.get("ElementNumberOfChannels") {
            if c != "1" {
                return Err(FormatError::unsupported(
                    path,
                    format!("ElementNumberOfChannels {c} (one channel is read)"),
                ));
            }
        }
        let spacing = match header.get("ElementSpacing").or(header.get("ElementSize")) {
            Some(text) => {
                let v = numbers(text)
                    .filter(|v| v.len() >= ndims.min(3))
                    .ok_or_else(|| {
                        FormatError::header(
                            path,
                            "ElementSpacing",
                            format!("needs {ndims} numbers"),
                        )
                    })?;
                [v[0], v[1], if ndims > 2 { v[2] } else { 1.0 }]
            }
            None => [1.0; 3],
        };
        Ok(Layout {
            voxel_type,
            dims: [sz[0], sz[1], if ndims > 2 { sz[2] } else { 1 }],
            time_points: if ndims == 4 { sz[3] } else { 1 },
            sizes: sz,
            spacing: check_spacing(path, "ElementSpacing", spacing)?,
            compression: if header.truthy("CompressedData") {
                Compression::Zlib
            } else {
                Compression::None
            },
            big_endian: header.truthy("BinaryDataByteOrderMSB")
                || header.truthy("ElementByteOrderMSB"),
        })
    }
}

/// Direction, whether it was stated, and origin.
fn placement(header: &Header, path: &Path, ndims: usize) -> Result<Placement, FormatError> {
    let (mut direction, mut oriented) = (IDENTITY_DIRECTION, false);
    if let Some(text) = header.get("TransformMatrix") {
        let v = numbers(text)
            .filter(|v| v.len() == ndims * ndims)
            .ok_or_else(|| {
                FormatError::header(
                    path,
                    "TransformMatrix",
                    format!("needs {} numbers", ndims * ndims),
                )
            })?;
        if ndims >= 3 {
            let mut m = [[0.0; 3]; 3];
            for axis in 0..3 {
                for r in 0..3 {
                    m[r][axis] = v[axis * ndims + r];
                }
            }
            direction = split_direction(path, "TransformMatrix", m)?.0;
            oriented =
                direction != IDENTITY_DIRECTION || header.get("AnatomicalOrientation").is_some();
        }
    }
    let mut origin = [0.0; 3];
    let stated = header.get("Offset").or(header.get("Position"));
    if let Some(text) = stated.or(header.get("Origin")) {
        let v = numbers(text)
            .filter(|v| v.len() >= ndims.min(3))
            .ok_or_else(|| FormatError::header(path, "Offset", format!("needs {ndims} numbers")))?;
        origin = [v[0], v[1], if ndims > 2 { v[2] } else { 0.0 }];
    }
    Ok(Placement {
        direction,
        origin,
        oriented,
    })
}

/// Write `.mhd` + `.raw`, or `.mha`.
pub fn write(path: &Path, volume: &ScalarVolume, policy: &OutputPolicy) -> Result<(), FormatError> {
    let detached = crate::output::is_detached(path, ".mha", ".mhd", ".mhd or .mha")?;
    let volume = crate::window::bake_rescale(volume);
    let four = volume.time_points > 1;
    let nd = if four { 4 } else { 3 };
    let mut h = format!("ObjectType = Image\nNDims = {nd}\nBinaryData = True\nBinaryDataByteOrderMSB = False\nCompressedData = False\n");
    let d = &volume.direction;
    let mut m: Vec<String> = Vec::new();
    for axis in 0..nd {
        for r in 0..nd {
            let v = if axis < 3 && r < 3 {
                d[r][axis]
            } else if axis == r {
                1.0
            } else {
                0.0
            };
            m.push(format!("{v}"));
        }
    }
    h += &format!("TransformMatrix = {}\n", m.join(" "));
    let [ox, oy, oz] = volume.origin;
    h += &format!("Offset = {ox} {oy} {oz}{}\n", if four { " 0" } else { "" });
    if volume.oriented {
        h += &format!("AnatomicalOrientation = {}\n", volume.orientation_code());
    }
    let [sx, sy, sz] = volume.spacing;
    h += &format!(
        "ElementSpacing = {sx} {sy} {sz}{}\n",
        if four { " 1" } else { "" }
    );
    let [nx, ny, nz] = volume.dims;
    h += &format!(
        "DimSize = {nx} {ny} {nz}{}\n",
        if four {
            format!(" {}", volume.time_points)
        } else {
            String::new()
        }
    );
    h += &format!("ElementType = {}\n", type_name(volume.voxel_type));
    crate::output::write_header_and_samples(path, policy, h, &volume.data, detached, |raw| {
        format!(
            "ElementDataFile = {}\n",
            if raw.is_empty() { "LOCAL" } else { raw }
        )
    })
}
