//! A page's view as `render` flags, and its frame: the bytes `volshade
//! render` writes for those flags.
//!
//! The base flags are the ones `volshade serve` was given; a request adds
//! flags from [`PAGE_FLAGS`] (later ones win, as on a command line). The
//! input is read once per distinct way of reading it (a CT preset carries
//! its window) and kept; the static mode is prepared when a view rests and
//! reused while its classification serves the next views.

use anyhow::{bail, Result};
use clap::Parser;
use std::sync::{Arc, Mutex};
use volshade_core::render::{render, RenderSettings};
use volshade_core::StaticVolume;
use volshade_settings::flags::{one_line, FileArgs, RenderFlags};
use volshade_settings::input::{self, Input};

/// The flags a page may set, each with a value (`shadows` takes `on` or
/// `off`). Anything else in a request is malformed.
pub const PAGE_FLAGS: [&str; 21] = [
    "rotate",
    "zoom",
    "pan",
    "size",
    "blend",
    "preset",
    "opacity",
    "colour",
    "opacity-gradient",
    "threshold",
    "estimator",
    "window",
    "time",
    "axis-lights",
    "shadows",
    "cut",
    "light",
    "surface",
    "integration",
    "background",
    "view",
];

/// The longest value of one flag, and the largest image side, a page may ask.
pub const MAX_VALUE_BYTES: usize = 1024;
pub const MAX_SIDE: usize = 2048;

/// Every flag a frame is rendered with.
#[derive(Parser, Debug, Clone)]
#[command(name = "volshade", no_binary_name = true, args_override_self = true)]
pub struct FrameFlags {
    #[command(flatten)]
    pub file: FileArgs,
    #[command(flatten)]
    pub render: RenderFlags,
}

impl FrameFlags {
    pub fn parse(flags: &[String]) -> Result<Self> {
        let parsed = FrameFlags::try_parse_from(flags).map_err(|e| {
            let line = one_line(&e.render().to_string());
            anyhow::anyhow!("{}", line.trim_start_matches("error: "))
        })?;
        volshade_settings::settings::check_flags(&parsed.render)?;
        let [w, h] = parsed.render.size;
        if w > MAX_SIDE || h > MAX_SIDE {
            bail!("--size: {w}x{h}; a page's frames are at most {MAX_SIDE} pixels a side");
        }
        Ok(parsed)
    }
}

/// A page's request as command-line flags: `(flag, value)` pairs from
/// [`PAGE_FLAGS`], in order.
pub fn request_flags(pairs: &[(String, String)]) -> Result<Vec<String>, String> {
    let mut flags = Vec::new();
    for (name, value) in pairs {
        if !PAGE_FLAGS.contains(&name.as_str()) {
            return Err(format!(
                "'{}' is not a flag the page sets",
                name.chars().take(40).collect::<String>()
            ));
        }
        if value.len() > MAX_VALUE_BYTES {
            return Err(format!("--{name}: longer than {MAX_VALUE_BYTES} bytes"));
        }
        match (name.as_str(), value.as_str()) {
            ("shadows", "on") => flags.push("--shadows".into()),
            ("shadows", "off") => {}
            ("shadows", v) => return Err(format!("--shadows: '{v}' is not on or off")),
            (_, v) => flags.push(format!("--{name}={v}")),
        }
    }
    Ok(flags)
}

/// A rendered frame: its PNG bytes, and how to write the same bytes.
pub struct Rendered {
    pub png: Vec<u8>,
    pub width: usize,
    pub height: usize,
    /// The frame's milliseconds in the library (render and encode).
    pub ms: f64,
    /// Whether the static mode drew it.
    pub prepared: bool,
    /// Pixels per voxel of the finest spacing (what `--zoom` sets).
    pub zoom: f64,
}

/// What stays between frames: the inputs read, the static mode prepared.
pub struct Frames {
    spec: Option<String>,
    base: Vec<String>,
    threads: usize,
    inputs: Mutex<Vec<(String, Arc<Input>)>>,
    prepared: Mutex<Option<(String, Arc<StaticVolume>)>>,
    time_points: std::sync::atomic::AtomicUsize,
    /// The first view's rotation (the base's `--view` or `--rotate`).
    rotate: [f64; 3],
}

/// Inputs kept (distinct windows or time points).
const INPUTS_KEPT: usize = 3;

impl Frames {
    /// Check the base flags and read the input once, so that a bad flag or
    /// file is refused before the server starts.
    pub fn new(spec: Option<String>, base: Vec<String>, threads: usize) -> Result<Frames> {
        // A named view is the page's first rotation (the page turns it
        // with `--rotate`, which `--view` excludes).
        let view = FrameFlags::parse(&base)?.render.view;
        let mut kept = Vec::new();
        let mut words = base.into_iter();
        while let Some(w) = words.next() {
            if w == "--view" {
                words.next();
            } else if !w.starts_with("--view=") {
                kept.push(w);
            }
        }
        let parsed = FrameFlags::parse(&kept)?;
        let rotate = view.unwrap_or(parsed.render.rotate);
        let frames = Frames {
            rotate,
            spec,
            base: kept,
            threads,
            inputs: Mutex::new(Vec::new()),
            prepared: Mutex::new(None),
            time_points: std::sync::atomic::AtomicUsize::new(1),
        };
        let flags = frames.flags(&[])?;
        frames.input(&flags)?;
        Ok(frames)
    }

    /// The base flags, then the request's.
    fn flags(&self, request: &[String]) -> Result<FrameFlags> {
        let all: Vec<String> = self.base.iter().chain(request).cloned().collect();
        FrameFlags::parse(&all)
    }

    /// The `volshade render` command that writes a request's frame.
    pub fn command(&self, request: &[String]) -> String {
        let mut words = vec!["volshade".to_string(), "render".to_string()];
        words.extend(self.spec.iter().cloned());
        words.extend(self.base.iter().cloned());
        words.extend(request.iter().cloned());
        words.push("-o".into());
        words.push("frame.png".into());
        words
            .iter()
            .map(|w| shell_word(w))
            .collect::<Vec<_>>()
            .join(" ")
    }

    fn input(&self, flags: &FrameFlags) -> Result<(String, Arc<Input>)> {
        let file = volshade_settings::settings::file_args_for(&flags.render.blend, &flags.file);
        let key = format!("{file:?}");
        let mut inputs = self.inputs.lock().expect("inputs");
        if let Some((_, input)) = inputs.iter().find(|(k, _)| *k == key) {
            return Ok((key, input.clone()));
        }
        let series = input::Series::load(self.spec.as_deref(), &file, self.threads)?;
        self.time_points
            .store(series.time_points(), std::sync::atomic::Ordering::Relaxed);
        let input = Arc::new(series.first);
        inputs.insert(0, (key.clone(), input.clone()));
        inputs.truncate(INPUTS_KEPT);
        Ok((key, input))
    }

    /// The grey-value histogram of the volume as the base flags read it.
    pub fn histogram(&self) -> Result<[u64; 256]> {
        let (_, input) = self.input(&self.flags(&[])?)?;
        Ok(input.volume.histogram())
    }

    /// The volume's dimensions and spacing, for the page.
    pub fn describe(&self) -> Result<serde_json::Value> {
        let flags = self.flags(&[])?;
        let (_, input) = self.input(&flags)?;
        Ok(serde_json::json!({
            "input": self.spec.clone().unwrap_or_else(|| "sphere".into()),
            "dims": input.volume.dims(),
            "spacing": input.volume.spacing(),
            "window": input.window,
            "time_points": self.time_points.load(std::sync::atomic::Ordering::Relaxed),
            "presets": volshade_core::transfer_function::PRESETS.map(|p| p.0),
            "colour_maps": volshade_core::transfer_function::COLOUR_MAPS.map(|m| m.0),
            "estimators": volshade_core::GradientEstimator::ALL.map(|e| e.name()),
            "base_flags": self.base,
            "rotate": self.rotate,
            // What the base flags set, which the page starts from (and
            // sends only when changed).
            "base": {
                "blend": flags.render.blend.blend.map(|b| b.name()),
                "preset": flags.render.blend.preset,
                "estimator": flags.render.estimator.name(),
            },
            "preset_opacity": volshade_core::transfer_function::PRESETS.map(|p| (p.0, p.1)),
        }))
    }

    /// One frame of a request; `rest`: the view rests (prepare the static
    /// mode if its classification does not serve it yet).
    pub fn render(&self, request: &[String], rest: bool) -> Result<Rendered> {
        let started = std::time::Instant::now();
        let flags = self.flags(request)?;
        let (key, input) = self.input(&flags)?;
        let settings = volshade_settings::settings::settings(&flags.render, &input, self.threads)?;
        let prepared = self.prepared_for(&key, &input, &settings, rest)?;
        let frame = match &prepared {
            Some(p) => p.render(&settings)?,
            None => render(&input.volume, &settings)?,
        };
        let image = &frame.image;
        let png = match &frame.colour {
            Some(rgb) => {
                let bytes: Vec<u8> = rgb.iter().flatten().copied().collect();
                volshade_formats::png::encode_to_vec(image.width, image.height, &bytes, true)
            }
            None => volshade_formats::png::encode_to_vec(
                image.width,
                image.height,
                &image.pixels,
                false,
            ),
        }
        .map_err(|e| anyhow::anyhow!("PNG: {e}"))?;
        Ok(Rendered {
            png,
            width: image.width,
            height: image.height,
            ms: started.elapsed().as_secs_f64() * 1e3,
            prepared: prepared.is_some(),
            zoom: frame.plan.scale
                * input
                    .volume
                    .spacing()
                    .iter()
                    .cloned()
                    .fold(f64::INFINITY, f64::min),
        })
    }

    /// The static mode serving `settings`, prepared now if the view rests.
    fn prepared_for(
        &self,
        key: &str,
        input: &Input,
        settings: &RenderSettings,
        rest: bool,
    ) -> Result<Option<Arc<StaticVolume>>> {
        {
            let prepared = self.prepared.lock().expect("prepared");
            if let Some((k, p)) = prepared.as_ref() {
                if k == key && p.serves(settings)? {
                    return Ok(Some(p.clone()));
                }
            }
        }
        if !rest {
            return Ok(None);
        }
        let Some(p) = StaticVolume::prepare(&input.volume, settings)? else {
            return Ok(None);
        };
        let p = Arc::new(p);
        *self.prepared.lock().expect("prepared") = Some((key.to_string(), p.clone()));
        Ok(Some(p))
    }
}

/// A word as a POSIX shell reads it back.
fn shell_word(w: &str) -> String {
    let plain = !w.is_empty()
        && w.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_=.,:/+@%".contains(c));
    if plain {
        w.to_string()
    } else {
        format!("'{}'", w.replace('\'', "'\\''"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_takes_only_the_pages_flags_and_bounded_values() {
        let pair = |a: &str, b: &str| (a.to_string(), b.to_string());
        assert_eq!(
            request_flags(&[pair("rotate", "10,20,0"), pair("shadows", "on")]).unwrap(),
            vec!["--rotate=10,20,0".to_string(), "--shadows".into()]
        );
        assert!(request_flags(&[pair("raw-dims", "1,1,1")]).is_err());
        assert!(request_flags(&[pair("output", "/etc/passwd")]).is_err());
        assert!(request_flags(&[pair("zoom", &"9".repeat(2000))]).is_err());
        assert!(request_flags(&[pair("shadows", "maybe")]).is_err());
    }

    #[test]
    fn a_frame_is_the_png_render_writes_and_its_command_says_so() {
        let frames = Frames::new(
            Some("sphere:size=24".into()),
            vec!["--size=64x48".into()],
            1,
        )
        .unwrap();
        let request = vec!["--rotate=20,30,0".to_string()];
        let a = frames.render(&request, false).unwrap();
        let b = frames.render(&request, true).unwrap();
        assert_eq!((a.width, a.height), (64, 48));
        assert_eq!(a.png, b.png, "static mode and streaming give one frame");
        assert!(b.prepared);
        assert_eq!(
            frames.command(&request),
            "volshade render sphere:size=24 --size=64x48 --rotate=20,30,0 -o frame.png"
        );
        assert_eq!(shell_word("a b'c"), "'a b'\\''c'");
        assert!(frames.render(&["--zoom=0".into()], false).is_err());
        assert!(frames.render(&["--size=4000x10".into()], false).is_err());
    }
}
