//! Issue 13, the readers' half: every finding of the attack on the readers
//! as a regression test (items 6–11), and a structure-aware mutation run
//! that perturbs one field of a valid header at a time, so that fields like
//! `byte skip`, `line skip`, the deflated transfer syntax and element
//! lengths are actually reached (a random byte flip rarely produces them).

mod support;

use std::io::Write;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use support::*;
use volshade_formats::{
    open, open_bytes, save, FormatError, OutputPolicy, ReadOptions, ScalarVolume, SeriesChoice,
    VoxelType, Window,
};

fn read_mem(files: &[(&str, Vec<u8>)], name: &str) -> Result<ScalarVolume, FormatError> {
    let files: Vec<(PathBuf, Vec<u8>)> = files
        .iter()
        .map(|(n, b)| (PathBuf::from(n), b.clone()))
        .collect();
    open_bytes(&files, Path::new(name), &ReadOptions::default())
}

fn error_of(r: Result<ScalarVolume, FormatError>) -> String {
    match r {
        Ok(v) => panic!("read a {:?} volume where an error was expected", v.dims),
        Err(e) => e.to_string(),
    }
}

/// A small NRRD header (no blank line), samples 2×2×2 u8.
fn nrrd_header(extra: &str) -> String {
    format!("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nendian: little\n{extra}")
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

#[test]
fn issue13_6_nrrd_byte_skip_and_line_skip_are_checked_arithmetic() {
    let samples: Vec<u8> = (1..=8).collect();
    // gzip with a byte skip of u64::MAX used to panic on a slice range.
    let mut gz = nrrd_header("encoding: gzip\nbyte skip: 18446744073709551615\n\n").into_bytes();
    gz.extend(gzip(&samples));
    let e = error_of(read_mem(&[("g.nrrd", gz)], "g.nrrd"));
    assert!(e.contains("byte skip"), "{e}");
    // Raw: the offset addition wrapped and read one byte early, exit 0.
    let mut raw = nrrd_header("byte skip: 18446744073709551615\n\n").into_bytes();
    raw.extend(&samples);
    let e = error_of(read_mem(&[("r.nrrd", raw)], "r.nrrd"));
    assert!(e.contains("byte skip"), "{e}");
    // A huge line skip looped past the end of the file until killed.
    let header = nrrd_header("data file: d.raw\nline skip: 1000000000000\n\n");
    let e = error_of(read_mem(
        &[
            ("l.nhdr", header.into_bytes()),
            ("d.raw", b"one\ntwo\n".to_vec()),
        ],
        "l.nhdr",
    ));
    assert!(
        e.contains("line skip") && e.contains("ends after 2 lines"),
        "{e}"
    );
    // What the fields are for still works: two lines and three bytes skipped.
    let header = nrrd_header("data file: d.raw\nline skip: 2\nbyte skip: 3\n\n");
    let mut data = b"one\ntwo\nxyz".to_vec();
    data.extend(&samples);
    let v = read_mem(
        &[("l.nhdr", header.into_bytes()), ("d.raw", data)],
        "l.nhdr",
    )
    .unwrap();
    assert_eq!(v.data, samples);
    // byte skip -1: the samples are the file's last bytes.
    let header = nrrd_header("data file: d.raw\nbyte skip: -1\n\n");
    let mut data = b"leading junk".to_vec();
    data.extend(&samples);
    let v = read_mem(
        &[("e.nhdr", header.into_bytes()), ("d.raw", data)],
        "e.nhdr",
    )
    .unwrap();
    assert_eq!(v.data, samples);
}

#[test]
fn issue13_7_dicom_reads_only_what_the_image_needs() {
    let dir = scratch("issue13-dicom");
    let slice = DicomSlice {
        position: Some([0.0, 0.0, 1.0]),
        ..DicomSlice::default()
    };
    let valid = dicom_bytes(&slice);
    let reference = open(&write(&dir, "a.dcm", &valid), &ReadOptions::default()).unwrap();
    // A valid slice padded to 2 GB (sparse: no disk is used) reads the same
    // and quickly; it used to be read whole.
    let padded = write(&dir, "padded.dcm", &valid);
    std::fs::OpenOptions::new()
        .write(true)
        .open(&padded)
        .unwrap()
        .set_len(2 << 30)
        .unwrap();
    let v = open(&padded, &ReadOptions::default()).unwrap();
    assert_eq!(v.data, reference.data);
    // Metadata beyond the bound before the pixel data is refused, deflated
    // (a small file inflating to 80 MB) or not.
    let bomb = dicom_bytes(&DicomSlice {
        transfer_syntax: DEFLATED,
        private_padding: 80 << 20,
        ..DicomSlice::default()
    });
    assert!(bomb.len() < 1 << 20, "{} bytes", bomb.len());
    let e = error_of(read_mem(&[("bomb.dcm", bomb)], "bomb.dcm"));
    assert!(e.contains("first 67108864 bytes"), "{e}");
    // A deflated slice within the bound reads like the plain one.
    let deflated = dicom_bytes(&DicomSlice {
        transfer_syntax: DEFLATED,
        private_padding: 3 << 20,
        position: Some([0.0, 0.0, 1.0]),
        ..DicomSlice::default()
    });
    assert_eq!(
        read_mem(&[("d.dcm", deflated)], "d.dcm").unwrap().data,
        reference.data
    );
    // Pixel data declaring more than the file holds.
    let mut short = valid.clone();
    short.truncate(short.len() - 4);
    let e = error_of(read_mem(&[("s.dcm", short)], "s.dcm"));
    assert!(e.contains("truncated"), "{e}");
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Run `f` on a thread; fail if it does not return within `seconds`.
fn within<T: Send + 'static>(
    seconds: u64,
    what: &str,
    f: impl FnOnce() -> T + Send + 'static,
) -> T {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(std::time::Duration::from_secs(seconds))
        .unwrap_or_else(|_| panic!("{what} did not return within {seconds} s"))
}

#[test]
fn issue13_7_devices_fifos_and_links_to_them_are_refused_without_reading() {
    let dir = scratch("issue13-special");
    let zero = dir.join("z.dcm");
    std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
    let fifo = dir.join("f.nii");
    let made = std::process::Command::new("mkfifo").arg(&fifo).status();
    let mut cases = vec![(zero.clone(), "a device")];
    match made {
        Ok(s) if s.success() => cases.push((fifo.clone(), "a FIFO")),
        _ => eprintln!("skipped the FIFO case: mkfifo is not available"),
    }
    // Reached through a detached header's data file as well.
    let header = dir.join("h.nhdr");
    std::fs::write(&header, nrrd_header("data file: z.dcm\n\n")).unwrap();
    cases.push((header, "a device"));
    for (path, kind) in cases {
        let shown = path.display().to_string();
        let e = within(20, &shown, move || {
            open(&path, &ReadOptions::default())
                .map(|v| v.dims)
                .unwrap_err()
                .to_string()
        });
        assert!(
            e.contains(kind) && e.contains("regular files"),
            "{shown}: {e}"
        );
    }
}

#[test]
fn issue13_8_gzip_is_read_as_the_format_says() {
    let v = unoriented(sample_volume(VoxelType::I16, [6, 5, 4], 1, 8));
    let dir = scratch("issue13-gzip");
    let path = dir.join("v.nii.gz");
    save(&path, &v, &OutputPolicy::default()).unwrap();
    let whole = std::fs::read(&path).unwrap();
    let mut plain = Vec::new();
    std::io::Read::read_to_end(&mut flate2::read::GzDecoder::new(&whole[..]), &mut plain).unwrap();
    // Two members, split in the middle of the samples: valid gzip.
    let mut two = gzip(&plain[..400]);
    two.extend(gzip(&plain[400..]));
    let back = read_mem(&[("two.nii.gz", two.clone())], "two.nii.gz").unwrap();
    assert_eq!(back.data, v.data);
    // A wrong CRC (the trailer's first byte) is an error, not exit 0.
    let mut bad_crc = whole.clone();
    let n = bad_crc.len();
    bad_crc[n - 8] ^= 0x55;
    let e = error_of(read_mem(&[("crc.nii.gz", bad_crc)], "crc.nii.gz"));
    assert!(e.contains("compressed data"), "{e}");
    // So is a wrong length in the trailer.
    let mut bad_len = whole.clone();
    bad_len[n - 1] ^= 0x01;
    assert!(read_mem(&[("len.nii.gz", bad_len)], "len.nii.gz").is_err());
    // A stream that goes on for more than a megabyte past the samples.
    let mut long = plain.clone();
    long.extend(vec![0u8; 2 << 20]);
    let e = error_of(read_mem(&[("long.nii.gz", gzip(&long))], "long.nii.gz"));
    assert!(e.contains("more than"), "{e}");
    // The same for NRRD's gzip encoding: two members read, a bad CRC refused.
    let samples: Vec<u8> = (1..=8).collect();
    let mut nrrd = nrrd_header("encoding: gzip\n\n").into_bytes();
    nrrd.extend(gzip(&samples[..3]));
    nrrd.extend(gzip(&samples[3..]));
    assert_eq!(
        read_mem(&[("m.nrrd", nrrd.clone())], "m.nrrd")
            .unwrap()
            .data,
        samples
    );
    let n = nrrd.len();
    nrrd[n - 6] ^= 0xFF;
    assert!(read_mem(&[("m.nrrd", nrrd)], "m.nrrd").is_err());
}

fn series_slice(uid: &'static str, z: f64, value: i16) -> Vec<u8> {
    dicom_bytes(&DicomSlice {
        position: Some([0.0, 0.0, z]),
        series_uid: uid,
        pixels: (0..12).map(|i| value * 100 + i).collect(),
        ..DicomSlice::default()
    })
}

#[test]
fn issue13_9_a_directory_gives_one_series_and_regular_gaps() {
    let files = vec![
        ("d/a1.dcm", series_slice("1.2.3.10", 0.0, 1)),
        ("d/a2.dcm", series_slice("1.2.3.10", 2.0, 2)),
        ("d/b1.dcm", series_slice("1.2.3.20", 0.0, 5)),
        ("d/b2.dcm", series_slice("1.2.3.20", 3.0, 6)),
        ("d/b3.dcm", series_slice("1.2.3.20", 6.0, 7)),
    ];
    // Two series were silently merged into one volume.
    let e = error_of(read_mem(&files, "d"));
    assert!(
        e.contains("2 series")
            && e.contains("1.2.3.10")
            && e.contains("1.2.3.20")
            && e.contains("--series"),
        "{e}"
    );
    assert!(e.contains("4×3×2") && e.contains("4×3×3"), "{e}");
    let owned: Vec<(PathBuf, Vec<u8>)> = files
        .iter()
        .map(|(n, b)| (PathBuf::from(n), b.clone()))
        .collect();
    let pick = |choice: SeriesChoice| {
        let options = ReadOptions {
            series: Some(choice),
            ..ReadOptions::default()
        };
        open_bytes(&owned, Path::new("d"), &options)
    };
    let first = pick(SeriesChoice::Number(1)).unwrap();
    assert_eq!((first.dims, first.spacing[2]), ([4, 3, 2], 2.0));
    let second = pick(SeriesChoice::Uid("1.2.3.20".into())).unwrap();
    assert_eq!((second.dims, second.spacing[2]), ([4, 3, 3], 3.0));
    assert_eq!(second.sources.len(), 3);
    assert!(pick(SeriesChoice::Number(3)).is_err());
    assert!(pick(SeriesChoice::Uid("9.9".into())).is_err());
    // Irregular gaps (a missing slice) were given the median spacing.
    let gappy = vec![
        ("g/1.dcm", series_slice("1.2.3", 0.0, 1)),
        ("g/2.dcm", series_slice("1.2.3", 2.0, 2)),
        ("g/3.dcm", series_slice("1.2.3", 4.0, 3)),
        ("g/4.dcm", series_slice("1.2.3", 8.0, 4)),
    ];
    let e = error_of(read_mem(&gappy, "g"));
    assert!(
        e.contains("4.0000 mm") && e.contains("not evenly spaced") && e.contains("g/4.dcm"),
        "{e}"
    );
    // Positions rounded to 0.1 mm (as the real GE series stores them) are regular.
    let jitter = vec![
        ("j/1.dcm", series_slice("1.2.3", 0.0, 1)),
        ("j/2.dcm", series_slice("1.2.3", 6.9, 2)),
        ("j/3.dcm", series_slice("1.2.3", 14.0, 3)),
    ];
    assert_eq!(read_mem(&jitter, "j").unwrap().dims, [4, 3, 3]);
}

#[test]
fn issue13_10_geometry_that_cannot_be_written_back_is_refused_on_read() {
    let zero = dicom_bytes(&DicomSlice {
        orientation: [0.0; 6],
        ..DicomSlice::default()
    });
    let e = error_of(read_mem(&[("o.dcm", zero)], "o.dcm"));
    assert!(
        e.contains("ImageOrientationPatient") && e.contains("zero direction"),
        "{e}"
    );
    let parallel = dicom_bytes(&DicomSlice {
        orientation: [1.0, 0.0, 0.0, 1.0, 0.0, 0.0],
        ..DicomSlice::default()
    });
    let e = error_of(read_mem(&[("p.dcm", parallel)], "p.dcm"));
    assert!(e.contains("parallel"), "{e}");
    let samples: Vec<u8> = (1..=8).collect();
    for (spacings, needle) in [
        ("1e-200 1 1", "1e-200"),
        ("1 1e300 1", "1e300"),
        ("1 1 inf", "inf"),
    ] {
        let mut b = nrrd_header(&format!("spacings: {spacings}\n\n")).into_bytes();
        b.extend(&samples);
        let e = error_of(read_mem(&[("s.nrrd", b)], "s.nrrd"));
        assert!(
            e.contains("spacing") && e.contains(needle) && e.contains("valid range"),
            "{e}"
        );
    }
    let mut b =
        nrrd_header("space: RAS\nspace directions: (1,0,0) (1,0,0) (0,0,1)\n\n").into_bytes();
    b.extend(&samples);
    let e = error_of(read_mem(&[("d.nrrd", b)], "d.nrrd"));
    assert!(e.contains("degenerate"), "{e}");
    for window in ["-1e308:1e308", "0:1e-320", "nan:1"] {
        assert!(Window::parse(window).is_err(), "{window}");
    }
    assert!(Window::parse("-1e300:1e300").is_ok());
}

#[test]
fn issue13_11_a_data_file_name_may_hold_spaces() {
    let samples: Vec<u8> = (1..=8).collect();
    let header = nrrd_header("data file: my data.raw\n\n");
    let v = read_mem(
        &[
            ("h.nhdr", header.into_bytes()),
            ("my data.raw", samples.clone()),
        ],
        "h.nhdr",
    )
    .unwrap();
    assert_eq!(v.data, samples);
    assert_eq!(
        v.sources,
        vec![PathBuf::from("h.nhdr"), PathBuf::from("my data.raw")]
    );
    // The multi-file forms are still named and refused.
    for list in ["LIST", "slice%03d.raw 0 9 1", "slice%03d.raw 0 9 1 2"] {
        let header = nrrd_header(&format!("data file: {list}\n\n"));
        let e = error_of(read_mem(&[("h.nhdr", header.into_bytes())], "h.nhdr"));
        assert!(e.contains("data file lists"), "{list}: {e}");
    }
}

/// Values that break naive header arithmetic.
const HOSTILE_NUMBERS: [&str; 14] = [
    "0",
    "-1",
    "1",
    "-2",
    "255",
    "65536",
    "4294967296",
    "9223372036854775807",
    "18446744073709551615",
    "18446744073709551616",
    "1e308",
    "nan",
    "",
    "a b",
];

/// One field of a text header perturbed at a time: every reader must return
/// (an error or a volume), never panic, and the perturbations of each field
/// must reach it (some error names it).
#[test]
fn text_headers_with_one_field_perturbed() {
    let samples: Vec<u8> = (0..120).collect();
    let nrrd_fields = [
        ("type", "uint8"),
        ("dimension", "3"),
        ("sizes", "6 5 4"),
        ("endian", "little"),
        ("encoding", "raw"),
        ("spacings", "1 1 1"),
        ("byte skip", "0"),
        ("line skip", "0"),
        ("data file", "d.raw"),
    ];
    let mha_fields = [
        ("NDims", "3"),
        ("DimSize", "6 5 4"),
        ("ElementType", "MET_UCHAR"),
        ("ElementSpacing", "1 1 1"),
        ("HeaderSize", "0"),
        ("CompressedData", "False"),
        ("TransformMatrix", "1 0 0 0 1 0 0 0 1"),
        ("ElementDataFile", "d.raw"),
    ];
    let gz_samples = {
        let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
        e.write_all(&samples).unwrap();
        e.finish().unwrap()
    };
    let mut reached = Vec::new();
    let mut outcomes = [0usize; 2];
    for (format, fields, separator) in [
        ("nhdr", &nrrd_fields[..], ": "),
        ("mhd", &mha_fields[..], " = "),
    ] {
        for (k, (field, _)) in fields.iter().enumerate() {
            let mut named = false;
            for value in
                HOSTILE_NUMBERS
                    .iter()
                    .copied()
                    .chain(["gzip", "True", "/dev/zero", "d.raw"])
            {
                let mut text = if format == "nhdr" {
                    "NRRD0004\n".to_string()
                } else {
                    String::new()
                };
                for (j, (f, v)) in fields.iter().enumerate() {
                    let v = if j == k { value } else { v };
                    text += &format!("{f}{separator}{v}\n");
                }
                if format == "nhdr" {
                    text += "\n";
                }
                let data = if value == "True" || value == "gzip" {
                    gz_samples.clone()
                } else {
                    samples.clone()
                };
                let name = format!("h.{format}");
                let files = [(name.as_str(), text.into_bytes()), ("d.raw", data)];
                let result = catch_unwind(AssertUnwindSafe(|| read_mem(&files, &name)))
                    .unwrap_or_else(|_| panic!("{format} {field}: {value:?} panicked"));
                match result {
                    Ok(_) => outcomes[1] += 1,
                    Err(e) => {
                        outcomes[0] += 1;
                        named |= e.to_string().contains(field);
                    }
                }
            }
            if named {
                reached.push(format!("{format}:{field}"));
            }
        }
    }
    eprintln!(
        "perturbed text headers: {outcomes:?} (errors, volumes); fields reached: {reached:?}"
    );
    for must in [
        "nhdr:byte skip",
        "nhdr:line skip",
        "nhdr:sizes",
        "nhdr:data file",
        "mhd:HeaderSize",
        "mhd:DimSize",
        "mhd:ElementDataFile",
    ] {
        assert!(
            reached.iter().any(|r| r == must),
            "{must} was never reached: {reached:?}"
        );
    }
}

/// NIfTI's fixed fields and DICOM's elements perturbed one at a time, the
/// DICOM ones in both the plain and the deflated transfer syntax.
#[test]
fn binary_headers_with_one_field_perturbed() {
    let dir = scratch("issue13-binary");
    let v = unoriented(sample_volume(VoxelType::I16, [6, 5, 4], 1, 9));
    let nii = {
        let p = dir.join("v.nii");
        save(&p, &v, &OutputPolicy::default()).unwrap();
        std::fs::read(&p).unwrap()
    };
    // (offset, width in bytes) of dim[0..4], datatype, bitpix, pixdim[1..4],
    // vox_offset, scl_slope, qform/sform codes, srow_x[0].
    let fields: [(usize, usize); 14] = [
        (40, 2),
        (42, 2),
        (44, 2),
        (46, 2),
        (48, 2),
        (70, 2),
        (72, 2),
        (80, 4),
        (84, 4),
        (108, 4),
        (112, 4),
        (252, 2),
        (254, 2),
        (280, 4),
    ];
    let values: [u32; 9] = [
        0,
        1,
        0xFFFF,
        0x7FFF,
        0x8000,
        0xFFFF_FFFF,
        0x7F80_0000,
        0x7FC0_0000,
        0x4F80_0000,
    ];
    let mut outcomes = [0usize; 2];
    for (at, width) in fields {
        for value in values {
            let mut b = nii.clone();
            b[at..at + width].copy_from_slice(&value.to_le_bytes()[..width]);
            for (name, bytes) in [("p.nii", b.clone()), ("p.nii.gz", gzip(&b))] {
                let r = catch_unwind(AssertUnwindSafe(|| read_mem(&[(name, bytes)], name)))
                    .unwrap_or_else(|_| panic!("{name} field at {at} = {value:#x} panicked"));
                outcomes[r.is_ok() as usize] += 1;
            }
        }
    }
    // DICOM: each element's 16- or 32-bit length replaced.
    for syntax in ["1.2.840.10008.1.2.1", DEFLATED] {
        let plain = dicom_bytes(&DicomSlice::default());
        // Walk the data set's explicit-VR elements after the meta group.
        let meta_length = u32::from_le_bytes(plain[140..144].try_into().unwrap()) as usize;
        let mut at = 144 + meta_length;
        let mut elements = Vec::new();
        while at + 8 <= plain.len() {
            let vr = &plain[at + 4..at + 6];
            let long = matches!(vr, b"OB" | b"OW" | b"SQ" | b"UN" | b"UT");
            let (len_at, width, header) = if long {
                (at + 8, 4, 12)
            } else {
                (at + 6, 2, 8)
            };
            let len = if long {
                u32::from_le_bytes(plain[len_at..len_at + 4].try_into().unwrap()) as usize
            } else {
                u16::from_le_bytes(plain[len_at..len_at + 2].try_into().unwrap()) as usize
            };
            elements.push((len_at, width));
            at += header + len;
        }
        assert!(elements.len() > 15, "{} elements", elements.len());
        for &(len_at, width) in &elements {
            for value in [0u32, 1, 3, 0xFFFF, 0xFFFF_FFFE, 0xFFFF_FFFF, 1 << 30] {
                let mut b = plain.clone();
                b[len_at..len_at + width].copy_from_slice(&value.to_le_bytes()[..width]);
                if syntax == DEFLATED {
                    // The same data set deflated, behind a meta group that says so.
                    let start = 144 + meta_length;
                    let mut e =
                        flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::fast());
                    e.write_all(&b[start..]).unwrap();
                    let mut deflated = b[..start].to_vec();
                    deflated.extend(e.finish().unwrap());
                    b = rebuild_with_syntax(&deflated, start, DEFLATED);
                }
                let r = catch_unwind(AssertUnwindSafe(|| read_mem(&[("e.dcm", b)], "e.dcm")))
                    .unwrap_or_else(|_| {
                        panic!("{syntax}: length at {len_at} = {value:#x} panicked")
                    });
                outcomes[r.is_ok() as usize] += 1;
            }
        }
    }
    eprintln!("perturbed binary headers: {outcomes:?} (errors, volumes)");
    assert!(outcomes[0] > 200 && outcomes[1] > 20, "{outcomes:?}");
}

/// A DICOM file whose data set (from `start`) is kept, with a new meta
/// group naming `syntax`.
fn rebuild_with_syntax(b: &[u8], start: usize, syntax: &'static str) -> Vec<u8> {
    let template = dicom_bytes(&DicomSlice {
        transfer_syntax: syntax,
        ..DicomSlice::default()
    });
    let meta_length = u32::from_le_bytes(template[140..144].try_into().unwrap()) as usize;
    let mut out = template[..144 + meta_length].to_vec();
    out.extend_from_slice(&b[start..]);
    out
}
