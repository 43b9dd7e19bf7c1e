//! DICOM Part 10 parsing, bounded: the file meta group, then the data set's
//! top-level elements up to the pixel data, every declared length checked
//! against the bytes that remain before anything is taken from them.
//!
//! Elements are views into the file's bytes, so nothing is allocated by a
//! declared length. Sequences (defined or undefined length, items and
//! delimiters) are walked and skipped, at most 16 deep. Lengths must be even,
//! value representations must be DICOM's, and undefined lengths appear only on
//! sequences, unknown (UN) values and encapsulated pixel data.

/// A transfer syntax volshade reads, and how its data set is encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Encoding {
    pub explicit_vr: bool,
    pub big_endian: bool,
    /// The data set is deflate-compressed after the meta group.
    pub deflated: bool,
}

/// The transfer syntaxes read, with their names.
pub const READ_SYNTAXES: [(&str, &str, Encoding); 4] = [
    (
        "1.2.840.10008.1.2",
        "implicit VR little endian",
        Encoding {
            explicit_vr: false,
            big_endian: false,
            deflated: false,
        },
    ),
    (
        "1.2.840.10008.1.2.1",
        "explicit VR little endian",
        Encoding {
            explicit_vr: true,
            big_endian: false,
            deflated: false,
        },
    ),
    (
        "1.2.840.10008.1.2.1.99",
        "deflated explicit VR little endian",
        Encoding {
            explicit_vr: true,
            big_endian: false,
            deflated: true,
        },
    ),
    (
        "1.2.840.10008.1.2.2",
        "explicit VR big endian",
        Encoding {
            explicit_vr: true,
            big_endian: true,
            deflated: false,
        },
    ),
];

/// The value representations of DICOM PS3.5.
const KNOWN_VRS: [&[u8; 2]; 34] = [
    b"AE", b"AS", b"AT", b"CS", b"DA", b"DS", b"DT", b"FL", b"FD", b"IS", b"LO", b"LT", b"OB",
    b"OD", b"OF", b"OL", b"OV", b"OW", b"PN", b"SH", b"SL", b"SQ", b"SS", b"ST", b"SV", b"TM",
    b"UC", b"UI", b"UL", b"UN", b"UR", b"US", b"UT", b"UV",
];

/// VRs whose explicit header has two reserved bytes and a 32-bit length.
fn long_header(vr: &[u8]) -> bool {
    matches!(
        vr,
        b"OB"
            | b"OD"
            | b"OF"
            | b"OL"
            | b"OV"
            | b"OW"
            | b"SQ"
            | b"SV"
            | b"UC"
            | b"UN"
            | b"UR"
            | b"UT"
            | b"UV"
    )
}

/// A top-level data element: its tag and its value's bytes in the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Element<'a> {
    pub tag: (u16, u16),
    /// The value bytes; empty for an undefined-length (encapsulated) value.
    /// For the pixel data, only the part inside the bytes parsed (see
    /// `offset` and `length`).
    pub value: &'a [u8],
    pub undefined_length: bool,
    /// Where the value starts in the data set's bytes.
    pub offset: usize,
    /// The value's declared length (0 if undefined).
    pub length: u32,
    /// Explicit VR OW (16-bit words: in a big-endian data set, 8- and 1-bit
    /// samples come byte-swapped in pairs).
    pub words: bool,
}

/// The pixel data tag.
pub const PIXEL_DATA: (u16, u16) = (0x7FE0, 0x0010);

struct Reader<'a> {
    b: &'a [u8],
    explicit: bool,
    big: bool,
    /// The bytes are a prefix of the data set: the top-level pixel data's
    /// value may end past them.
    open_ended: bool,
}

impl<'a> Reader<'a> {
    fn u16(&self, at: usize) -> Option<u16> {
        let v: [u8; 2] = self.b.get(at..at + 2)?.try_into().ok()?;
        Some(if self.big {
            u16::from_be_bytes(v)
        } else {
            u16::from_le_bytes(v)
        })
    }

    fn u32(&self, at: usize) -> Option<u32> {
        let v: [u8; 4] = self.b.get(at..at + 4)?.try_into().ok()?;
        Some(if self.big {
            u32::from_be_bytes(v)
        } else {
            u32::from_le_bytes(v)
        })
    }

    /// Elements from `pos` to `end` (or to a delimiter when `end` is None).
    /// Top-level elements are collected into `out`; the walk stops after
    /// the pixel data (or any later tag) at the top level.
    fn elements(
        &self,
        mut pos: usize,
        end: Option<usize>,
        depth: u32,
        mut out: Option<&mut Vec<Element<'a>>>,
    ) -> Result<usize, String> {
        if depth > 16 {
            return Err("sequences nested deeper than 16".into());
        }
        let limit = end.unwrap_or(self.b.len());
        while pos < limit {
            let start = pos;
            let bad = move |what: &str| format!("element at byte {start}: {what}");
            let group = self.u16(pos).ok_or_else(|| bad("cut short"))?;
            let element = self.u16(pos + 2).ok_or_else(|| bad("cut short"))?;
            if group == 0xFFFE {
                let length = self.u32(pos + 4).ok_or_else(|| bad("cut short"))?;
                pos += 8;
                match element {
                    0xE00D | 0xE0DD if end.is_none() && out.is_none() => return Ok(pos),
                    0xE000 if out.is_none() && length == u32::MAX => {
                        pos = self.elements(pos, None, depth + 1, None)?
                    }
                    0xE000 if out.is_none() => {
                        let stop = pos
                            .checked_add(length as usize)
                            .filter(|&s| s <= limit)
                            .ok_or_else(|| bad("item longer than the file"))?;
                        self.elements(pos, Some(stop), depth + 1, None)?;
                        pos = stop;
                    }
                    _ => return Err(bad("unexpected item or delimiter")),
                }
                continue;
            }
            let mut words = false;
            let (length, header, may_be_undefined) = if self.explicit {
                let vr = self
                    .b
                    .get(pos + 4..pos + 6)
                    .ok_or_else(|| bad("cut short"))?;
                if !KNOWN_VRS.iter().any(|k| &k[..] == vr) {
                    return Err(bad(&format!("unknown value representation {vr:?}")));
                }
                words = vr == b"OW";
                if long_header(vr) {
                    (
                        self.u32(pos + 8).ok_or_else(|| bad("cut short"))?,
                        12,
                        matches!(vr, b"SQ" | b"UN")
                            || ((group, element) == PIXEL_DATA && out.is_some()),
                    )
                } else {
                    (
                        self.u16(pos + 6).ok_or_else(|| bad("cut short"))? as u32,
                        8,
                        false,
                    )
                }
            } else {
                (self.u32(pos + 4).ok_or_else(|| bad("cut short"))?, 8, true)
            };
            pos += header;
            let is_pixel_data = (group, element) == PIXEL_DATA;
            if length == u32::MAX {
                if !may_be_undefined {
                    return Err(bad("undefined length on a value that cannot have one"));
                }
                if is_pixel_data && out.is_some() {
                    // Encapsulated pixel data: fragments follow; stop here.
                    if let Some(o) = out.as_mut() {
                        o.push(Element {
                            tag: (group, element),
                            value: &[],
                            undefined_length: true,
                            offset: pos,
                            length: 0,
                            words,
                        });
                    }
                    return Ok(pos);
                }
                pos = self.elements(pos, None, depth + 1, None)?;
                continue;
            }
            if length % 2 == 1 {
                return Err(bad(&format!("odd length {length}")));
            }
            if is_pixel_data && self.open_ended {
                // The pixel data may go on past the bytes parsed: the caller
                // checks its length against the file and reads what it needs.
                if let Some(o) = out.as_mut() {
                    let end = pos.saturating_add(length as usize).min(limit);
                    o.push(Element {
                        tag: (group, element),
                        value: &self.b[pos.min(limit)..end],
                        undefined_length: false,
                        offset: pos,
                        length,
                        words,
                    });
                    return Ok(end);
                }
            }
            let value_end = pos
                .checked_add(length as usize)
                .filter(|&p| p <= limit)
                .ok_or_else(|| {
                    bad(&format!(
                        "declares {length} bytes, more than the file holds"
                    ))
                })?;
            if let Some(o) = out.as_mut() {
                o.push(Element {
                    tag: (group, element),
                    value: &self.b[pos..value_end],
                    undefined_length: false,
                    offset: pos,
                    length,
                    words,
                });
                if (group, element) >= PIXEL_DATA {
                    return Ok(value_end);
                }
            }
            pos = value_end;
        }
        if end.is_none() && out.is_none() {
            return Err("a sequence has no delimiter".into());
        }
        Ok(pos)
    }
}

/// The transfer syntax of a data set that starts the file with no
/// preamble and no meta group (older files and some exports, which dcmtk
/// and pydicom read): its first element must be in group 0x0008, with a
/// DICOM value representation (explicit VR, little or big endian) or a
/// length that fits the bytes (implicit VR little endian).
pub fn bare_data_set(bytes: &[u8]) -> Option<&'static str> {
    let head = bytes.get(..8)?;
    let vr = KNOWN_VRS.iter().any(|v| &head[4..6] == *v);
    if u16::from_le_bytes([head[0], head[1]]) == 0x0008 {
        if vr {
            return Some("1.2.840.10008.1.2.1");
        }
        let length = u32::from_le_bytes([head[4], head[5], head[6], head[7]]) as usize;
        return (length.is_multiple_of(2) && length <= bytes.len() - 8)
            .then_some("1.2.840.10008.1.2");
    }
    (u16::from_be_bytes([head[0], head[1]]) == 0x0008 && vr).then_some("1.2.840.10008.1.2.2")
}

/// The transfer syntax UID of the file meta group, and where the data set
/// starts (a data set without preamble and meta group starts at 0).
pub fn meta_group(bytes: &[u8]) -> Result<(String, usize), String> {
    if bytes.len() < 132 || &bytes[128..132] != b"DICM" {
        return match bare_data_set(bytes) {
            Some(syntax) => Ok((syntax.to_string(), 0)),
            None => {
                Err("no DICM preamble at byte 128, and no data set (group 0008) at byte 0".into())
            }
        };
    }
    let meta = Reader {
        b: bytes,
        explicit: true,
        big: false,
        open_ended: false,
    };
    if (
        meta.u16(132),
        meta.u16(134),
        bytes.get(136..138),
        meta.u16(138),
    ) != (Some(0x0002), Some(0x0000), Some(&b"UL"[..]), Some(4))
    {
        return Err("the file meta group does not open with its group length (0002,0000)".into());
    }
    let group_length = meta.u32(140).ok_or("the meta group is cut short")? as usize;
    let meta_end = 144usize
        .checked_add(group_length)
        .filter(|&e| e <= bytes.len())
        .ok_or("the meta group is longer than the file")?;
    let mut elements = Vec::new();
    let sub = Reader {
        b: &bytes[..meta_end],
        explicit: true,
        big: false,
        open_ended: false,
    };
    sub.elements(144, Some(meta_end), 0, Some(&mut elements))?;
    let mut syntax = None;
    for e in &elements {
        if e.tag.0 != 0x0002 {
            return Err(format!(
                "meta element ({:04X},{:04X}) is not in group 0002",
                e.tag.0, e.tag.1
            ));
        }
        if e.tag == (0x0002, 0x0010) {
            syntax = Some(
                String::from_utf8_lossy(e.value)
                    .trim_end_matches(['\0', ' '])
                    .to_string(),
            );
        }
    }
    Ok((
        syntax.ok_or("the meta group has no transfer syntax (0002,0010)")?,
        meta_end,
    ))
}

/// The top-level elements of a data set, up to and including the pixel
/// data. `data_set` may be a prefix of the data set: the pixel data's value
/// may then end past it (its `offset` and `length` say where), while every
/// other element must lie inside it.
pub fn top_level(data_set: &[u8], encoding: Encoding) -> Result<Vec<Element<'_>>, String> {
    let r = Reader {
        b: data_set,
        explicit: encoding.explicit_vr,
        big: encoding.big_endian,
        open_ended: true,
    };
    let mut out = Vec::new();
    r.elements(0, Some(data_set.len()), 0, Some(&mut out))?;
    Ok(out)
}

/// Text values (IS, DS, UI, CS): backslash-separated, padding trimmed.
pub fn text_values(value: &[u8]) -> Vec<String> {
    String::from_utf8_lossy(value)
        .split('\\')
        .map(|s| s.trim_matches(|c: char| c == ' ' || c == '\0').to_string())
        .collect()
}

/// Numbers of an IS or DS value; None if any part is not a finite number.
pub fn numbers(value: &[u8]) -> Option<Vec<f64>> {
    text_values(value)
        .iter()
        .map(|t| t.parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect()
}

/// The first 16-bit unsigned value of a US element.
pub fn unsigned_short(value: &[u8], big_endian: bool) -> Option<u16> {
    let b: [u8; 2] = value.get(..2)?.try_into().ok()?;
    Some(if big_endian {
        u16::from_be_bytes(b)
    } else {
        u16::from_le_bytes(b)
    })
}
