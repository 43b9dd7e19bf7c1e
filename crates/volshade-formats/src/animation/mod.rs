//! Animation output: a sequence of greyscale frames of one size, written as
//! an animated PNG (APNG), a GIF, or (through an installed `ffmpeg`) an MP4.
//!
//! Frames are encoded as they arrive, so an animation never has to sit in
//! memory whole. The format follows the file name: `.png` or `.apng` is APNG
//! (8-bit grey, lossless, one `fcTL` + `IDAT`/`fdAT` per frame), `.gif` is a
//! GIF89a with a global palette of the 256 greys (so each pixel's grey value
//! is its palette index: lossless for 8-bit grey), `.mp4` is H.264 by
//! `ffmpeg` reading raw grey frames on a pipe. All three are written to a
//! temporary file beside the destination and renamed into place only when
//! the last frame is in ([`crate::output::PendingOutput`]).

use crate::error::FormatError;
use crate::output::{lower_file_name, OutputWriter, PendingOutput, ScratchDir};
use std::fs::File;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};

/// The container an animation is written in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AnimationFormat {
    Apng,
    Gif,
    Mp4,
}

/// Frames per second an animation may state.
pub const FPS_RANGE: std::ops::RangeInclusive<u32> = 1..=100;

impl AnimationFormat {
    /// The format a file name asks for.
    pub fn from_path(path: &Path) -> Result<Self, FormatError> {
        let name = lower_file_name(path);
        if name.ends_with(".png") || name.ends_with(".apng") {
            Ok(AnimationFormat::Apng)
        } else if name.ends_with(".gif") {
            Ok(AnimationFormat::Gif)
        } else if name.ends_with(".mp4") {
            Ok(AnimationFormat::Mp4)
        } else {
            Err(FormatError::Extension {
                path: path.to_path_buf(),
                expected: ".png (APNG), .apng, .gif or .mp4",
            })
        }
    }
}

/// Whether `ffmpeg` can be started (MP4 output needs it).
pub fn ffmpeg_available() -> bool {
    Command::new("ffmpeg")
        .arg("-version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

enum Encoder<'a> {
    Apng(png::Writer<&'a mut OutputWriter>),
    Gif(gif::Encoder<&'a mut OutputWriter>),
    Mp4 {
        ffmpeg: Ffmpeg,
        out: &'a mut OutputWriter,
    },
}

/// A running ffmpeg and the scratch file it writes; an abandoned one is
/// killed and its scratch file removed.
///
/// Its standard error is drained by a thread from the start (ffmpeg blocks
/// once a pipe's 64 KB are unread), keeping the first [`STDERR_KEPT`]
/// bytes for the message. Frames reach its standard input through a
/// writer thread and a queue of two: a frame that cannot be queued for
/// [`stall_limit`] (ffmpeg alive but not reading) kills it, which ends the
/// blocked write, and the error names the stall. Any failure is reported
/// with ffmpeg's own first line of standard error, not the broken pipe it
/// left behind.
struct Ffmpeg {
    child: Option<Child>,
    frames: Option<std::sync::mpsc::SyncSender<Vec<u8>>>,
    writer: Option<std::thread::JoinHandle<std::io::Result<()>>>,
    stderr: Option<std::thread::JoinHandle<Vec<u8>>>,
    /// ffmpeg writes here, inside a private folder; the bytes are copied
    /// into the pending output at the end.
    scratch: PathBuf,
    _folder: ScratchDir,
}

/// The bytes of ffmpeg's standard error kept for the message.
const STDERR_KEPT: usize = 64 << 10;

/// How long ffmpeg may leave a frame unread before it is taken as hung:
/// `VOLSHADE_FFMPEG_STALL_SECONDS` (1..=3600), else 60 s.
fn stall_limit() -> std::time::Duration {
    let seconds = std::env::var("VOLSHADE_FFMPEG_STALL_SECONDS")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .filter(|s| (1..=3600).contains(s))
        .unwrap_or(60);
    std::time::Duration::from_secs(seconds)
}

impl Ffmpeg {
    fn start(mut child: Child, scratch: PathBuf, folder: ScratchDir) -> Self {
        let stderr = child.stderr.take().map(|mut pipe| {
            std::thread::spawn(move || {
                let mut kept = Vec::new();
                let mut buf = [0u8; 8192];
                while let Ok(n) = pipe.read(&mut buf) {
                    if n == 0 {
                        break;
                    }
                    let room = STDERR_KEPT.saturating_sub(kept.len());
                    kept.extend_from_slice(&buf[..n.min(room)]);
                }
                kept
            })
        });
        let (frames, queue) = std::sync::mpsc::sync_channel::<Vec<u8>>(2);
        let writer = child.stdin.take().map(|mut stdin| {
            std::thread::spawn(move || {
                for frame in queue {
                    stdin.write_all(&frame)?;
                }
                stdin.flush()
            })
        });
        Ffmpeg {
            child: Some(child),
            frames: Some(frames),
            writer,
            stderr,
            scratch,
            _folder: folder,
        }
    }

    /// Queue one frame, or fail if ffmpeg has gone or stopped reading.
    fn send(&mut self, frame: &[u8]) -> Result<(), String> {
        let Some(frames) = &self.frames else {
            return Err("ffmpeg's input is closed".into());
        };
        let started = std::time::Instant::now();
        let mut frame = frame.to_vec();
        loop {
            match frames.try_send(frame) {
                Ok(()) => return Ok(()),
                Err(std::sync::mpsc::TrySendError::Full(back)) => {
                    if started.elapsed() > stall_limit() {
                        return Err(self.fail(Some(format!(
                            "ffmpeg read no frame for {} s",
                            stall_limit().as_secs()
                        ))));
                    }
                    frame = back;
                    std::thread::sleep(std::time::Duration::from_millis(1));
                }
                // The writer ended: ffmpeg closed its input (it failed).
                Err(std::sync::mpsc::TrySendError::Disconnected(_)) => {
                    return Err(self.fail(None));
                }
            }
        }
    }

    /// Stop ffmpeg after a failure and name it: `why`, else ffmpeg's own
    /// first line of standard error, else its exit status.
    fn fail(&mut self, why: Option<String>) -> String {
        self.frames = None;
        if let Some(child) = self.child.as_mut() {
            if why.is_some() {
                let _ = child.kill();
            }
        }
        let status = self.child.take().and_then(|mut c| c.wait().ok());
        let _ = self.writer.take().map(|w| w.join());
        let stderr = self
            .stderr
            .take()
            .and_then(|e| e.join().ok())
            .unwrap_or_default();
        why.unwrap_or_else(|| failure(&stderr, status))
    }

    /// Close the input, wait for ffmpeg, and fail with its message.
    fn finish(&mut self) -> Result<(), String> {
        self.frames = None;
        let written = self.writer.take().map(|w| w.join());
        let status = self
            .child
            .take()
            .map(|mut c| c.wait())
            .transpose()
            .map_err(|e| format!("ffmpeg: {e}"))?;
        let stderr = self
            .stderr
            .take()
            .and_then(|e| e.join().ok())
            .unwrap_or_default();
        let ok = status.is_some_and(|s| s.success()) && matches!(written, Some(Ok(Ok(()))) | None);
        if ok {
            return Ok(());
        }
        Err(failure(&stderr, status))
    }
}

/// ffmpeg's failure in its own words: the first line of its standard
/// error, else its exit status.
fn failure(stderr: &[u8], status: Option<std::process::ExitStatus>) -> String {
    let text = String::from_utf8_lossy(stderr);
    match (text.lines().find(|l| !l.trim().is_empty()), status) {
        (Some(line), _) => format!("ffmpeg: {}", line.trim()),
        (None, Some(status)) => format!("ffmpeg failed ({status})"),
        (None, None) => "ffmpeg failed".into(),
    }
}

impl Drop for Ffmpeg {
    fn drop(&mut self) {
        self.frames = None;
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
        let _ = self.writer.take().map(|w| w.join());
        let _ = self.stderr.take().map(|e| e.join());
    }
}

/// An animation being written: [`AnimationWriter::push`] each frame, then
/// [`AnimationWriter::finish`], then commit the `PendingOutput`.
pub struct AnimationWriter<'a> {
    path: PathBuf,
    width: usize,
    height: usize,
    frames: u32,
    pushed: u32,
    /// GIF frame delay in hundredths of a second.
    gif_delay: u16,
    /// RGB frames (three bytes a pixel) instead of grey.
    colour: bool,
    encoder: Encoder<'a>,
}

impl<'a> AnimationWriter<'a> {
    /// Start an animation of `frames` frames of `width`×`height` at `fps`
    /// frames per second (1..=100), looping forever; grey frames, or RGB
    /// with `colour` (a GIF then quantises each frame to its own 256-colour
    /// palette; APNG and MP4 keep every colour).
    pub fn new(
        out: &'a mut PendingOutput,
        format: AnimationFormat,
        [width, height]: [usize; 2],
        frames: u32,
        fps: u32,
        colour: bool,
    ) -> Result<Self, FormatError> {
        let path = out.path().to_path_buf();
        let bad = |reason: String| FormatError::Unrepresentable {
            path: path.clone(),
            reason,
        };
        if width == 0 || height == 0 || frames == 0 {
            return Err(bad(format!("{frames} frames of {width}×{height}")));
        }
        if !FPS_RANGE.contains(&fps) {
            return Err(bad(format!("{fps} frames per second; 1..=100")));
        }
        let encoder = match format {
            AnimationFormat::Apng => {
                let mut e = png::Encoder::new(out.writer(), width as u32, height as u32);
                e.set_color(if colour {
                    png::ColorType::Rgb
                } else {
                    png::ColorType::Grayscale
                });
                e.set_depth(png::BitDepth::Eight);
                e.set_animated(frames, 0).map_err(|e| bad(e.to_string()))?;
                e.set_frame_delay(1, fps as u16)
                    .map_err(|e| bad(e.to_string()))?;
                Encoder::Apng(e.write_header().map_err(|e| bad(e.to_string()))?)
            }
            AnimationFormat::Gif => {
                let (w, h) = match (u16::try_from(width), u16::try_from(height)) {
                    (Ok(w), Ok(h)) => (w, h),
                    _ => {
                        return Err(bad(format!(
                            "GIF frames are at most 65535 pixels a side, not {width}×{height}"
                        )))
                    }
                };
                let greys: Vec<u8> = (0..=255u8).flat_map(|g| [g, g, g]).collect();
                let mut e = gif::Encoder::new(out.writer(), w, h, &greys)
                    .map_err(|e| bad(e.to_string()))?;
                e.set_repeat(gif::Repeat::Infinite)
                    .map_err(|e| bad(e.to_string()))?;
                Encoder::Gif(e)
            }
            AnimationFormat::Mp4 => {
                // ffmpeg opens its output by name: give it a name inside a
                // folder only this process can write, beside the output.
                let folder = ScratchDir::beside(&path)?;
                let scratch = folder.path().join("frames.mp4");
                // H.264 in 4:2:0 wants even edges: pad by one black row/column if odd.
                let ffmpeg = Command::new("ffmpeg")
                    .args([
                        "-loglevel",
                        "error",
                        "-y",
                        "-f",
                        "rawvideo",
                        "-pix_fmt",
                        if colour { "rgb24" } else { "gray" },
                    ])
                    .args(["-s", &format!("{width}x{height}"), "-r", &fps.to_string()])
                    .args(["-i", "-", "-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2"])
                    .args(["-c:v", "libx264", "-pix_fmt", "yuv420p", "-f", "mp4"])
                    .arg(&scratch)
                    .stdin(Stdio::piped())
                    .stdout(Stdio::null())
                    .stderr(Stdio::piped())
                    .spawn()
                    .map_err(|e| {
                        bad(format!(
                            "MP4 output needs ffmpeg on PATH ({e}); write .png or .gif instead"
                        ))
                    })?;
                Encoder::Mp4 {
                    ffmpeg: Ffmpeg::start(ffmpeg, scratch, folder),
                    out: out.writer(),
                }
            }
        };
        Ok(AnimationWriter {
            path,
            width,
            height,
            frames,
            pushed: 0,
            gif_delay: (100 / fps).max(1) as u16,
            colour,
            encoder,
        })
    }

    fn error(&self, reason: impl Into<String>) -> FormatError {
        FormatError::Unrepresentable {
            path: self.path.clone(),
            reason: reason.into(),
        }
    }

    /// Append the next frame: `width × height` grey values (or RGB
    /// triples for a colour animation), row by row.
    pub fn push(&mut self, pixels: &[u8]) -> Result<(), FormatError> {
        let channels = if self.colour { 3 } else { 1 };
        if pixels.len() != self.width * self.height * channels {
            return Err(self.error(format!(
                "frame of {} pixels for a {}×{} animation",
                pixels.len(),
                self.width,
                self.height
            )));
        }
        if self.pushed == self.frames {
            return Err(self.error(format!("more than the {} frames announced", self.frames)));
        }
        let result = match &mut self.encoder {
            Encoder::Apng(w) => w.write_image_data(pixels).map_err(|e| e.to_string()),
            Encoder::Gif(e) => {
                let mut frame = if self.colour {
                    gif::Frame::from_rgb_speed(self.width as u16, self.height as u16, pixels, 10)
                } else {
                    gif::Frame::from_indexed_pixels(
                        self.width as u16,
                        self.height as u16,
                        pixels,
                        None,
                    )
                };
                frame.delay = self.gif_delay;
                e.write_frame(&frame).map_err(|e| e.to_string())
            }
            Encoder::Mp4 { ffmpeg, .. } => ffmpeg.send(pixels),
        };
        result.map_err(|r| self.error(r))?;
        self.pushed += 1;
        Ok(())
    }

    /// End the animation; the caller then commits the output.
    pub fn finish(self) -> Result<(), FormatError> {
        if self.pushed != self.frames {
            return Err(self.error(format!(
                "{} of the {} frames announced were written",
                self.pushed, self.frames
            )));
        }
        let path = self.path;
        let fail = |reason: String| FormatError::Unrepresentable {
            path: path.clone(),
            reason,
        };
        match self.encoder {
            Encoder::Apng(w) => w.finish().map_err(|e| fail(e.to_string())),
            Encoder::Gif(e) => e.into_inner().map(|_| ()).map_err(|e| fail(e.to_string())),
            Encoder::Mp4 { mut ffmpeg, out } => {
                ffmpeg.finish().map_err(fail)?;
                File::open(&ffmpeg.scratch)
                    .and_then(|mut f| std::io::copy(&mut f, out))
                    .map(|_| ())
                    .map_err(|e| fail(format!("ffmpeg's output: {e}")))
            }
        }
    }
}
