//! Transfer functions: what a windowed grey value (0..=255) contributes to
//! a translucent frame — its opacity and its colour — and how the gradient's
//! magnitude modulates the opacity (which makes the boundaries inside
//! translucent tissue visible, as VolumePro and VTK do).
//!
//! Each is piecewise linear through at most [`MAX_POINTS`] control points,
//! kept as points in the settings (small, `Copy`, printable) and sampled
//! into tables once per frame by the plan:
//! * opacity `V:A,...`: A in 0..=1 at grey value V, linear between, the end
//!   values held beyond the ends;
//! * colour: a name ([`COLOUR_MAPS`]) or `V:#RRGGBB,...`, interpolated
//!   linearly in the sRGB-encoded values (the colour space the stops are
//!   written in; the named maps are sampled finely enough that this is
//!   their published curve);
//! * gradient `G:F,...`: a factor F in 0..=1 by the gradient magnitude G in
//!   grey levels per millimetre (the estimator's integer gradient divided by
//!   its gain on a unit ramp and by the spacing).
//!
//! An opacity A is the opacity of a 1 mm layer; the compositing stage
//! corrects it for the frame's real sample distance.

use crate::error::Error;

/// Most control points of one function.
pub const MAX_POINTS: usize = 16;

/// A piecewise-linear function of one variable through up to
/// [`MAX_POINTS`] points, x increasing.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ramp {
    len: u8,
    points: [(f32, f32); MAX_POINTS],
}

impl Ramp {
    /// From points sorted by x (equal x allowed: a step).
    pub fn new(points: &[(f32, f32)]) -> Result<Self, String> {
        if points.is_empty() || points.len() > MAX_POINTS {
            return Err(format!("1..={MAX_POINTS} points"));
        }
        if points.windows(2).any(|w| w[1].0 < w[0].0) {
            return Err("the values must not decrease from one point to the next".into());
        }
        if points.iter().any(|p| !(p.0.is_finite() && p.1.is_finite())) {
            return Err("finite numbers".into());
        }
        let mut fixed = [(0.0, 0.0); MAX_POINTS];
        fixed[..points.len()].copy_from_slice(points);
        Ok(Ramp {
            len: points.len() as u8,
            points: fixed,
        })
    }

    pub fn points(&self) -> &[(f32, f32)] {
        &self.points[..self.len as usize]
    }

    /// The function at x.
    pub fn at(&self, x: f32) -> f32 {
        piecewise(self.points(), x)
    }

    /// Parse `X:Y,X:Y,...` with Y in `range` (inclusive).
    fn parse(text: &str, x_range: (f32, f32), y_range: (f32, f32)) -> Result<Self, String> {
        let mut points = Vec::new();
        for part in text.split(',') {
            let (x, y) = part
                .split_once(':')
                .ok_or_else(|| format!("'{}' is not X:Y", crate::error::shown(part)))?;
            let (x, y) = (
                x.trim()
                    .parse::<f32>()
                    .map_err(|_| format!("'{}' is not a number", crate::error::shown(x)))?,
                y.trim()
                    .parse::<f32>()
                    .map_err(|_| format!("'{}' is not a number", crate::error::shown(y)))?,
            );
            if !(x >= x_range.0 && x <= x_range.1) {
                return Err(format!(
                    "{} is outside {}..={}",
                    crate::error::number(x as f64),
                    x_range.0,
                    x_range.1
                ));
            }
            if !(y >= y_range.0 && y <= y_range.1) {
                return Err(format!(
                    "{} is outside {}..={}",
                    crate::error::number(y as f64),
                    y_range.0,
                    y_range.1
                ));
            }
            points.push((x, y));
        }
        Ramp::new(&points)
    }
}

/// Colour stops: a named map or up to [`MAX_POINTS`] `V:#RRGGBB` stops.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ColourMap {
    Named(NamedMap),
    Stops {
        len: u8,
        stops: [(f32, [u8; 3]); MAX_POINTS],
    },
}

/// The built-in colour maps.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum NamedMap {
    /// Black to white.
    Grey,
    /// Grey with a blue tint in the darks and a warm one in the lights (MATLAB's `bone`).
    Bone,
    /// Black, red, yellow, white (MATLAB's `hot`).
    Hot,
    /// Matplotlib's perceptually uniform viridis.
    Viridis,
}

/// The named maps by name.
pub const COLOUR_MAPS: [(&str, NamedMap); 4] = [
    ("grey", NamedMap::Grey),
    ("bone", NamedMap::Bone),
    ("hot", NamedMap::Hot),
    ("viridis", NamedMap::Viridis),
];

/// Viridis at 17 evenly spaced stops (matplotlib's table at 0, 1/16, …, 1).
const VIRIDIS: [[u8; 3]; 17] = [
    [68, 1, 84],
    [72, 21, 104],
    [72, 38, 119],
    [69, 55, 129],
    [63, 71, 136],
    [57, 85, 140],
    [50, 100, 142],
    [45, 113, 142],
    [39, 127, 142],
    [33, 141, 141],
    [31, 154, 138],
    [41, 167, 132],
    [64, 180, 119],
    [94, 191, 102],
    [131, 202, 81],
    [174, 210, 57],
    [253, 231, 37],
];

impl Default for ColourMap {
    fn default() -> Self {
        ColourMap::Named(NamedMap::Grey)
    }
}

impl ColourMap {
    /// Parse a name or `V:#RRGGBB,...`.
    pub fn parse(text: &str) -> Result<Self, Error> {
        let fail = |reason: String| Error::Spec {
            spec: text.to_string(),
            reason,
        };
        if let Some((_, map)) = COLOUR_MAPS.iter().find(|(n, _)| *n == text) {
            return Ok(ColourMap::Named(*map));
        }
        let mut stops = [(0.0, [0u8; 3]); MAX_POINTS];
        let mut len = 0;
        for part in text.split(',') {
            let (v, hex) = part.split_once(':').ok_or_else(|| {
                fail("expected grey, bone, hot, viridis or V:#RRGGBB,... stops".into())
            })?;
            let v: f32 = v
                .trim()
                .parse()
                .ok()
                .filter(|v: &f32| (0.0..=255.0).contains(v))
                .ok_or_else(|| {
                    fail(format!(
                        "'{}' is not a grey value 0..=255",
                        crate::error::shown(v)
                    ))
                })?;
            let hex = hex.trim().strip_prefix('#').unwrap_or(hex.trim());
            let rgb = hex_rgb(hex).ok_or_else(|| fail("a stop's colour is not #RRGGBB".into()))?;
            if len == MAX_POINTS {
                return Err(fail(format!("at most {MAX_POINTS} stops")));
            }
            if len > 0 && v < stops[len - 1].0 {
                return Err(fail("the grey values must not decrease".into()));
            }
            stops[len] = (v, rgb);
            len += 1;
        }
        Ok(ColourMap::Stops {
            len: len as u8,
            stops,
        })
    }

    /// Whether every grey value maps to a grey colour (the frame is then grey).
    pub fn is_grey(&self) -> bool {
        match self {
            ColourMap::Named(NamedMap::Grey) => true,
            ColourMap::Named(_) => false,
            ColourMap::Stops { len, stops } => stops[..*len as usize]
                .iter()
                .all(|(_, c)| c[0] == c[1] && c[1] == c[2]),
        }
    }

    /// The name or the stops, as `parse` reads them.
    pub fn describe(&self) -> String {
        match self {
            ColourMap::Named(map) => COLOUR_MAPS
                .iter()
                .find(|(_, m)| m == map)
                .map(|(n, _)| n.to_string())
                .unwrap_or_default(),
            ColourMap::Stops { len, stops } => stops[..*len as usize]
                .iter()
                .map(|(v, c)| format!("{v}:#{:02x}{:02x}{:02x}", c[0], c[1], c[2]))
                .collect::<Vec<_>>()
                .join(","),
        }
    }

    /// The colour of every grey value.
    pub fn table(&self) -> [[u8; 3]; 256] {
        let stops: Vec<(f32, [f32; 3])> = match self {
            ColourMap::Named(NamedMap::Grey) => vec![(0.0, [0.0; 3]), (255.0, [255.0; 3])],
            ColourMap::Named(NamedMap::Bone) => vec![
                (0.0, [0.0, 0.0, 0.0]),
                (0.375 * 255.0, [81.0, 81.0, 113.0]),
                (0.75 * 255.0, [166.0, 198.0, 198.0]),
                (255.0, [255.0, 255.0, 255.0]),
            ],
            ColourMap::Named(NamedMap::Hot) => vec![
                (0.0, [10.0, 0.0, 0.0]),
                (0.375 * 255.0, [255.0, 0.0, 0.0]),
                (0.75 * 255.0, [255.0, 255.0, 0.0]),
                (255.0, [255.0, 255.0, 255.0]),
            ],
            ColourMap::Named(NamedMap::Viridis) => VIRIDIS
                .iter()
                .enumerate()
                .map(|(k, c)| (k as f32 * 255.0 / 16.0, c.map(f32::from)))
                .collect(),
            ColourMap::Stops { len, stops } => stops[..*len as usize]
                .iter()
                .map(|(v, c)| (*v, c.map(f32::from)))
                .collect(),
        };
        let mut table = [[0u8; 3]; 256];
        for (g, entry) in table.iter_mut().enumerate() {
            *entry = [0, 1, 2].map(|c| {
                let channel: Vec<(f32, f32)> = stops.iter().map(|(v, rgb)| (*v, rgb[c])).collect();
                piecewise(&channel, g as f32).round().clamp(0.0, 255.0) as u8
            });
        }
        table
    }
}

/// The piecewise-linear function through `points` (x not decreasing) at x,
/// its end values held beyond the ends; at a step, the first point's value.
fn piecewise(p: &[(f32, f32)], x: f32) -> f32 {
    if x <= p[0].0 {
        return p[0].1;
    }
    for w in p.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        if x <= x1 {
            if x1 == x0 {
                return y1;
            }
            return y0 + (y1 - y0) * (x - x0) / (x1 - x0);
        }
    }
    p[p.len() - 1].1
}

/// What a translucent frame does with each voxel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransferFunction {
    /// Opacity by grey value.
    pub opacity: Ramp,
    /// Colour by grey value.
    pub colour: ColourMap,
    /// Opacity factor by gradient magnitude (grey levels per mm), if any.
    pub gradient: Option<Ramp>,
}

impl Default for TransferFunction {
    /// A ramp from transparent at grey 64 to 0.5 at 255, grey.
    fn default() -> Self {
        TransferFunction {
            opacity: Ramp::new(&[(64.0, 0.0), (255.0, 0.5)]).expect("valid"),
            colour: ColourMap::default(),
            gradient: None,
        }
    }
}

impl TransferFunction {
    /// Parse `--opacity V:A,...` (V in 0..=255, A in 0..=1).
    pub fn parse_opacity(text: &str) -> Result<Ramp, Error> {
        Ramp::parse(text, (0.0, 255.0), (0.0, 1.0)).map_err(|reason| Error::Spec {
            spec: text.to_string(),
            reason: format!("expected V:A,... with V in 0..=255 and A in 0..=1: {reason}"),
        })
    }

    /// Parse `--opacity-gradient G:F,...` (G ≥ 0 grey levels per mm, F in 0..=1).
    pub fn parse_gradient(text: &str) -> Result<Ramp, Error> {
        Ramp::parse(text, (0.0, 1e6), (0.0, 1.0)).map_err(|reason| Error::Spec {
            spec: text.to_string(),
            reason: format!(
                "expected G:F,... with G in 0..=1e6 grey levels per mm and F in 0..=1: {reason}"
            ),
        })
    }

    /// Opacity by grey value, of a 1 mm layer.
    pub fn opacity_table(&self) -> [f32; 256] {
        std::array::from_fn(|g| self.opacity.at(g as f32).clamp(0.0, 1.0))
    }
}

/// The named presets: (name, opacity, colour, gradient, what for). The
/// grey values assume the window named beside each.
pub const PRESETS: [(&str, &str, &str, Option<&str>, &str); 4] = [
    (
        "ct-bone",
        "0:0,15:0,60:0.5,150:0.9,255:0.95",
        "bone",
        None,
        "CT with --window bone (300:1500 HU): bone, soft tissue clear",
    ),
    (
        "ct-skin-over-bone",
        "0:0,50:0,64:0.3,90:0.3,100:0,112:0.3,150:0.8,255:0.9",
        "0:#000000,60:#b07050,90:#e8b090,110:#f0e0d0,160:#ffffff,255:#ffffff",
        Some("0:0,8:0,40:1"),
        "CT with --window -400:1200: the skin a veil (its boundary, by the gradient), the skull through it",
    ),
    (
        "ct-angio",
        "0:0,150:0,185:0.6,255:0.9",
        "hot",
        None,
        "CT angiogram with a window that puts contrast (300-600 HU) above grey 170, e.g. --window -100:600",
    ),
    (
        "mr-brain",
        "0:0,40:0,70:0.1,150:0.4,255:0.6",
        // White from grey 160: a veil's lit boundary reaches the top greys.
        "0:#000000,160:#ffffff,255:#ffffff",
        Some("0:0,3:0,15:1"),
        "T1 MRI: the scalp a veil, the brain's boundaries by their gradient",
    ),
];

/// The window, in Hounsfield units, whose grey values a CT preset's points
/// assume; a CT file rendered through the preset with `--window auto` is
/// windowed so. Presets not listed (`mr-brain`) take the scan's own
/// percentile window.
pub const PRESET_WINDOWS: [(&str, [f64; 2]); 3] = [
    ("ct-bone", [300.0, 1500.0]),
    ("ct-skin-over-bone", [-400.0, 1200.0]),
    ("ct-angio", [-100.0, 600.0]),
];

/// The Hounsfield window a preset assumes, if it is a CT preset.
pub fn preset_window(name: &str) -> Option<[f64; 2]> {
    PRESET_WINDOWS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, w)| *w)
}

impl TransferFunction {
    /// A named preset.
    pub fn preset(name: &str) -> Result<Self, Error> {
        let (_, opacity, colour, gradient, _) =
            PRESETS
                .iter()
                .find(|p| p.0 == name)
                .ok_or_else(|| Error::Spec {
                    spec: name.to_string(),
                    reason: format!("not a preset; one of {}", PRESETS.map(|p| p.0).join(", ")),
                })?;
        Ok(TransferFunction {
            opacity: Self::parse_opacity(opacity)?,
            colour: ColourMap::parse(colour)?,
            gradient: gradient.map(Self::parse_gradient).transpose()?,
        })
    }
}

/// `RRGGBB`: exactly six hexadecimal digits (no sign, no other
/// character), as three bytes.
pub fn hex_rgb(hex: &str) -> Option<[u8; 3]> {
    let digits = hex.as_bytes();
    if digits.len() != 6 || !digits.iter().all(u8::is_ascii_hexdigit) {
        return None;
    }
    let byte = |k: usize| u8::from_str_radix(&hex[k..k + 2], 16).ok();
    Some([byte(0)?, byte(2)?, byte(4)?])
}

/// The largest 1 mm opacity a grey level's extinction stands for (an
/// opacity of 1 is infinite extinction): 1 − 10⁻⁶.
const MOST_OPAQUE: f64 = 1.0 - 1e-6;

/// A transfer function's pre-integration tables, made once in a frame's
/// plan: the extinction τ = −ln(1 − α) of a 1 mm layer by grey level and
/// its integrals T(s) = ∫₀ˢ τ and K(s) = ∫₀ˢ c·τ at each level, τ and c·τ
/// linear between levels; the segment between two samples looked up from
/// them (`compositing::pre_integrated` says how).
#[derive(Clone, Debug, PartialEq)]
pub struct PreIntegration {
    /// Grey level j's node: what an endpoint in j..j + 1 reads, in one place.
    nodes: Vec<Node>,
}

/// Grey level j of [`PreIntegration`]: T(j), τ(j) and τ(j + 1) − τ(j); K(j),
/// c·τ(j) and its step, per channel (grey frames: the first).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Node {
    t: f64,
    tau: f64,
    tau_step: f64,
    k: [f64; 3],
    e: [f64; 3],
    e_step: [f64; 3],
}

/// An endpoint of a segment: its level's node and the fraction d past it.
#[derive(Clone, Copy)]
struct Endpoint<'a> {
    node: &'a Node,
    level: usize,
    d: f64,
}

impl Endpoint<'_> {
    /// T(s): the integral of τ, linear between levels.
    #[inline(always)]
    fn t(&self) -> f64 {
        let n = self.node;
        n.t + self.d * (n.tau + 0.5 * self.d * n.tau_step)
    }

    /// K(s) in channel `ch`.
    #[inline(always)]
    fn k(&self, ch: usize) -> f64 {
        let n = self.node;
        n.k[ch] + self.d * (n.e[ch] + 0.5 * self.d * n.e_step[ch])
    }
}

impl PreIntegration {
    /// The tables for a transfer function's opacity (of a 1 mm layer) and
    /// colour by grey level.
    pub fn new(opacity: &[f32; 256], colour: &[[u8; 3]; 256]) -> Self {
        let tau: Vec<f64> = opacity
            .iter()
            .map(|&a| -(1.0 - (a as f64).clamp(0.0, MOST_OPAQUE)).ln())
            .collect();
        let e: Vec<[f64; 3]> = (0..256)
            .map(|j| colour[j].map(|c| c as f64 / 255.0 * tau[j]))
            .collect();
        let mut nodes = vec![Node::default(); 256];
        for j in 0..256 {
            let next = (j + 1).min(255);
            let (t, k) = match j {
                0 => (0.0, [0.0; 3]),
                _ => {
                    let before = nodes[j - 1];
                    (
                        before.t + 0.5 * (tau[j - 1] + tau[j]),
                        std::array::from_fn(|ch| before.k[ch] + 0.5 * (e[j - 1][ch] + e[j][ch])),
                    )
                }
            };
            nodes[j] = Node {
                t,
                tau: tau[j],
                tau_step: tau[next] - tau[j],
                k,
                e: e[j],
                e_step: std::array::from_fn(|ch| e[next][ch] - e[j][ch]),
            };
        }
        PreIntegration { nodes }
    }

    /// The endpoint at grey value s in 0..=255.
    #[inline(always)]
    fn endpoint(&self, s: f64) -> Endpoint<'_> {
        let s = s.clamp(0.0, 255.0);
        let level = (s as usize).min(254);
        Endpoint {
            node: &self.nodes[level],
            level,
            d: s - level as f64,
        }
    }

    /// The segment from grey value `front` to `back`: its mean extinction
    /// τ̄ (per mm; its opacity over L mm is 1 − e^(−L·τ̄)) and its mean
    /// colour weighted by extinction (`channels` of them). Within one
    /// level's interval τ and c·τ are linear, so their means are their
    /// values at the middle; across levels, the integrals' differences
    /// over the span.
    #[inline(always)]
    pub(crate) fn segment(&self, front: f32, back: f32, channels: usize) -> (f64, [f32; 3]) {
        let (f, b) = (self.endpoint(front as f64), self.endpoint(back as f64));
        let mut colour = [0f32; 3];
        if f.level == b.level {
            let n = f.node;
            let d = 0.5 * (f.d + b.d);
            let tau = n.tau + d * n.tau_step;
            if tau > 0.0 {
                for (ch, c) in colour.iter_mut().enumerate().take(channels) {
                    *c = ((n.e[ch] + d * n.e_step[ch]) / tau).clamp(0.0, 1.0) as f32;
                }
            }
            (tau, colour)
        } else {
            // τ̄ = ΔT / Δs and colour ΔK / ΔT, by one division.
            let (dt, span) = (b.t() - f.t(), back as f64 - front as f64);
            if dt == 0.0 {
                // No extinction over the span (and never 0 / 0).
                return (0.0, colour);
            }
            let inverse = 1.0 / (dt * span);
            let tau = dt * dt * inverse;
            // (NaN, were dt · span to underflow, is no extinction either.)
            if tau.is_nan() || tau <= 0.0 {
                return (0.0, colour);
            }
            for (ch, c) in colour.iter_mut().enumerate().take(channels) {
                *c = ((b.k(ch) - f.k(ch)) * span * inverse).clamp(0.0, 1.0) as f32;
            }
            (tau, colour)
        }
    }
}

/// e^(−x) for x ≥ 0 (to 10⁻⁹ relative), in plain arithmetic so that a loop
/// of it vectorises and every CPU level computes the same bits: x = n·ln 2 +
/// r with |r| ≤ ln 2 / 2, e^(−r) by its Taylor series to r⁹, times 2^(−n).
#[inline(always)]
pub(crate) fn exp_negative(x: f64) -> f64 {
    const LN2_HIGH: f64 = 0.693_147_180_369_123_8;
    const LN2_LOW: f64 = 1.908_214_929_270_587_7e-10;
    let x = x.clamp(0.0, 700.0);
    let n = (x * std::f64::consts::LOG2_E + 0.5).floor();
    let r = (x - n * LN2_HIGH) - n * LN2_LOW;
    let mut p = 1.0 / 362_880.0;
    for k in (1..9).rev() {
        // Horner on Σ (−r)^k / k!: p ← 1/k! − r·p.
        p = INVERSE_FACTORIALS[k] - r * p;
    }
    let p = 1.0 - r * p;
    p * f64::from_bits(((1023 - n as i64) as u64) << 52)
}

/// 1/k! for k in 0..9.
const INVERSE_FACTORIALS: [f64; 9] = [
    1.0,
    1.0,
    1.0 / 2.0,
    1.0 / 6.0,
    1.0 / 24.0,
    1.0 / 120.0,
    1.0 / 720.0,
    1.0 / 5040.0,
    1.0 / 40320.0,
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ramps_are_piecewise_linear_and_hold_their_ends() {
        let r = TransferFunction::parse_opacity("50:0,100:0.5,100:0.8,200:1").unwrap();
        assert_eq!(r.at(0.0), 0.0);
        assert_eq!(r.at(75.0), 0.25);
        assert_eq!(r.at(100.0), 0.5, "the first of equal points at the step");
        assert!((r.at(150.0) - 0.9).abs() < 1e-6);
        assert_eq!(r.at(255.0), 1.0);
        for bad in [
            "",
            "50",
            "50:2",
            "300:0.5",
            "100:0,50:1",
            "a:b",
            "1:0,2:0,3:0,4:0,5:0,6:0,7:0,8:0,9:0,10:0,11:0,12:0,13:0,14:0,15:0,16:0,17:0",
        ] {
            assert!(TransferFunction::parse_opacity(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn colour_maps_by_name_and_by_stops() {
        let grey = ColourMap::parse("grey").unwrap().table();
        assert!((0..256).all(|g| grey[g] == [g as u8; 3]));
        let v = ColourMap::parse("viridis").unwrap().table();
        assert_eq!((v[0], v[255]), ([68, 1, 84], [253, 231, 37]));
        let hot = ColourMap::parse("hot").unwrap().table();
        assert_eq!(hot[255], [255, 255, 255]);
        assert!(hot[100][0] == 255 && hot[100][2] == 0);
        let custom = ColourMap::parse("0:#000000,255:#ff8000").unwrap();
        assert!(!custom.is_grey());
        let t = custom.table();
        assert_eq!(t[255], [255, 128, 0]);
        assert_eq!(t[51], [51, 26, 0]);
        assert_eq!(ColourMap::parse(&custom.describe()).unwrap(), custom);
        assert!(ColourMap::parse("0:#00000g").is_err() && ColourMap::parse("purple").is_err());
        assert!(ColourMap::parse("0:#101010,255:#fefefe").unwrap().is_grey());
    }

    /// Issue 37 (7): a multi-byte character inside a colour used to slice
    /// a `&str` off a character boundary (a panic), and `+f+f+f` parsed.
    #[test]
    fn issue37_7_colours_are_six_ascii_hex_digits() {
        assert_eq!(hex_rgb("ff8000"), Some([255, 128, 0]));
        for bad in [
            "aéaaa", "+f+f+f", "ff80", "ff80000", "-1-1-1", "é", "", "ﬀ00",
        ] {
            assert_eq!(hex_rgb(bad), None, "{bad}");
        }
        for spec in ["0:#aéaaa", "0:#+f+f+f", "0:#ﬀﬀ"] {
            assert!(ColourMap::parse(spec).is_err(), "{spec}");
        }
    }

    #[test]
    fn every_preset_parses() {
        for p in PRESETS {
            TransferFunction::preset(p.0).unwrap();
        }
        assert!(TransferFunction::preset("ct-lungs").is_err());
    }

    #[test]
    fn the_vectorisable_exponential_matches_the_library_one() {
        let mut x = 0.0;
        while x < 60.0 {
            let (ours, libm) = (exp_negative(x), (-x).exp());
            assert!(
                (ours - libm).abs() <= 1e-9 * libm,
                "e^-{x}: {ours} against {libm}"
            );
            x += 0.0137;
        }
        assert_eq!(exp_negative(0.0), 1.0);
        assert!(exp_negative(1e9) < 1e-300 && exp_negative(-1.0) == 1.0);
    }

    #[test]
    fn a_segment_within_one_level_and_across_levels_takes_the_exact_mean() {
        // Opacity linear from 0 at grey 10 to 0.5 at 20: τ is not linear,
        // but it is between levels, which the segment integrates exactly.
        let mut opacity = [0f32; 256];
        for (g, a) in opacity.iter_mut().enumerate() {
            *a = (0.05 * (g as f32 - 10.0)).clamp(0.0, 0.5);
        }
        let colour: [[u8; 3]; 256] = std::array::from_fn(|g| [g as u8; 3]);
        let pre = PreIntegration::new(&opacity, &colour);
        // τ and c·τ linear between levels, as the tables state them.
        let linear = |g: f64, f: &dyn Fn(usize) -> f64| -> f64 {
            let (j, d) = ((g as usize).min(254), g - (g as usize).min(254) as f64);
            f(j) + d * (f(j + 1) - f(j))
        };
        let level_tau = |j: usize| -(1.0 - opacity[j] as f64).ln();
        let tau = |g: f64| linear(g, &level_tau);
        let emission = |g: f64| linear(g, &|j| level_tau(j) * j as f64 / 255.0);
        for (front, back) in [(12.2f32, 12.7f32), (11.5, 17.25), (30.0, 5.0), (14.0, 14.0)] {
            let (f, b) = (front as f64, back as f64);
            // The mean of τ over the span, by the midpoint rule at 10⁴ points.
            let n = 10_000;
            let (mut sum, mut weighted) = (0.0, 0.0);
            for i in 0..n {
                let g = f + (b - f) * (i as f64 + 0.5) / n as f64;
                sum += tau(g);
                weighted += emission(g);
            }
            let (mean, colour) = pre.segment(front, back, 1);
            let want = sum / n as f64;
            assert!(
                (mean - want).abs() < 1e-6 * want.max(1.0),
                "{front}..{back}: {mean} against {want}"
            );
            if want > 0.0 {
                let want = weighted / sum;
                assert!(
                    (colour[0] as f64 - want).abs() < 1e-6,
                    "{front}..{back}: colour {} against {want}",
                    colour[0]
                );
            }
        }
    }
}
