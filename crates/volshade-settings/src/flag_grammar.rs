//! A structure-aware generator of flag values, for the test suite and the
//! `flags` cargo-fuzz target: from any bytes, a value shaped like what a
//! flag takes — its names, numbers and separators — with the numbers and
//! words hostile inputs use (huge, tiny, NaN, signs, non-ASCII digits,
//! 400-digit literals, empty fields) mixed in; and each flag's own parser.
//! Every value must parse or be refused in one line that quotes at most
//! 80 characters of it ([`check`]); none may panic.

use crate::flags;
use volshade_core::cut_away::Cut;
use volshade_core::lights_and_shadows::AxisLights;
use volshade_core::transfer_function::{ColourMap, TransferFunction};
use volshade_core::voxeliser::GeneratedVolume;

/// The flags the generator writes values for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flag {
    Opacity,
    OpacityGradient,
    Colour,
    Preset,
    View,
    Rotate,
    Cut,
    Framing,
    Generated,
    AxisLights,
    Window,
    Light,
    Background,
    Estimator,
    Pan,
    Size,
    RawDims,
    RawSpacing,
    Threshold,
    Termination,
    AssumeOrientation,
    Zoom,
    Lut,
}

impl Flag {
    pub const ALL: [Flag; 23] = [
        Flag::Opacity,
        Flag::OpacityGradient,
        Flag::Colour,
        Flag::Preset,
        Flag::View,
        Flag::Rotate,
        Flag::Cut,
        Flag::Framing,
        Flag::Generated,
        Flag::AxisLights,
        Flag::Window,
        Flag::Light,
        Flag::Background,
        Flag::Estimator,
        Flag::Pan,
        Flag::Size,
        Flag::RawDims,
        Flag::RawSpacing,
        Flag::Threshold,
        Flag::Termination,
        Flag::AssumeOrientation,
        Flag::Zoom,
        Flag::Lut,
    ];

    /// The flag's own parser (the one clap or the settings call): `Ok` or
    /// the refusal's message.
    pub fn parse(self, text: &str) -> Result<(), String> {
        fn done<T, E: std::fmt::Display>(r: Result<T, E>) -> Result<(), String> {
            r.map(|_| ()).map_err(|e| e.to_string())
        }
        match self {
            Flag::Opacity => done(TransferFunction::parse_opacity(text)),
            Flag::OpacityGradient => done(TransferFunction::parse_gradient(text)),
            Flag::Colour => done(ColourMap::parse(text)),
            Flag::Preset => done(TransferFunction::preset(text)),
            Flag::View => done(flags::parse_view(text)),
            Flag::Rotate => done(flags::parse_triple(text)),
            Flag::Cut => done(Cut::parse(text)),
            Flag::Framing => done(flags::parse_framing(text)),
            Flag::Generated => done(GeneratedVolume::parse(text)),
            Flag::AxisLights => done(AxisLights::parse(text, true)),
            Flag::Window => done(flags::parse_window(text)),
            Flag::Light => done(flags::parse_light(text)),
            Flag::Background => done(flags::parse_background(text)),
            Flag::Estimator => done(flags::parse_estimator(text)),
            Flag::Pan => done(flags::parse_pan(text)),
            Flag::Size => done(flags::parse_size(text)),
            Flag::RawDims => done(flags::parse_dims(text)),
            Flag::RawSpacing => done(flags::parse_spacing(text)),
            Flag::Threshold => done(flags::parse_threshold(text)),
            Flag::Termination => done(flags::parse_termination(text)),
            Flag::AssumeOrientation => done(flags::parse_axis_code(text)),
            Flag::Zoom => done(flags::parse_zoom(text)),
            Flag::Lut => done(flags::parse_lut(text)),
        }
    }
}

/// A cursor over the bytes a value is built from (zeros past the end).
pub struct Bytes<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> Bytes<'a> {
    pub fn new(data: &'a [u8]) -> Self {
        Bytes { data, at: 0 }
    }

    pub fn is_empty(&self) -> bool {
        self.at >= self.data.len()
    }

    fn byte(&mut self) -> u8 {
        let b = self.data.get(self.at).copied().unwrap_or(0);
        self.at += 1;
        b
    }

    fn pick<'w>(&mut self, words: &[&'w str]) -> &'w str {
        words[self.byte() as usize % words.len()]
    }
}

/// Numbers as hostile inputs write them, and ordinary ones.
const NUMBERS: &[&str] = &[
    "0",
    "1",
    "2",
    "-1",
    "0.5",
    "64",
    "128",
    "255",
    "256",
    "1024",
    "65535",
    "65536",
    "-0",
    "1e300",
    "-1e300",
    "1e-300",
    "inf",
    "-inf",
    "NaN",
    "nan",
    "+3",
    "00",
    "0x10",
    "1_0",
    "",
    " ",
    "1.",
    ".5",
    "1e",
    "٣",
    "é",
    "3.25",
    "99999999999999999999",
    "4294967296",
];

/// A number: one of [`NUMBERS`], or a literal of up to 400 digits.
fn number(b: &mut Bytes<'_>) -> String {
    match b.byte() % 16 {
        0 => "9".repeat(1 + b.byte() as usize * 2),
        1 => format!("{}", b.byte() as i32 - 128),
        2 => format!("{}.{}", b.byte(), b.byte()),
        _ => b.pick(NUMBERS).to_string(),
    }
}

/// `count` numbers joined by `separator`.
fn numbers(b: &mut Bytes<'_>, count: usize, separator: &str) -> String {
    (0..count)
        .map(|_| number(b))
        .collect::<Vec<_>>()
        .join(separator)
}

/// A count near `usual` (sometimes none, sometimes many).
fn count(b: &mut Bytes<'_>, usual: usize) -> usize {
    match b.byte() % 8 {
        0 => 0,
        1 => usual + 1 + b.byte() as usize % 40,
        2 => usual.saturating_sub(1),
        _ => usual,
    }
}

fn colour(b: &mut Bytes<'_>) -> String {
    match b.byte() % 6 {
        0 => format!(
            "#{}",
            b.pick(&["", "fff", "ff00ff", "+f+f+f", "aéaaa", "GGGGGG", "ff00ff00"])
        ),
        1 => number(b),
        _ => format!("#{:02x}{:02x}{:02x}", b.byte(), b.byte(), b.byte()),
    }
}

/// A value for `flag` built from `b`.
pub fn value(flag: Flag, b: &mut Bytes<'_>) -> String {
    let pair_list = |b: &mut Bytes<'_>, second: &dyn Fn(&mut Bytes<'_>) -> String| {
        let n = count(b, 3);
        (0..n)
            .map(|_| {
                format!(
                    "{}{}{}",
                    number(b),
                    b.pick(&[":", ":", ":", "", "::", ";"]),
                    second(b)
                )
            })
            .collect::<Vec<_>>()
            .join(b.pick(&[",", ",", ",", ";", ", ", ""]))
    };
    let named = |b: &mut Bytes<'_>, names: &[&str], arguments: usize| {
        let name = b.pick(names).to_string();
        match b.byte() % 4 {
            0 => name,
            _ => {
                let n = count(b, arguments);
                format!(
                    "{name}{}{}",
                    b.pick(&[":", ":", ",", ""]),
                    numbers(b, n, ",")
                )
            }
        }
    };
    match flag {
        Flag::Opacity | Flag::OpacityGradient => pair_list(b, &number),
        Flag::Colour => match b.byte() % 3 {
            0 => b
                .pick(&["grey", "bone", "hot", "viridis", "gray", "", "GREY"])
                .to_string(),
            _ => pair_list(b, &colour),
        },
        Flag::Preset => b
            .pick(&[
                "ct-bone",
                "ct-skin-over-bone",
                "ct-angio",
                "mr-brain",
                "mr-brian",
                "",
                "ct-",
            ])
            .to_string(),
        Flag::View => b
            .pick(&[
                "anterior",
                "posterior",
                "left",
                "right",
                "superior",
                "inferior",
                "anterior-left",
                "superior-anterior",
                "front",
                "",
                "LEFT",
            ])
            .to_string(),
        Flag::Rotate | Flag::RawSpacing => {
            let n = count(b, 3);
            numbers(b, n, ",")
        }
        Flag::RawDims | Flag::Pan => {
            let n = count(b, if flag == Flag::Pan { 2 } else { 3 });
            numbers(b, n, ",")
        }
        Flag::Size => {
            let n = count(b, 2);
            numbers(b, n, "x")
        }
        Flag::Cut => named(b, &["box", "halfspace", "sphere", ""], 6),
        Flag::Framing => match b.byte() % 3 {
            0 => b.pick(&["opaque", "volume", ""]).to_string(),
            _ => {
                let n = count(b, 6);
                numbers(b, n, ",")
            }
        },
        Flag::Generated => {
            let shape = b
                .pick(&[
                    "sphere",
                    "ellipsoid",
                    "box",
                    "cylinder",
                    "torus",
                    "phantom",
                    "vessels",
                    "cube",
                ])
                .to_string();
            let n = count(b, 2);
            let keys: Vec<String> = (0..n)
                .map(|_| {
                    let key = b.pick(&[
                        "size",
                        "radius",
                        "supersample",
                        "centre",
                        "major",
                        "minor",
                        "radii",
                        "seed",
                        "half",
                        "",
                    ]);
                    let k = count(b, 1);
                    format!("{key}={}", numbers(b, k, ","))
                })
                .collect();
            if keys.is_empty() {
                shape
            } else {
                format!("{shape}:{}", keys.join(","))
            }
        }
        Flag::AxisLights => {
            let n = count(b, 2);
            (0..n)
                .map(|_| b.pick(&["+x", "-x", "+y", "-y", "+z", "-z", "x", "+w", ""]))
                .collect::<Vec<_>>()
                .join(",")
        }
        Flag::Window => match b.byte() % 3 {
            0 => b
                .pick(&["auto", "bone", "skin", "soft", "lung", ""])
                .to_string(),
            _ => numbers(b, 2, ":"),
        },
        Flag::Light => {
            let frame = b.pick(&["view:", "volume:", "ras:", "", "view"]);
            let n = count(b, 3);
            format!("{frame}{}", numbers(b, n, ","))
        }
        Flag::Background => colour(b),
        Flag::Estimator => match b.byte() % 3 {
            0 => format!("gaussian5:{}", number(b)),
            1 => {
                let n = count(b, 3);
                format!("weights:{}", numbers(b, n, ","))
            }
            _ => b
                .pick(&[
                    "central",
                    "cubic",
                    "sobel",
                    "farid5",
                    "binomial5",
                    "zucker-hummel",
                    "",
                ])
                .to_string(),
        },
        Flag::Threshold | Flag::Termination | Flag::Zoom | Flag::Lut => {
            if b.byte().is_multiple_of(5) {
                "auto".into()
            } else {
                number(b)
            }
        }
        Flag::AssumeOrientation => {
            let n = count(b, 3);
            (0..n)
                .map(|_| b.pick(&["R", "L", "A", "P", "S", "I", "r", "X", "é"]))
                .collect()
        }
    }
}

/// What every refusal must be: one line, quoting at most 80 characters of
/// the value (none of a longer value verbatim). The reason, if not.
pub fn check(flag: Flag, text: &str) -> Result<(), String> {
    let Err(message) = flag.parse(text) else {
        return Ok(());
    };
    if message.contains('\n') {
        return Err(format!(
            "{flag:?} {text:?}: a refusal of more than one line: {message}"
        ));
    }
    if message.trim().is_empty() {
        return Err(format!("{flag:?} {text:?}: an empty refusal"));
    }
    if text.chars().count() > 80 && message.contains(text) {
        return Err(format!(
            "{flag:?}: the refusal quotes all {} characters",
            text.len()
        ));
    }
    // A number the message formats is never a long decimal the user did
    // not write (1e300 is not 301 digits).
    let mut run = String::new();
    for c in message.chars().chain(std::iter::once(' ')) {
        if c.is_ascii_digit() {
            run.push(c);
            continue;
        }
        if run.len() >= 40 && !text.contains(&run) {
            return Err(format!(
                "{flag:?} {text:?}: a {}-digit number in {message}",
                run.len()
            ));
        }
        run.clear();
    }
    if message.len() > 600 {
        return Err(format!(
            "{flag:?} {text:?}: a refusal of {} bytes",
            message.len()
        ));
    }
    Ok(())
}

/// Values for every flag from `data` until it runs out, each checked.
pub fn check_all(data: &[u8]) -> Result<(), String> {
    let mut b = Bytes::new(data);
    while !b.is_empty() {
        let flag = Flag::ALL[b.byte() as usize % Flag::ALL.len()];
        let text = value(flag, &mut b);
        check(flag, &text)?;
    }
    Ok(())
}
