//! Issue 13: no input can exhaust memory. Each reader is given a file of a
//! few MB that declares, or inflates to, far more than the limit; each is
//! refused (or, for a valid slice padded to gigabytes, read) by a child
//! `volshade info` whose peak resident set stays under 256 MB.
//!
//! One test in a binary of its own: the peak is read with
//! `getrusage(RUSAGE_CHILDREN)`, the largest of all the children this
//! process has waited for, so no other test's children may share it. The
//! kernel counts in each child the spawning process's own peak as well (the
//! child shares its memory until `exec`), so this process keeps its own
//! small and the figure is an upper bound.

use std::io::Write;
use std::path::PathBuf;
use std::process::Command;

const PEAK_LIMIT_KIB: i64 = 256 << 10;

fn peak_rss_of_children_kib() -> i64 {
    // SAFETY: getrusage writes one rusage struct, which is plain data and
    // zeroed beforehand; RUSAGE_CHILDREN is a valid `who`.
    unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        assert_eq!(libc::getrusage(libc::RUSAGE_CHILDREN, &mut usage), 0);
        usage.ru_maxrss
    }
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

fn zlib_zeros(n: usize) -> Vec<u8> {
    let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
    let chunk = vec![0u8; 1 << 20];
    for _ in 0..n >> 20 {
        e.write_all(&chunk).unwrap();
    }
    e.finish().unwrap()
}

fn deflate_zeros_after(prefix: &[u8], zeros: usize, suffix: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(prefix).unwrap();
    let chunk = vec![0u8; 1 << 20];
    for _ in 0..zeros >> 20 {
        e.write_all(&chunk).unwrap();
    }
    e.write_all(suffix).unwrap();
    e.finish().unwrap()
}

/// A NIfTI-1 header for `dims` of u8.
fn nifti_header(dims: [i16; 3]) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    let put = |h: &mut Vec<u8>, at: usize, v: i16| h[at..at + 2].copy_from_slice(&v.to_le_bytes());
    put(&mut h, 40, 3);
    for (k, d) in dims.iter().enumerate() {
        put(&mut h, 42 + 2 * k, *d);
    }
    for k in 3..7 {
        put(&mut h, 42 + 2 * k, 1);
    }
    put(&mut h, 70, 2);
    put(&mut h, 72, 8);
    for k in 1..4 {
        h[76 + 4 * k..80 + 4 * k].copy_from_slice(&1f32.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[344..348].copy_from_slice(b"n+1\0");
    h
}

/// An explicit-VR little-endian DICOM slice; `private` zero bytes in a
/// private element before the pixel data; `deflated` the data set.
fn dicom(rows: u16, columns: u16, private: usize, deflated: bool) -> Vec<u8> {
    fn element(out: &mut Vec<u8>, tag: (u16, u16), vr: &[u8; 2], value: &[u8]) {
        out.extend_from_slice(&tag.0.to_le_bytes());
        out.extend_from_slice(&tag.1.to_le_bytes());
        out.extend_from_slice(vr);
        if matches!(vr, b"OB" | b"OW") {
            out.extend_from_slice(&[0, 0]);
            out.extend_from_slice(&(value.len() as u32).to_le_bytes());
        } else {
            out.extend_from_slice(&(value.len() as u16).to_le_bytes());
        }
        out.extend_from_slice(value);
    }
    let syntax: &[u8] = if deflated {
        b"1.2.840.10008.1.2.1.99\0\0"
    } else {
        b"1.2.840.10008.1.2.1\0"
    };
    let mut meta = Vec::new();
    element(&mut meta, (0x0002, 0x0010), b"UI", syntax);
    let mut out = vec![0u8; 128];
    out.extend_from_slice(b"DICM");
    element(
        &mut out,
        (0x0002, 0x0000),
        b"UL",
        &(meta.len() as u32).to_le_bytes(),
    );
    out.extend_from_slice(&meta);
    let mut ds = Vec::new();
    element(&mut ds, (0x0028, 0x0002), b"US", &1u16.to_le_bytes());
    element(&mut ds, (0x0028, 0x0010), b"US", &rows.to_le_bytes());
    element(&mut ds, (0x0028, 0x0011), b"US", &columns.to_le_bytes());
    element(&mut ds, (0x0028, 0x0100), b"US", &8u16.to_le_bytes());
    let n = rows as usize * columns as usize;
    let mut tail = Vec::new();
    if n <= 1 << 20 {
        element(&mut tail, (0x7FE0, 0x0010), b"OB", &vec![9u8; n]);
    } else {
        // Declared, not written: the file is cut short anyway.
        tail.extend_from_slice(&[0xE0, 0x7F, 0x10, 0x00, b'O', b'B', 0, 0]);
        tail.extend_from_slice(&(n as u32).to_le_bytes());
    }
    if deflated {
        // The private element's header, then its zeros inside the stream.
        element(&mut ds, (0x0029, 0x0010), b"LO", b"PAD ");
        ds.extend_from_slice(&0x0029u16.to_le_bytes());
        ds.extend_from_slice(&0x1000u16.to_le_bytes());
        ds.extend_from_slice(b"OB\0\0");
        ds.extend_from_slice(&(private as u32).to_le_bytes());
        out.extend(deflate_zeros_after(&ds, private, &tail));
    } else {
        if private > 0 {
            element(&mut ds, (0x0029, 0x1000), b"OB", &vec![0u8; private]);
        }
        out.extend(ds);
        out.extend(tail);
    }
    out
}

#[test]
fn every_reader_stays_under_256_mb_on_files_that_declare_or_inflate_to_more() {
    let dir = std::env::temp_dir().join(format!("volshade-memory-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let file = |name: &str, bytes: &[u8]| -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let limit = "--max-input-bytes=67108864";
    // 64 MB of zeros as one gzip member; 16 of them inflate to 1 GB. (Built
    // in small pieces: a child's peak as the kernel reports it includes this
    // process's own at the moment the child is spawned.)
    let zeros_member = {
        let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
        let chunk = vec![0u8; 1 << 20];
        for _ in 0..64 {
            e.write_all(&chunk).unwrap();
        }
        e.finish().unwrap()
    };
    let bomb_after = |head: &[u8]| {
        let mut b = gzip(head);
        for _ in 0..16 {
            b.extend_from_slice(&zeros_member);
        }
        b
    };
    let mut samples_64 = nifti_header([64, 64, 64]);
    samples_64.extend(vec![1u8; 64 * 64 * 64]);
    let nrrd_gz_head =
        b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 64 64 64\nencoding: gzip\n\n".to_vec();
    let mut nrrd_gz = nrrd_gz_head.clone();
    nrrd_gz.extend(bomb_after(&vec![1u8; 64 * 64 * 64]));
    let mut mha = b"NDims = 3\nDimSize = 64 64 64\nElementType = MET_UCHAR\nCompressedData = True\nElementDataFile = LOCAL\n".to_vec();
    mha.extend(zlib_zeros(512 << 20));
    let mut den = vec![0u8; 62];
    den[0] = 1;
    for k in 0..3 {
        den[50 + 2 * k..52 + 2 * k].copy_from_slice(&0xFFFFu16.to_le_bytes());
    }
    // A valid DICOM slice padded (sparsely) to 4 GB.
    let padded = file("padded.dcm", &dicom(64, 64, 0, false));
    std::fs::OpenOptions::new()
        .write(true)
        .open(&padded)
        .unwrap()
        .set_len(4 << 30)
        .unwrap();
    let cases: Vec<(&str, PathBuf, Vec<&str>, Option<&str>)> = vec![
        (
            "NIfTI declaring 32767³",
            file("huge.nii", &nifti_header([32767, 32767, 32767])),
            vec![],
            Some("limit"),
        ),
        (
            "NIfTI gzip inflating to 1 GB past its samples",
            file("bomb.nii.gz", &bomb_after(&samples_64)),
            vec![limit],
            Some("more than"),
        ),
        (
            "NIfTI gzip declaring more than the limit",
            file("big.nii.gz", &gzip(&nifti_header([1024, 1024, 1024]))),
            vec![limit],
            Some("limit"),
        ),
        (
            "NRRD gzip inflating to 1 GB",
            file("bomb.nrrd", &nrrd_gz),
            vec![limit],
            Some("more than"),
        ),
        (
            "NRRD gzip byte skip of 1 TB",
            file("skip.nrrd", &{
                let mut b = b"NRRD0004\ntype: uint8\ndimension: 3\nsizes: 4 4 4\nencoding: gzip\nbyte skip: 1099511627776\n\n".to_vec();
                b.extend(bomb_after(b""));
                b
            }),
            vec![limit],
            Some("byte skip"),
        ),
        (
            "MetaImage zlib inflating to 512 MB",
            file("bomb.mha", &mha),
            vec![limit],
            Some("more than"),
        ),
        (
            "VolPack .den declaring 65535³",
            file("huge.den", &den),
            vec![],
            Some("limit"),
        ),
        (
            "raw declared 65535³ on a small file",
            file("small.raw", &[0u8; 1024]),
            vec!["--raw-dims", "65535,65535,65535"],
            Some("limit"),
        ),
        (
            "DICOM declaring more than the limit",
            file("wide.dcm", &dicom(65534, 65534, 0, false)),
            vec![limit],
            Some("limit"),
        ),
        (
            "DICOM deflated metadata inflating to 512 MB",
            file("bomb.dcm", &dicom(8, 8, 512 << 20, true)),
            vec![],
            Some("67108864"),
        ),
        ("DICOM slice padded to 4 GB (valid)", padded, vec![], None),
    ];
    let mut report = Vec::new();
    for (what, path, flags, needle) in &cases {
        let size = std::fs::metadata(path).unwrap().len();
        let o = Command::new(env!("CARGO_BIN_EXE_volshade"))
            .arg("info")
            .arg(path)
            .args(flags)
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        match needle {
            Some(needle) => {
                assert!(!o.status.success(), "{what}: read");
                assert_eq!(e.trim_end().lines().count(), 1, "{what}: {e}");
                assert!(
                    e.contains(needle),
                    "{what}: '{}' lacks '{needle}'",
                    e.trim_end()
                );
            }
            None => assert!(o.status.success(), "{what}: {e}"),
        }
        let peak = peak_rss_of_children_kib();
        report.push(format!(
            "{what}: file {} KiB, peak so far {} MiB",
            size >> 10,
            peak >> 10
        ));
        assert!(
            peak < PEAK_LIMIT_KIB,
            "{what}: peak resident set {} MiB, over 256 MiB",
            peak >> 10
        );
    }
    eprintln!("{}", report.join("\n"));
    let _ = std::fs::remove_dir_all(&dir);
}
