//! The render thread: frames are made off the event thread, so the window
//! answers input while a frame is in the pipeline.
//!
//! The event thread posts requests into a one-slot mailbox; a new request
//! replaces one the render thread has not started, so stale frames are
//! dropped, never queued. Each request carries a generation number; the
//! finished frame goes back with it through the event loop's proxy, so the
//! event thread knows which state a frame shows.

use crate::view_state::ViewState;
use std::sync::{Arc, Condvar, Mutex};
use std::time::Instant;
use volshade_core::plane_interpolator::Interpolation;
use volshade_core::render::Blend;
use volshade_core::render::{plan, RenderSettings};
use volshade_core::transfer_function::Ramp;
use volshade_core::{GradientEstimator, StaticVolume, Volume};

/// Loads time point t of the input, windowed to grey values with the
/// window LO:HI in the file's units (`None`: the input's own window).
pub type VolumeLoader = Box<dyn Fn(usize, Option<[f64; 2]>) -> Result<Volume, String> + Send>;

/// What to render.
#[derive(Clone, Debug)]
pub struct Request {
    pub generation: u64,
    pub settings: RenderSettings,
    pub zoom_factor: f64,
    pub time_point: usize,
    /// The window the volume is read with (`None`: the input's own).
    pub window: Option<[f64; 2]>,
}

impl Request {
    pub fn from_state(state: &ViewState, generation: u64) -> Self {
        Request {
            generation,
            settings: state.settings,
            zoom_factor: state.zoom_factor,
            time_point: state.time_point,
            window: state.window,
        }
    }
}

/// A finished frame.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub generation: u64,
    pub width: usize,
    pub height: usize,
    /// Grey values, row by row (a colour frame's luminance).
    pub pixels: Vec<u8>,
    /// A colour frame's RGB, row by row.
    pub colour: Option<Vec<[u8; 3]>>,
    /// The settings exactly as rendered (zoom resolved), for `volshade render`.
    pub settings: RenderSettings,
    /// Pixels per voxel of the finest spacing, as `--zoom` takes it.
    pub zoom: f64,
    pub time_point: usize,
    pub window: Option<[f64; 2]>,
    pub milliseconds: f64,
}

/// What the render thread reports.
#[derive(Clone, Debug)]
pub enum Report {
    /// Boxed: a frame's settings are large beside a failure.
    Frame(Box<Rendered>),
    /// The request could not be rendered (for example a time point that does not load).
    Failed { generation: u64, reason: String },
}

#[derive(Default)]
struct Slot {
    request: Option<Request>,
    closed: bool,
}

/// The event thread's end of the mailbox.
#[derive(Clone)]
pub struct Mailbox {
    shared: Arc<(Mutex<Slot>, Condvar)>,
}

impl Mailbox {
    /// Post a request, replacing any the render thread has not taken yet.
    pub fn post(&self, request: Request) {
        let (slot, ready) = &*self.shared;
        if let Ok(mut s) = slot.lock() {
            s.request = Some(request);
            ready.notify_one();
        }
    }

    /// Ask the render thread to stop after its current frame.
    pub fn close(&self) {
        let (slot, ready) = &*self.shared;
        if let Ok(mut s) = slot.lock() {
            s.closed = true;
            ready.notify_one();
        }
    }

    fn take(&self) -> Option<Request> {
        let (slot, ready) = &*self.shared;
        let mut s = slot.lock().ok()?;
        loop {
            if s.closed {
                return None;
            }
            if let Some(r) = s.request.take() {
                return Some(r);
            }
            s = ready.wait(s).ok()?;
        }
    }
}

/// Start the render thread; `deliver` is called on it with each report.
pub fn spawn(
    first: Volume,
    first_time_point: usize,
    first_window: Option<[f64; 2]>,
    load: VolumeLoader,
    deliver: impl Fn(Report) + Send + 'static,
) -> (Mailbox, std::thread::JoinHandle<()>) {
    let mailbox = Mailbox {
        shared: Arc::new((Mutex::new(Slot::default()), Condvar::new())),
    };
    let inbox = mailbox.clone();
    let handle = std::thread::spawn(move || {
        let mut current = ((first_time_point, first_window), first);
        let mut still = StillVolume::default();
        while let Some(request) = inbox.take() {
            let report = (|| {
                let wanted = (request.time_point, request.window);
                if wanted != current.0 {
                    current = (wanted, load(request.time_point, request.window)?);
                }
                still
                    .render(&current.1, &request)
                    .map_err(|e| e.to_string())
            })();
            deliver(match report {
                Ok(frame) => Report::Frame(Box::new(frame)),
                Err(reason) => Report::Failed {
                    generation: request.generation,
                    reason,
                },
            });
        }
    });
    (mailbox, handle)
}

/// Static mode for the viewer: while the volume, threshold and estimator
/// stay the same from one frame to the next (turning, zooming, lights),
/// frames come from a `StaticVolume`, prepared on the second frame of
/// an unchanged volume (a single frame at a new threshold, or a time point
/// played past, streams: preparing would cost more than it saves). The
/// bytes are those of streaming either way.
type StillKey = (
    (usize, Option<[f64; 2]>),
    u8,
    GradientEstimator,
    Interpolation,
    Option<(Ramp, Option<Ramp>)>,
);

#[derive(Default)]
pub struct StillVolume {
    /// Volume (time point, window), threshold, estimator of the last
    /// frame, and how many frames in a row had them.
    last: Option<(StillKey, u32)>,
    /// The classification frames are drawn from, as
    /// [`StaticVolume::prepare`] chooses it for every front end (rebuilt
    /// when it no longer serves the frame).
    prepared: Option<StaticVolume>,
}

impl StillVolume {
    /// Render `request` of `volume` (time point `request.time_point`).
    pub fn render(
        &mut self,
        volume: &Volume,
        request: &Request,
    ) -> Result<Rendered, volshade_core::Error> {
        let s = &request.settings;
        let ramps = match &s.blend {
            Blend::Composite(c) => Some((c.transfer.opacity, c.transfer.gradient)),
            _ => None,
        };
        let key = (
            (request.time_point, request.window),
            s.threshold,
            s.estimator,
            s.interpolation,
            ramps,
        );
        let run = match self.last {
            Some((k, n)) if k == key => n + 1,
            _ => 1,
        };
        self.last = Some((key, run));
        let fresh = match &self.prepared {
            Some(p) => run > 1 && p.serves(s)?,
            None => false,
        };
        if !fresh {
            self.prepared = match run > 1 {
                true => StaticVolume::prepare(volume, s)?,
                false => None,
            };
        }
        render_request(volume, request, self.prepared.as_ref())
    }

    /// Whether the last frame came from a classified volume.
    pub fn is_static(&self) -> bool {
        self.prepared.is_some()
    }
}

/// Render one request: resolve the zoom factor against the fitted (or
/// given) zoom, then run the pipeline (static mode when `prepared`, a
/// classification of `volume`, is given).
pub fn render_request(
    volume: &Volume,
    request: &Request,
    prepared: Option<&StaticVolume>,
) -> Result<Rendered, volshade_core::Error> {
    let started = Instant::now();
    let mut settings = request.settings;
    let finest = volume
        .spacing()
        .iter()
        .cloned()
        .fold(f64::INFINITY, f64::min);
    let base_zoom = plan(volume, &settings)?.scale * finest;
    let zoom = (base_zoom * request.zoom_factor).clamp(
        volshade_core::render::MIN_ZOOM,
        volshade_core::render::MAX_ZOOM,
    );
    if request.zoom_factor != 1.0 {
        settings.zoom = Some(zoom);
    }
    let frame = match prepared {
        Some(p) => p.render(&settings)?,
        None => volshade_core::render(volume, &settings)?,
    };
    Ok(Rendered {
        generation: request.generation,
        width: frame.image.width,
        height: frame.image.height,
        pixels: frame.image.pixels,
        colour: frame.colour,
        settings,
        zoom,
        time_point: request.time_point,
        window: request.window,
        milliseconds: started.elapsed().as_secs_f64() * 1e3,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::mpsc;

    fn sphere() -> Volume {
        volshade_core::GeneratedVolume::parse("sphere:size=24,radius=9,supersample=2")
            .unwrap()
            .voxelise(1)
            .unwrap()
    }

    #[test]
    fn frames_match_the_library_and_stale_requests_are_dropped() {
        let (sender, reports) = mpsc::channel();
        let (mailbox, handle) = spawn(sphere(), 0, None, Box::new(|_, _| Ok(sphere())), move |r| {
            let _ = sender.send(r);
        });
        let base = RenderSettings {
            image_size: [64, 48],
            ..RenderSettings::default()
        };
        // Three posts in a row: the render thread may take the first, but
        // whatever it takes last is the newest.
        for generation in 1..=3 {
            let mut settings = base;
            settings.rotation_degrees[1] = 10.0 * generation as f64;
            mailbox.post(Request {
                generation,
                settings,
                zoom_factor: 1.0,
                time_point: 0,
                window: None,
            });
        }
        let mut last = None;
        while last.as_ref().is_none_or(|f: &Rendered| f.generation != 3) {
            match reports.recv().unwrap() {
                Report::Frame(f) => last = Some(*f),
                Report::Failed { reason, .. } => panic!("{reason}"),
            }
        }
        mailbox.close();
        handle.join().unwrap();
        let frame = last.unwrap();
        let expected = volshade_core::render(&sphere(), &frame.settings).unwrap();
        assert_eq!(frame.settings.rotation_degrees[1], 30.0);
        assert_eq!((frame.width, frame.height), (64, 48));
        assert_eq!(frame.pixels, expected.image.pixels);
    }

    #[test]
    fn a_time_point_that_fails_to_load_is_reported_not_fatal() {
        let (sender, reports) = mpsc::channel();
        let (mailbox, handle) = spawn(
            sphere(),
            0,
            None,
            Box::new(|t, _| Err(format!("time point {t} unreadable"))),
            move |r| {
                let _ = sender.send(r);
            },
        );
        mailbox.post(Request {
            generation: 7,
            settings: RenderSettings {
                image_size: [32, 32],
                ..RenderSettings::default()
            },
            zoom_factor: 2.0,
            time_point: 1,
            window: None,
        });
        match reports.recv().unwrap() {
            Report::Failed { generation, reason } => {
                assert_eq!(generation, 7);
                assert!(reason.contains("time point 1"));
            }
            Report::Frame(_) => panic!("expected a failure"),
        }
        mailbox.close();
        handle.join().unwrap();
    }

    #[test]
    fn a_zoom_factor_scales_the_fitted_zoom() {
        let volume = sphere();
        let settings = RenderSettings {
            image_size: [64, 64],
            ..RenderSettings::default()
        };
        let fitted = render_request(
            &volume,
            &Request {
                generation: 0,
                settings,
                zoom_factor: 1.0,
                time_point: 0,
                window: None,
            },
            None,
        )
        .unwrap();
        let doubled = render_request(
            &volume,
            &Request {
                generation: 0,
                settings,
                zoom_factor: 2.0,
                time_point: 0,
                window: None,
            },
            None,
        )
        .unwrap();
        assert!((doubled.zoom / fitted.zoom - 2.0).abs() < 1e-12);
        assert_eq!(fitted.settings.zoom, None);
        let covered = |f: &Rendered| f.pixels.iter().filter(|&&p| p > 0).count();
        assert!(
            covered(&doubled) > 3 * covered(&fitted),
            "{} vs {}",
            covered(&doubled),
            covered(&fitted)
        );
    }

    #[test]
    fn a_still_volume_turns_in_static_mode_with_the_bytes_of_streaming() {
        let volume = sphere();
        let mut still = StillVolume::default();
        let mut modes = Vec::new();
        for (k, threshold) in [128u8, 128, 128, 100, 100, 100].into_iter().enumerate() {
            let request = Request {
                generation: k as u64,
                settings: RenderSettings {
                    image_size: [72, 60],
                    threshold,
                    rotation_degrees: [10.0 * k as f64, 25.0 + 7.0 * k as f64, 3.0],
                    threads: 2,
                    ..RenderSettings::default()
                },
                zoom_factor: 1.0,
                time_point: 0,
                window: None,
            };
            let from_still = still.render(&volume, &request).unwrap();
            modes.push(still.is_static());
            let streamed = render_request(&volume, &request, None).unwrap();
            assert_eq!(from_still.pixels, streamed.pixels, "frame {k}");
        }
        // A new threshold streams once, then turns in static mode again.
        assert_eq!(modes, [false, true, true, false, true, true]);
    }
}
