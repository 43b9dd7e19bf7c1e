//! # volshade-viewer
//!
//! `volshade view`: a window on the shading pipeline. The event thread owns
//! the window (winit) and its CPU framebuffer (softbuffer); the render
//! thread owns the volume and runs `volshade_core::render::render` for the
//! newest request only ([`render_thread`]). Input of every kind — mouse,
//! keyboard, a script — becomes an [`view_state::Action`] applied to one
//! [`view_state::ViewState`]; a changed state posts a request. What the
//! window shows is the frame as rendered plus an overlay ([`overlay`]);
//! screenshots are the frame alone, the same bytes `volshade render` writes
//! for the same settings.
//!
//! This crate is not the pipeline (that is `volshade-core`) and reads no
//! files but scripts; the command line hands it a volume and settings.

#![forbid(unsafe_code)]

pub mod overlay;
pub mod render_thread;
pub mod script;
pub mod view_state;

mod app;

use std::path::PathBuf;
use volshade_core::render::RenderSettings;
use volshade_core::Volume;

pub use app::run;
pub use render_thread::{Rendered, VolumeLoader};

/// Everything the viewer needs from the command line.
pub struct ViewerConfig {
    /// Shown in the title: the input's name.
    pub title: String,
    /// The volume at `first_time_point`.
    pub first: Volume,
    pub first_time_point: usize,
    /// Time points of the input (1 for a 3-D volume).
    pub time_points: usize,
    /// The window `first` was read with, in the file's units (`None` for
    /// a generated volume: the window keys then do nothing).
    pub window: Option<[f64; 2]>,
    /// Loads any time point with any window.
    pub load: VolumeLoader,
    /// The starting frame (its image size is the window's first size).
    pub settings: RenderSettings,
    /// Steps to run, then exit; `None` for an interactive session.
    pub script: Option<Vec<script::Step>>,
    /// Written (the rendering alone, PNG) when the script ends, or at the
    /// first frame when there is no script; then the viewer exits.
    pub screenshot: Option<PathBuf>,
    /// Frames per second of 4-D playback.
    pub playback_fps: u32,
    /// How screenshots may be written (links followed or not; the inputs
    /// they must not replace).
    pub output_policy: volshade_formats::OutputPolicy,
}

/// A screenshot the viewer wrote, with the frame's exact settings.
#[derive(Clone, Debug)]
pub struct Screenshot {
    pub path: PathBuf,
    pub frame: Rendered,
}

/// The viewer's one error type.
#[derive(Debug)]
pub enum ViewerError {
    /// Neither DISPLAY nor WAYLAND_DISPLAY names a display, or none answers.
    NoDisplay(String),
    /// The window or its framebuffer could not be made or drawn.
    Window(String),
    /// A script line is malformed (line 0: the file itself).
    Script {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    /// A screenshot could not be written.
    Screenshot(volshade_formats::FormatError),
    /// The first frame could not be rendered (settings out of range).
    Render(String),
}

impl std::fmt::Display for ViewerError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ViewerError::NoDisplay(why) => write!(
                f,
                "no display: {why}; run it on a desktop, or under xvfb-run"
            ),
            ViewerError::Window(why) => write!(f, "window: {why}"),
            ViewerError::Script {
                path,
                line: 0,
                reason,
            } => {
                write!(f, "--script {}: {reason}", path.display())
            }
            ViewerError::Script { path, line, reason } => {
                write!(f, "--script {} line {line}: {reason}", path.display())
            }
            ViewerError::Screenshot(e) => write!(f, "screenshot: {e}"),
            ViewerError::Render(why) => write!(f, "{why}"),
        }
    }
}

impl std::error::Error for ViewerError {}
