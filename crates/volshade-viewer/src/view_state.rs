//! What the viewer shows: the knobs a user turns, and the one function that
//! turns an [`Action`] (from the mouse, the keyboard or a script) into new
//! knob values. Pure state, no window: tested without a display.
//!
//! A drag turns the volume like a turntable: horizontal motion adds to the
//! rotation about the vertical axis (the y of `--rotate`), vertical motion
//! to the rotation about x, [`DEGREES_PER_PIXEL`] per pixel, so any view
//! the viewer reaches can be reproduced by `volshade render --rotate`.

use volshade_core::cut_away::{Cut, CutAway, CutShows};
use volshade_core::lights_and_shadows::AxisLight;
use volshade_core::render::{
    Blend, Compositing, Integration, Light, Reduction, RenderSettings, Shading, DEFAULT_VIEW_LIGHT,
};
use volshade_core::transfer_function::{Ramp, TransferFunction, PRESETS};
use volshade_core::{GradientEstimator, TableIndex};

/// Degrees of rotation per pixel dragged.
pub const DEGREES_PER_PIXEL: f64 = 0.5;
/// Zoom factor per wheel notch.
pub const ZOOM_PER_NOTCH: f64 = 1.1;
/// Zoom range relative to the fitted view.
pub const ZOOM_FACTOR_RANGE: (f64, f64) = (0.05, 40.0);
/// Degrees the light keys turn the light by.
pub const LIGHT_STEP_DEGREES: f64 = 15.0;
/// Factor the window keys narrow the window by (widen: its inverse).
pub const WINDOW_STEP: f64 = 0.8;

/// Grey levels the ramp keys move the opacity ramp by.
pub const RAMP_STEP: f32 = 10.0;

/// Table sizes the `t` key cycles through, in bits per component; 0 is no table.
pub const TABLE_CYCLE: [u32; 7] = [3, 4, 5, 6, 7, 8, 0];

/// The keys of the viewer, by what they do. [`Command::ALL`] is the help
/// overlay and the vocabulary of `key NAME` in scripts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    NextEstimator,
    NextTable,
    NextIndex,
    ThresholdUp,
    ThresholdDown,
    ThresholdUpFast,
    ThresholdDownFast,
    /// Toggle [`AxisLight::ALL`]`[k]`.
    AxisLight(usize),
    Shadows,
    NextCut,
    CutShows,
    NextTime,
    PreviousTime,
    Play,
    /// The window (LO:HI of the file's values): narrower, wider, lower, higher.
    WindowNarrower,
    WindowWider,
    LevelDown,
    LevelUp,
    /// The light (in the picture's terms) toward the left, right, up, down.
    LightLeft,
    LightRight,
    LightUp,
    LightDown,
    /// Blend: surface, composite, MIP, MinIP.
    NextBlend,
    /// The next transfer-function preset (composite).
    NextPreset,
    /// The opacity ramp moved down or up the grey values, narrower or wider.
    RampDown,
    RampUp,
    RampNarrower,
    RampWider,
    ZoomIn,
    ZoomOut,
    Reset,
    Help,
    Quit,
}

impl Command {
    pub const ALL: [Command; 38] = [
        Command::NextEstimator,
        Command::NextTable,
        Command::NextIndex,
        Command::ThresholdUp,
        Command::ThresholdDown,
        Command::ThresholdUpFast,
        Command::ThresholdDownFast,
        Command::AxisLight(0),
        Command::AxisLight(1),
        Command::AxisLight(2),
        Command::AxisLight(3),
        Command::AxisLight(4),
        Command::AxisLight(5),
        Command::Shadows,
        Command::NextCut,
        Command::CutShows,
        Command::NextTime,
        Command::PreviousTime,
        Command::Play,
        Command::WindowNarrower,
        Command::WindowWider,
        Command::LevelDown,
        Command::LevelUp,
        Command::LightLeft,
        Command::LightRight,
        Command::LightUp,
        Command::LightDown,
        Command::NextBlend,
        Command::NextPreset,
        Command::RampDown,
        Command::RampUp,
        Command::RampNarrower,
        Command::RampWider,
        Command::ZoomIn,
        Command::ZoomOut,
        Command::Reset,
        Command::Help,
        Command::Quit,
    ];

    /// The key's name: a character, or a named key (`up`, `space`, ...).
    pub fn key(self) -> &'static str {
        match self {
            Command::NextEstimator => "e",
            Command::NextTable => "t",
            Command::NextIndex => "i",
            Command::ThresholdUp => "up",
            Command::ThresholdDown => "down",
            Command::ThresholdUpFast => "pageup",
            Command::ThresholdDownFast => "pagedown",
            Command::AxisLight(k) => ["1", "2", "3", "4", "5", "6"][k.min(5)],
            Command::Shadows => "s",
            Command::NextCut => "c",
            Command::CutShows => "g",
            Command::NextTime => "right",
            Command::PreviousTime => "left",
            Command::Play => "space",
            Command::WindowNarrower => "[",
            Command::WindowWider => "]",
            Command::LevelDown => ",",
            Command::LevelUp => ".",
            Command::LightLeft => "a",
            Command::LightRight => "d",
            Command::LightUp => "w",
            Command::LightDown => "x",
            Command::NextBlend => "b",
            Command::NextPreset => "p",
            Command::RampDown => "j",
            Command::RampUp => "l",
            Command::RampNarrower => "n",
            Command::RampWider => "m",
            Command::ZoomIn => "+",
            Command::ZoomOut => "-",
            Command::Reset => "r",
            Command::Help => "h",
            Command::Quit => "q",
        }
    }

    /// One line of help.
    pub fn help(self) -> String {
        match self {
            Command::NextEstimator => {
                "gradient estimator: central, cubic, sobel, scharr, zucker-hummel, binomial5, farid5, gaussian5".into()
            }
            Command::NextTable => "shading table: 9..24 index bits, then no table".into(),
            Command::NextIndex => "table index: msb / block-float / cube".into(),
            Command::ThresholdUp => "threshold +1".into(),
            Command::ThresholdDown => "threshold -1".into(),
            Command::ThresholdUpFast => "threshold +16".into(),
            Command::ThresholdDownFast => "threshold -16".into(),
            Command::AxisLight(k) => {
                format!("axis light {} on/off", AxisLight::ALL[k.min(5)].name())
            }
            Command::Shadows => "shadows of axis lights on/off".into(),
            Command::NextCut => "cut-away: none, corner, half x, half y, half z".into(),
            Command::CutShows => "cut faces show grey data / shaded surface".into(),
            Command::NextTime => "next time point".into(),
            Command::PreviousTime => "previous time point".into(),
            Command::Play => "play / pause the time series".into(),
            Command::WindowNarrower => "window narrower (x0.8 about its centre)".into(),
            Command::WindowWider => "window wider (x1.25)".into(),
            Command::LevelDown => "window level down (5% of its width)".into(),
            Command::LevelUp => "window level up".into(),
            Command::LightLeft => format!("light {LIGHT_STEP_DEGREES} degrees to the left"),
            Command::LightRight => format!("light {LIGHT_STEP_DEGREES} degrees to the right"),
            Command::LightUp => format!("light {LIGHT_STEP_DEGREES} degrees up"),
            Command::LightDown => format!("light {LIGHT_STEP_DEGREES} degrees down"),
            Command::NextBlend => "blend: surface, composite, mip, minip".into(),
            Command::NextPreset => "transfer function: the next preset (composite)".into(),
            Command::RampDown => format!("opacity ramp {RAMP_STEP} grey levels down"),
            Command::RampUp => format!("opacity ramp {RAMP_STEP} grey levels up"),
            Command::RampNarrower => "opacity ramp narrower (x0.8 about its middle)".into(),
            Command::RampWider => "opacity ramp wider (x1.25)".into(),
            Command::ZoomIn => "zoom in (also the wheel)".into(),
            Command::ZoomOut => "zoom out".into(),
            Command::Reset => "reset the view".into(),
            Command::Help => "this help".into(),
            Command::Quit => "quit (also Escape)".into(),
        }
    }

    /// The command a key name stands for.
    pub fn from_key(name: &str) -> Option<Command> {
        let name = name.to_ascii_lowercase();
        match name.as_str() {
            "escape" => return Some(Command::Quit),
            "=" => return Some(Command::ZoomIn),
            _ => {}
        }
        Command::ALL.into_iter().find(|c| c.key() == name)
    }
}

/// One thing the user (or a script) does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Action {
    /// Mouse moved this many pixels with the button held.
    Drag {
        dx: f64,
        dy: f64,
    },
    /// Wheel turned this many notches (positive: zoom in).
    Wheel(f64),
    Key(Command),
    /// The window's drawable area is now this size.
    Resize([usize; 2]),
}

/// The cut-away presets of the `c` key.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CutPreset {
    None,
    /// The octant of the volume at its origin corner.
    Corner,
    /// The half with x above the middle.
    HalfX,
    HalfY,
    HalfZ,
}

impl CutPreset {
    fn next(self) -> Self {
        match self {
            CutPreset::None => CutPreset::Corner,
            CutPreset::Corner => CutPreset::HalfX,
            CutPreset::HalfX => CutPreset::HalfY,
            CutPreset::HalfY => CutPreset::HalfZ,
            CutPreset::HalfZ => CutPreset::None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            CutPreset::None => "none",
            CutPreset::Corner => "corner",
            CutPreset::HalfX => "half x",
            CutPreset::HalfY => "half y",
            CutPreset::HalfZ => "half z",
        }
    }

    /// The cut in voxel indices of a volume of `dims`.
    pub fn cut(self, dims: [usize; 3]) -> Option<Cut> {
        let mid = dims.map(|d| (d as f64 - 1.0) / 2.0);
        let half = |axis: usize| {
            let mut normal = [0.0; 3];
            normal[axis] = 1.0;
            Cut::HalfSpace {
                normal,
                offset: mid[axis],
            }
        };
        match self {
            CutPreset::None => None,
            CutPreset::Corner => Some(Cut::Box {
                min: [-1.0; 3],
                max: mid,
            }),
            CutPreset::HalfX => Some(half(0)),
            CutPreset::HalfY => Some(half(1)),
            CutPreset::HalfZ => Some(half(2)),
        }
    }
}

/// Everything the viewer varies; the rest of the frame comes from the
/// command line's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct ViewState {
    /// The settings the viewer started from (`r` returns here).
    pub initial: RenderSettings,
    pub settings: RenderSettings,
    /// Zoom relative to the fitted view, or to `--zoom` when given.
    pub zoom_factor: f64,
    pub cut: CutPreset,
    pub time_point: usize,
    pub time_points: usize,
    pub playing: bool,
    pub show_help: bool,
    pub quit: bool,
    /// The window LO:HI the volume is read with, in the file's units
    /// (`None`: a generated volume, no window to move).
    pub window: Option<[f64; 2]>,
    pub initial_window: Option<[f64; 2]>,
    /// The light's azimuth (positive: right) and elevation (positive: up)
    /// in degrees, in the picture's terms, once a light key was pressed.
    pub light_angles: Option<[f64; 2]>,
    /// The transfer function composite frames use (kept while the blend
    /// is another), and the preset it came from, if any.
    pub compositing: Compositing,
    pub preset: Option<usize>,
    dims: [usize; 3],
}

impl ViewState {
    pub fn new(
        initial: RenderSettings,
        dims: [usize; 3],
        time_point: usize,
        time_points: usize,
    ) -> Self {
        ViewState {
            initial,
            settings: initial,
            zoom_factor: 1.0,
            cut: CutPreset::None,
            time_point,
            time_points: time_points.max(1),
            playing: false,
            show_help: false,
            quit: false,
            window: None,
            initial_window: None,
            light_angles: None,
            compositing: match initial.blend {
                Blend::Composite(c) => c,
                // The front ends' composite: pre-integrated, as `--integration`'s default.
                _ => Compositing {
                    integration: Integration::PreIntegrated,
                    ..Compositing::default()
                },
            },
            preset: None,
            dims,
        }
    }

    /// Apply one action. Returns whether the rendering changes (a new frame is needed).
    pub fn apply(&mut self, action: Action) -> bool {
        let s = &mut self.settings;
        match action {
            Action::Drag { dx, dy } => {
                s.rotation_degrees[1] =
                    wrap_degrees(s.rotation_degrees[1] + dx * DEGREES_PER_PIXEL);
                s.rotation_degrees[0] =
                    wrap_degrees(s.rotation_degrees[0] - dy * DEGREES_PER_PIXEL);
                dx != 0.0 || dy != 0.0
            }
            Action::Wheel(notches) => self.zoom_by(ZOOM_PER_NOTCH.powf(notches)),
            Action::Resize([w, h]) => {
                let size = [
                    w.clamp(1, volshade_core::render::MAX_IMAGE_EDGE),
                    h.clamp(1, volshade_core::render::MAX_IMAGE_EDGE),
                ];
                let changed = s.image_size != size;
                s.image_size = size;
                changed
            }
            Action::Key(command) => self.command(command),
        }
    }

    fn zoom_by(&mut self, factor: f64) -> bool {
        let (low, high) = ZOOM_FACTOR_RANGE;
        let z = (self.zoom_factor * factor).clamp(low, high);
        let changed = z != self.zoom_factor;
        self.zoom_factor = z;
        changed
    }

    fn command(&mut self, command: Command) -> bool {
        let index = self.index();
        let s = &mut self.settings;
        match command {
            Command::NextEstimator => {
                let all = GradientEstimator::ALL;
                let k = all.iter().position(|&e| e == s.estimator).unwrap_or(0);
                s.estimator = all[(k + 1) % all.len()];
            }
            Command::NextTable => {
                let current = match s.shading {
                    Shading::Table { bits, .. } => bits,
                    _ => 0,
                };
                let k = TABLE_CYCLE.iter().position(|&b| b == current).unwrap_or(0);
                let next = TABLE_CYCLE[(k + 1) % TABLE_CYCLE.len()];
                s.shading = if next == 0 {
                    Shading::DoublePrecision
                } else {
                    Shading::Table { bits: next, index }
                };
            }
            Command::NextIndex => match &mut s.shading {
                Shading::Table { index, .. } => {
                    *index = match index {
                        TableIndex::MostSignificantBits => TableIndex::BlockFloatingPoint,
                        TableIndex::BlockFloatingPoint => TableIndex::CubeMap,
                        TableIndex::CubeMap => TableIndex::MostSignificantBits,
                    }
                }
                _ => return false,
            },
            Command::ThresholdUp => s.threshold = s.threshold.saturating_add(1),
            Command::ThresholdDown => s.threshold = s.threshold.saturating_sub(1).max(1),
            Command::ThresholdUpFast => s.threshold = s.threshold.saturating_add(16),
            Command::ThresholdDownFast => s.threshold = s.threshold.saturating_sub(16).max(1),
            Command::AxisLight(k) => {
                s.axis_lights.mask ^= 1 << k.min(5);
            }
            Command::Shadows => s.axis_lights.shadows = !s.axis_lights.shadows,
            Command::NextCut => {
                self.cut = self.cut.next();
                let shows = s.cut_away.shows;
                let floor = s.cut_away.grey_floor;
                s.cut_away = CutAway {
                    grey_floor: floor,
                    ..CutAway::new(self.cut.cut(self.dims).as_slice(), shows).unwrap_or_default()
                };
            }
            Command::CutShows => {
                s.cut_away.shows = match s.cut_away.shows {
                    CutShows::Grey => CutShows::Surface,
                    CutShows::Surface => CutShows::Grey,
                };
            }
            Command::NextTime | Command::PreviousTime => {
                if self.time_points < 2 {
                    return false;
                }
                let n = self.time_points;
                self.time_point = match command {
                    Command::NextTime => (self.time_point + 1) % n,
                    _ => (self.time_point + n - 1) % n,
                };
            }
            Command::Play => {
                self.playing = !self.playing && self.time_points > 1;
                return false;
            }
            Command::WindowNarrower
            | Command::WindowWider
            | Command::LevelDown
            | Command::LevelUp => {
                let Some([low, high]) = self.window else {
                    return false;
                };
                let (centre, width) = ((low + high) / 2.0, high - low);
                let (centre, width) = match command {
                    Command::WindowNarrower => (centre, width * WINDOW_STEP),
                    Command::WindowWider => (centre, width / WINDOW_STEP),
                    Command::LevelDown => (centre - 0.05 * width, width),
                    _ => (centre + 0.05 * width, width),
                };
                let window = [centre - width / 2.0, centre + width / 2.0];
                if !(window[0].is_finite() && window[1].is_finite() && window[1] > window[0]) {
                    return false;
                }
                self.window = Some(window);
            }
            Command::LightLeft | Command::LightRight | Command::LightUp | Command::LightDown => {
                let [azimuth, elevation] = self
                    .light_angles
                    .unwrap_or_else(|| light_angles(self.initial.light));
                let step = LIGHT_STEP_DEGREES;
                let angles = match command {
                    Command::LightLeft => [wrap_degrees(azimuth - step), elevation],
                    Command::LightRight => [wrap_degrees(azimuth + step), elevation],
                    Command::LightUp => [azimuth, (elevation + step).min(90.0)],
                    _ => [azimuth, (elevation - step).max(-90.0)],
                };
                self.light_angles = Some(angles);
                s.light = Light::View(light_from_angles(angles));
            }
            Command::NextBlend => {
                let colour = s.blend.colour().copied().unwrap_or_default();
                // Surface, composite, then every projection in turn.
                let first = Reduction::ALL[0];
                s.blend = match s.blend {
                    Blend::Surface => Blend::Composite(self.compositing),
                    Blend::Composite(c) => Blend::Projection(first, c.transfer.colour),
                    Blend::Projection(r, _) => {
                        let next = Reduction::ALL.iter().position(|&q| q == r).map(|k| k + 1);
                        match next.and_then(|k| Reduction::ALL.get(k)) {
                            Some(&n) => Blend::Projection(n, colour),
                            None => Blend::Surface,
                        }
                    }
                };
            }
            Command::NextPreset => {
                let k = self.preset.map_or(0, |k| (k + 1) % PRESETS.len());
                let Ok(transfer) = TransferFunction::preset(PRESETS[k].0) else {
                    return false;
                };
                self.preset = Some(k);
                self.compositing.transfer = transfer;
                s.blend = Blend::Composite(self.compositing);
            }
            Command::RampDown | Command::RampUp | Command::RampNarrower | Command::RampWider => {
                let Blend::Composite(c) = &mut s.blend else {
                    return false;
                };
                let points = c.transfer.opacity.points();
                let (first, last) = (points[0].0, points[points.len() - 1].0);
                let middle = (first + last) / 2.0;
                let moved: Vec<(f32, f32)> = points
                    .iter()
                    .map(|&(x, a)| {
                        let x = match command {
                            Command::RampDown => x - RAMP_STEP,
                            Command::RampUp => x + RAMP_STEP,
                            Command::RampNarrower => middle + (x - middle) * 0.8,
                            _ => middle + (x - middle) * 1.25,
                        };
                        (x.clamp(0.0, 255.0), a)
                    })
                    .collect();
                let Ok(ramp) = Ramp::new(&moved) else {
                    return false;
                };
                if ramp == c.transfer.opacity {
                    return false;
                }
                c.transfer.opacity = ramp;
                self.compositing = *c;
            }
            Command::ZoomIn => return self.zoom_by(ZOOM_PER_NOTCH),
            Command::ZoomOut => return self.zoom_by(1.0 / ZOOM_PER_NOTCH),
            Command::Reset => {
                let size = s.image_size;
                *s = self.initial;
                s.image_size = size;
                self.zoom_factor = 1.0;
                self.cut = CutPreset::None;
                self.window = self.initial_window;
                self.light_angles = None;
                self.compositing = match self.initial.blend {
                    Blend::Composite(c) => c,
                    _ => Compositing::default(),
                };
                self.preset = None;
            }
            Command::Help => {
                self.show_help = !self.show_help;
                return false;
            }
            Command::Quit => {
                self.quit = true;
                return false;
            }
        }
        true
    }

    fn index(&self) -> TableIndex {
        match (self.settings.shading, self.initial.shading) {
            (Shading::Table { index, .. }, _) | (_, Shading::Table { index, .. }) => index,
            _ => TableIndex::BlockFloatingPoint,
        }
    }

    /// The settings line shown on screen and in the title.
    pub fn summary(&self) -> String {
        let s = &self.settings;
        let table = match s.shading {
            Shading::Table { bits, index } => format!("{}-bit {}", 3 * bits, index.name()),
            Shading::DoublePrecision => "no table".into(),
            Shading::ExactNormals(_) => "exact normals".into(),
        };
        let [rx, ry, rz] = s.rotation_degrees;
        let mut line = format!(
            "{} | {table} | threshold {} | rotate {rx:.0},{ry:.0},{rz:.0} | zoom x{:.2}",
            s.estimator.name(),
            s.threshold,
            self.zoom_factor
        );
        if s.blend != Blend::Surface {
            line += &format!(" | {}", s.blend.name());
            if let Some(k) = self.preset {
                line += &format!(" {}", PRESETS[k].0);
            }
        }
        if let Some([low, high]) = self.window {
            line += &format!(" | window {low:.0}:{high:.0}");
        }
        if let Some([azimuth, elevation]) = self.light_angles {
            line += &format!(" | light {azimuth:.0},{elevation:.0}");
        }
        if s.axis_lights.is_active() {
            let names: Vec<&str> = s.axis_lights.lights().map(|l| l.name()).collect();
            line += &format!(" | lights {}", names.join(","));
            if s.axis_lights.shadows {
                line += " shadows";
            }
        }
        if self.cut != CutPreset::None {
            let shows = match s.cut_away.shows {
                CutShows::Grey => "grey",
                CutShows::Surface => "surface",
            };
            line += &format!(" | cut {} ({shows})", self.cut.name());
        }
        if self.time_points > 1 {
            line += &format!(" | t {}/{}", self.time_point, self.time_points - 1);
            if self.playing {
                line += " playing";
            }
        }
        line
    }
}

/// Azimuth and elevation (degrees, picture's terms) of a view light; the
/// default light's for a light fixed to the volume.
fn light_angles(light: Light) -> [f64; 2] {
    let v = match light {
        Light::View(v) => v,
        Light::Volume(_) => DEFAULT_VIEW_LIGHT,
    };
    // View frame: x right, y down, depth away; the light is toward -depth.
    let azimuth = v[0].atan2(-v[2]).to_degrees();
    let elevation = (-v[1]).atan2(v[0].hypot(v[2])).to_degrees();
    [azimuth, elevation]
}

/// The view-frame direction toward a light at these angles.
pub fn light_from_angles([azimuth, elevation]: [f64; 2]) -> [f64; 3] {
    let (a, e) = (azimuth.to_radians(), elevation.to_radians());
    [a.sin() * e.cos(), -e.sin(), -a.cos() * e.cos()]
}

fn wrap_degrees(d: f64) -> f64 {
    let w = d.rem_euclid(360.0);
    if w > 180.0 {
        w - 360.0
    } else {
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> ViewState {
        ViewState::new(RenderSettings::default(), [64, 64, 64], 0, 3)
    }

    #[test]
    fn a_drag_turns_by_half_a_degree_a_pixel() {
        let mut v = state();
        assert!(v.apply(Action::Drag {
            dx: 100.0,
            dy: -20.0
        }));
        assert_eq!(v.settings.rotation_degrees, [10.0, 50.0, 0.0]);
        // Wrapped into -180..=180.
        v.apply(Action::Drag { dx: 300.0, dy: 0.0 });
        assert_eq!(v.settings.rotation_degrees[1], -160.0);
        assert!(!v.apply(Action::Drag { dx: 0.0, dy: 0.0 }));
    }

    #[test]
    fn window_keys_narrow_widen_and_move_the_window_and_reset_restores_it() {
        let mut v = state();
        assert!(
            !v.apply(Action::Key(Command::WindowNarrower)),
            "no window on a generated volume"
        );
        v.window = Some([-200.0, 200.0]);
        v.initial_window = v.window;
        assert!(v.apply(Action::Key(Command::WindowNarrower)));
        assert_eq!(v.window, Some([-160.0, 160.0]));
        v.apply(Action::Key(Command::WindowWider));
        let [low, high] = v.window.unwrap();
        assert!((low + 200.0).abs() < 1e-9 && (high - 200.0).abs() < 1e-9);
        v.apply(Action::Key(Command::LevelUp));
        let [low, high] = v.window.unwrap();
        assert!((low + 180.0).abs() < 1e-9 && (high - 220.0).abs() < 1e-9);
        assert!(v.summary().contains("window -180:220"), "{}", v.summary());
        v.apply(Action::Key(Command::Reset));
        assert_eq!(v.window, Some([-200.0, 200.0]));
    }

    #[test]
    fn light_keys_turn_the_view_light_from_the_default() {
        let mut v = state();
        // The default light, as angles: left of and above the viewer.
        let [azimuth, elevation] = light_angles(v.settings.light);
        assert!(azimuth < -20.0 && elevation > 20.0, "{azimuth} {elevation}");
        let back = light_from_angles([azimuth, elevation]);
        let d = DEFAULT_VIEW_LIGHT;
        let length = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        assert!((0..3).all(|k| (back[k] - d[k] / length).abs() < 1e-12));
        assert!(v.apply(Action::Key(Command::LightRight)));
        assert!(v.apply(Action::Key(Command::LightRight)));
        assert!(v.apply(Action::Key(Command::LightDown)));
        let [a, e] = v.light_angles.unwrap();
        assert!((a - (azimuth + 30.0)).abs() < 1e-9 && (e - (elevation - 15.0)).abs() < 1e-9);
        match v.settings.light {
            Light::View(l) => {
                assert!(l[0] > 0.0 && l[2] < 0.0, "now right of the viewer: {l:?}")
            }
            other => panic!("{other:?}"),
        }
        for _ in 0..10 {
            v.apply(Action::Key(Command::LightUp));
        }
        assert_eq!(v.light_angles.unwrap()[1], 90.0, "elevation stops overhead");
        v.apply(Action::Key(Command::Reset));
        assert_eq!(v.settings.light, Light::default());
        assert_eq!(v.light_angles, None);
    }

    #[test]
    fn blend_preset_and_ramp_keys() {
        let mut v = state();
        assert!(
            !v.apply(Action::Key(Command::RampUp)),
            "no ramp on a surface"
        );
        assert!(v.apply(Action::Key(Command::NextBlend)));
        assert_eq!(v.settings.blend.name(), "composite");
        let before = match v.settings.blend {
            Blend::Composite(c) => c.transfer.opacity,
            _ => unreachable!(),
        };
        assert!(v.apply(Action::Key(Command::RampUp)));
        let Blend::Composite(c) = v.settings.blend else {
            unreachable!()
        };
        let moved: Vec<f32> = c.transfer.opacity.points().iter().map(|p| p.0).collect();
        let was: Vec<f32> = before.points().iter().map(|p| p.0).collect();
        assert_eq!(
            moved,
            was.iter()
                .map(|x| (x + RAMP_STEP).min(255.0))
                .collect::<Vec<_>>()
        );
        v.apply(Action::Key(Command::RampNarrower));
        assert!(v.summary().contains("composite"), "{}", v.summary());
        // Every projection in the core's order, then surface.
        for reduction in Reduction::ALL {
            v.apply(Action::Key(Command::NextBlend));
            assert_eq!(v.settings.blend.name(), reduction.name());
        }
        assert_eq!(Reduction::ALL[0].name(), "mip");
        v.apply(Action::Key(Command::NextBlend));
        assert_eq!(v.settings.blend, Blend::Surface);
        // Back to composite: the moved ramp is kept.
        v.apply(Action::Key(Command::NextBlend));
        let Blend::Composite(again) = v.settings.blend else {
            unreachable!()
        };
        assert_eq!(again.transfer.opacity, v.compositing.transfer.opacity);
        assert!(v.apply(Action::Key(Command::NextPreset)));
        let Blend::Composite(p) = v.settings.blend else {
            unreachable!()
        };
        assert_eq!(p.transfer, TransferFunction::preset(PRESETS[0].0).unwrap());
        assert!(v.summary().contains(PRESETS[0].0));
        v.apply(Action::Key(Command::Reset));
        assert_eq!(v.settings.blend, Blend::Surface);
    }

    #[test]
    fn every_key_has_a_name_that_maps_back() {
        for c in Command::ALL {
            assert_eq!(Command::from_key(c.key()), Some(c), "{c:?}");
            assert!(!c.help().is_empty());
        }
        assert_eq!(Command::from_key("Escape"), Some(Command::Quit));
        assert_eq!(Command::from_key("nonsense"), None);
    }

    #[test]
    fn keys_cycle_estimator_table_index_and_wrap() {
        let mut v = state();
        let mut seen = vec![v.settings.estimator];
        let all = GradientEstimator::ALL.len();
        for _ in 0..all {
            v.apply(Action::Key(Command::NextEstimator));
            seen.push(v.settings.estimator);
        }
        // From the default (farid5) through every named estimator and back.
        assert_eq!(seen[0], GradientEstimator::Farid5);
        assert_eq!(
            &seen[1..4],
            &[
                GradientEstimator::Gaussian5 {
                    sigma_hundredths: 100
                },
                GradientEstimator::Central,
                GradientEstimator::Cubic,
            ]
        );
        let mut distinct = seen[..all].to_vec();
        distinct.sort_by_key(|e| e.name());
        distinct.dedup();
        assert_eq!(distinct.len(), all);
        assert_eq!(seen[all], seen[0]);
        // Default table 7 bits: next 8, then none, then 3.
        v.apply(Action::Key(Command::NextTable));
        assert!(matches!(v.settings.shading, Shading::Table { bits: 8, .. }));
        v.apply(Action::Key(Command::NextTable));
        assert_eq!(v.settings.shading, Shading::DoublePrecision);
        assert!(
            !v.apply(Action::Key(Command::NextIndex)),
            "no index without a table"
        );
        v.apply(Action::Key(Command::NextTable));
        // The table comes back with the default index, the cube map; then
        // the paper's, then block-float.
        for index in [
            TableIndex::CubeMap,
            TableIndex::MostSignificantBits,
            TableIndex::BlockFloatingPoint,
            TableIndex::CubeMap,
        ] {
            assert_eq!(v.settings.shading, Shading::Table { bits: 3, index });
            v.apply(Action::Key(Command::NextIndex));
        }
    }

    #[test]
    fn threshold_lights_cuts_time_and_reset() {
        let mut v = state();
        v.apply(Action::Key(Command::ThresholdUpFast));
        v.apply(Action::Key(Command::ThresholdDown));
        assert_eq!(v.settings.threshold, 128 + 16 - 1);
        for _ in 0..20 {
            v.apply(Action::Key(Command::ThresholdDownFast));
        }
        assert_eq!(v.settings.threshold, 1, "never 0: everything opaque");
        v.apply(Action::Key(Command::AxisLight(4)));
        v.apply(Action::Key(Command::Shadows));
        assert!(v.settings.axis_lights.is_active() && v.settings.axis_lights.shadows);
        assert!(v.summary().contains("lights +z shadows"), "{}", v.summary());
        v.apply(Action::Key(Command::NextCut));
        assert!(v.settings.cut_away.is_active());
        assert!(v.settings.cut_away.removes(0, 0, 0) && !v.settings.cut_away.removes(63, 63, 63));
        v.apply(Action::Key(Command::PreviousTime));
        assert_eq!(v.time_point, 2);
        v.apply(Action::Key(Command::Play));
        assert!(v.playing);
        v.apply(Action::Wheel(2.0));
        assert!((v.zoom_factor - 1.21).abs() < 1e-12);
        v.apply(Action::Resize([300, 200]));
        v.apply(Action::Key(Command::Reset));
        assert_eq!(
            v.settings,
            RenderSettings {
                image_size: [300, 200],
                ..v.initial
            }
        );
        assert_eq!((v.zoom_factor, v.cut), (1.0, CutPreset::None));
    }

    #[test]
    fn zoom_is_bounded() {
        let mut v = state();
        v.apply(Action::Wheel(1000.0));
        assert_eq!(v.zoom_factor, ZOOM_FACTOR_RANGE.1);
        assert!(!v.apply(Action::Wheel(1.0)));
    }
}
