//! The event thread: the winit application, its window and framebuffer,
//! and the script runner.
//!
//! Why winit + softbuffer: the pipeline renders on the CPU into an 8-bit
//! image, so all a window has to do is show a buffer of pixels. winit is the
//! standard Rust window and input layer (X11 and Wayland loaded at run time,
//! no system headers at build time); softbuffer presents a CPU buffer on it
//! without a GPU context, which Xvfb in CI does not have.

use crate::overlay::Canvas;
use crate::render_thread::{self, Mailbox, Rendered, Report, Request};
use crate::script::Step;
use crate::view_state::{Action, Command, ViewState};
use crate::{Screenshot, ViewerConfig, ViewerError};
use std::collections::VecDeque;
use std::num::NonZeroU32;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::{Duration, Instant};
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{ElementState, MouseButton, MouseScrollDelta, StartCause, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::keyboard::{Key, NamedKey};
use winit::window::{Window, WindowId};

const TEXT: u32 = 0xffff66;
const ERROR_TEXT: u32 = 0xff5555;

/// Open the window and run until it is closed, `q` is pressed, or the
/// script (or the `--screenshot` of the first frame) is done.
pub fn run(config: ViewerConfig) -> Result<Vec<Screenshot>, ViewerError> {
    let has = |name: &str| std::env::var_os(name).is_some_and(|v| !v.is_empty());
    if !has("DISPLAY") && !has("WAYLAND_DISPLAY") {
        return Err(ViewerError::NoDisplay(
            "neither DISPLAY nor WAYLAND_DISPLAY is set".into(),
        ));
    }
    // The first frame is checked here, so a bad flag is an error, not a blank window.
    config
        .settings
        .check()
        .map_err(|e| ViewerError::Render(e.to_string()))?;
    let event_loop = EventLoop::<Report>::with_user_event()
        .build()
        .map_err(|e| ViewerError::NoDisplay(e.to_string()))?;
    let proxy = event_loop.create_proxy();
    let ViewerConfig {
        title,
        first,
        first_time_point,
        time_points,
        window,
        load,
        settings,
        script,
        screenshot,
        playback_fps,
        output_policy,
    } = config;
    let mut state = ViewState::new(settings, first.dims(), first_time_point, time_points);
    state.window = window;
    state.initial_window = window;
    let (mailbox, render_thread) =
        render_thread::spawn(first, first_time_point, window, load, move |r| {
            let _ = proxy.send_event(r);
        });
    let mut app = App {
        title,
        state,
        mailbox: mailbox.clone(),
        generation: 0,
        frame: None,
        failure: None,
        graphics: None,
        cursor: None,
        dragging: false,
        frame_times: VecDeque::new(),
        scripted: script.is_some(),
        script: script.unwrap_or_default().into(),
        waiting_until: None,
        next_time_point_at: None,
        playback: Duration::from_secs_f64(1.0 / playback_fps.max(1) as f64),
        screenshot,
        screenshots: Vec::new(),
        output_policy,
        error: None,
    };
    let ran = event_loop.run_app(&mut app);
    mailbox.close();
    let _ = render_thread.join();
    if let Some(e) = app.error {
        return Err(e);
    }
    ran.map_err(|e| ViewerError::Window(e.to_string()))?;
    Ok(app.screenshots)
}

struct Graphics {
    window: Rc<Window>,
    _context: softbuffer::Context<Rc<Window>>,
    surface: softbuffer::Surface<Rc<Window>, Rc<Window>>,
}

struct App {
    title: String,
    state: ViewState,
    mailbox: Mailbox,
    /// The newest request's generation.
    generation: u64,
    /// The newest frame received.
    frame: Option<Rendered>,
    /// Why the newest request failed, shown on screen.
    failure: Option<String>,
    graphics: Option<Graphics>,
    cursor: Option<(f64, f64)>,
    dragging: bool,
    /// Arrival times of recent frames, for the frame rate.
    frame_times: VecDeque<Instant>,
    scripted: bool,
    script: VecDeque<Step>,
    waiting_until: Option<Instant>,
    next_time_point_at: Option<Instant>,
    playback: Duration,
    screenshot: Option<PathBuf>,
    screenshots: Vec<Screenshot>,
    /// How screenshots may be written.
    output_policy: volshade_formats::OutputPolicy,
    /// A fatal error, returned from `run`.
    error: Option<ViewerError>,
}

impl App {
    fn request(&mut self) {
        self.generation += 1;
        self.mailbox
            .post(Request::from_state(&self.state, self.generation));
    }

    fn act(&mut self, event_loop: &ActiveEventLoop, action: Action) {
        let playing = self.state.playing;
        if self.state.apply(action) {
            self.request();
        }
        if self.state.playing && !playing {
            self.next_time_point_at = Some(Instant::now() + self.playback);
        }
        if self.state.quit {
            event_loop.exit();
        }
        self.redraw();
    }

    fn up_to_date(&self) -> bool {
        self.frame
            .as_ref()
            .is_some_and(|f| f.generation == self.generation)
            || (self.failure.is_some() && self.generation > 0)
    }

    fn fail(&mut self, event_loop: &ActiveEventLoop, error: ViewerError) {
        self.error = Some(error);
        event_loop.exit();
    }

    fn write_screenshot(&mut self, path: &Path) -> Result<(), ViewerError> {
        let frame = self
            .frame
            .clone()
            .ok_or_else(|| ViewerError::Render("no frame to take a screenshot of".into()))?;
        match &frame.colour {
            Some(rgb) => volshade_formats::png::write_rgb(
                path,
                &self.output_policy,
                frame.width,
                frame.height,
                rgb,
            ),
            None => volshade_formats::png::write_grey(
                path,
                &self.output_policy,
                frame.width,
                frame.height,
                &frame.pixels,
            ),
        }
        .map_err(ViewerError::Screenshot)?;
        self.screenshots.push(Screenshot {
            path: path.to_path_buf(),
            frame,
        });
        Ok(())
    }

    /// Run script steps until one needs a new frame or a wait; at the end
    /// of a script (or at the first frame with only `--screenshot`), exit.
    fn advance_script(&mut self, event_loop: &ActiveEventLoop) {
        if self.waiting_until.is_some() || !self.up_to_date() {
            return;
        }
        if let Some(reason) = self
            .failure
            .clone()
            .filter(|_| self.scripted || self.screenshot.is_some())
        {
            return self.fail(event_loop, ViewerError::Render(reason));
        }
        while let Some(step) = self.script.pop_front() {
            match step {
                Step::Act(action) => {
                    if let Action::Resize([w, h]) = action {
                        if let Some(g) = &self.graphics {
                            let _ = g
                                .window
                                .request_inner_size(PhysicalSize::new(w as u32, h as u32));
                        }
                    }
                    let before = self.generation;
                    self.act(event_loop, action);
                    if self.generation != before || self.state.quit {
                        return;
                    }
                }
                Step::Wait { milliseconds } => {
                    self.waiting_until = Some(Instant::now() + Duration::from_millis(milliseconds));
                    return;
                }
                Step::Screenshot(path) => {
                    if let Err(e) = self.write_screenshot(&path) {
                        return self.fail(event_loop, e);
                    }
                }
            }
        }
        if self.scripted || self.screenshot.is_some() {
            if let Some(path) = self.screenshot.clone() {
                if let Err(e) = self.write_screenshot(&path) {
                    return self.fail(event_loop, e);
                }
            }
            event_loop.exit();
        }
    }

    fn frames_per_second(&self) -> f64 {
        match (self.frame_times.front(), self.frame_times.back()) {
            (Some(a), Some(b)) if self.frame_times.len() > 1 && b > a => {
                (self.frame_times.len() - 1) as f64 / (*b - *a).as_secs_f64()
            }
            _ => 0.0,
        }
    }

    fn redraw(&self) {
        if let Some(g) = &self.graphics {
            g.window.request_redraw();
        }
    }

    fn status_line(&self) -> String {
        let render_ms = self.frame.as_ref().map_or(0.0, |f| f.milliseconds);
        format!(
            "{:.1} fps, {render_ms:.0} ms | {} | h: help",
            self.frames_per_second(),
            self.state.summary()
        )
    }

    fn draw(&mut self) -> Result<(), String> {
        let status = self.status_line();
        let help: Vec<String> = if self.state.show_help {
            let mut lines = vec!["drag: rotate   wheel: zoom".to_string()];
            lines.extend(
                Command::ALL
                    .iter()
                    .map(|c| format!("{:>8}  {}", c.key(), c.help())),
            );
            lines
        } else {
            Vec::new()
        };
        let failure = self.failure.clone();
        let Some(g) = self.graphics.as_mut() else {
            return Ok(());
        };
        let size = g.window.inner_size();
        let (Some(w), Some(h)) = (NonZeroU32::new(size.width), NonZeroU32::new(size.height)) else {
            return Ok(());
        };
        g.surface.resize(w, h).map_err(|e| e.to_string())?;
        let mut buffer = g.surface.buffer_mut().map_err(|e| e.to_string())?;
        let (width, height) = (w.get() as usize, h.get() as usize);
        let mut canvas = Canvas {
            pixels: &mut buffer,
            width,
            height,
        };
        match &self.frame {
            Some(f) => match &f.colour {
                Some(rgb) => canvas.blit_rgb(rgb, f.width, f.height),
                None => canvas.blit_grey(&f.pixels, f.width, f.height),
            },
            None => {
                canvas.pixels.fill(0);
                canvas.text(8, 8, "rendering ...", TEXT);
            }
        }
        let status = wrap(&status, width / crate::overlay::GLYPH);
        let status_height = Canvas::panel_height(status.len());
        canvas.panel(0, height.saturating_sub(status_height), &status, TEXT);
        if let Some(reason) = failure {
            let y = height.saturating_sub(status_height + Canvas::panel_height(1));
            canvas.panel(0, y, &[reason], ERROR_TEXT);
        }
        if !help.is_empty() {
            canvas.panel(8, 8, &help, TEXT);
        }
        buffer.present().map_err(|e| e.to_string())
    }
}

/// Break a ` | `-separated status line into lines of at most `columns`
/// characters, at the separators.
fn wrap(line: &str, columns: usize) -> Vec<String> {
    let mut lines: Vec<String> = Vec::new();
    for part in line.split(" | ") {
        match lines.last_mut() {
            Some(last) if last.len() + 3 + part.len() <= columns.max(1) => {
                last.push_str(" | ");
                last.push_str(part);
            }
            _ => lines.push(part.to_string()),
        }
    }
    lines
}

/// The command a key stands for.
fn command_for(key: &Key) -> Option<Command> {
    match key {
        Key::Named(named) => Command::from_key(match named {
            NamedKey::ArrowUp => "up",
            NamedKey::ArrowDown => "down",
            NamedKey::ArrowLeft => "left",
            NamedKey::ArrowRight => "right",
            NamedKey::PageUp => "pageup",
            NamedKey::PageDown => "pagedown",
            NamedKey::Space => "space",
            NamedKey::Escape => "escape",
            NamedKey::F1 => "h",
            _ => return None,
        }),
        Key::Character(text) => Command::from_key(text.as_str()),
        _ => None,
    }
}

impl ApplicationHandler<Report> for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.graphics.is_some() {
            return;
        }
        let [w, h] = self.state.settings.image_size;
        let attributes = Window::default_attributes()
            .with_title(format!("volshade: {}", self.title))
            .with_inner_size(PhysicalSize::new(w as u32, h as u32));
        let made = (|| {
            let window = Rc::new(
                event_loop
                    .create_window(attributes)
                    .map_err(|e| e.to_string())?,
            );
            let context = softbuffer::Context::new(window.clone()).map_err(|e| e.to_string())?;
            let surface =
                softbuffer::Surface::new(&context, window.clone()).map_err(|e| e.to_string())?;
            Ok::<_, String>(Graphics {
                window,
                _context: context,
                surface,
            })
        })();
        match made {
            Ok(g) => {
                self.graphics = Some(g);
                self.request();
            }
            Err(e) => self.fail(event_loop, ViewerError::Window(e)),
        }
    }

    fn new_events(&mut self, event_loop: &ActiveEventLoop, cause: StartCause) {
        if !matches!(cause, StartCause::ResumeTimeReached { .. }) {
            return;
        }
        let now = Instant::now();
        if self.waiting_until.is_some_and(|t| t <= now) {
            self.waiting_until = None;
            self.advance_script(event_loop);
        }
        if self.next_time_point_at.is_some_and(|t| t <= now) {
            self.next_time_point_at = None;
            if self.state.playing {
                self.act(event_loop, Action::Key(Command::NextTime));
            }
        }
    }

    fn user_event(&mut self, event_loop: &ActiveEventLoop, report: Report) {
        match report {
            Report::Frame(frame) => {
                let now = Instant::now();
                self.frame_times.push_back(now);
                while self.frame_times.len() > 2
                    && now - self.frame_times[0] > Duration::from_secs(2)
                {
                    self.frame_times.pop_front();
                }
                if frame.generation == self.generation {
                    self.failure = None;
                }
                self.frame = Some(*frame);
            }
            Report::Failed { generation, reason } => {
                if generation == self.generation {
                    self.failure = Some(reason);
                }
            }
        }
        if let Some(g) = &self.graphics {
            g.window.set_title(&format!(
                "volshade: {} | {}",
                self.title,
                self.status_line()
            ));
        }
        self.redraw();
        if self.up_to_date() {
            if self.state.playing && self.next_time_point_at.is_none() {
                self.next_time_point_at = Some(Instant::now() + self.playback);
            }
            self.advance_script(event_loop);
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                let size = [size.width as usize, size.height as usize];
                if size[0] > 0 && size[1] > 0 {
                    self.act(event_loop, Action::Resize(size));
                }
            }
            WindowEvent::RedrawRequested => {
                if let Err(e) = self.draw() {
                    self.fail(event_loop, ViewerError::Window(e));
                }
            }
            // Scripted runs take no live input, so a stray pointer cannot change a test.
            _ if self.scripted => {}
            WindowEvent::MouseInput {
                state,
                button: MouseButton::Left,
                ..
            } => {
                self.dragging = state == ElementState::Pressed;
            }
            WindowEvent::CursorMoved { position, .. } => {
                let now = (position.x, position.y);
                if let (true, Some((x, y))) = (self.dragging, self.cursor) {
                    self.act(
                        event_loop,
                        Action::Drag {
                            dx: now.0 - x,
                            dy: now.1 - y,
                        },
                    );
                }
                self.cursor = Some(now);
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let notches = match delta {
                    MouseScrollDelta::LineDelta(_, y) => y as f64,
                    MouseScrollDelta::PixelDelta(p) => p.y / 40.0,
                };
                self.act(event_loop, Action::Wheel(notches));
            }
            WindowEvent::KeyboardInput { event, .. } if event.state == ElementState::Pressed => {
                if let Some(command) = command_for(&event.logical_key) {
                    self.act(event_loop, Action::Key(command));
                }
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        let wake = [self.waiting_until, self.next_time_point_at]
            .into_iter()
            .flatten()
            .min();
        event_loop.set_control_flow(match wake {
            Some(t) => ControlFlow::WaitUntil(t),
            None => ControlFlow::Wait,
        });
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_status_line_wraps_at_its_separators() {
        assert_eq!(super::wrap("a | bb | ccc", 80), vec!["a | bb | ccc"]);
        assert_eq!(super::wrap("a | bb | ccc", 6), vec!["a | bb", "ccc"]);
        assert_eq!(super::wrap("toolong | x", 3), vec!["toolong", "x"]);
    }
}
