//! Scripts: the viewer driven from a file, for tests and demos.
//!
//! One step a line; `#` starts a comment. Every step but `wait` and
//! `screenshot` is an [`Action`], applied through the same
//! [`crate::view_state::ViewState::apply`] that the mouse and keyboard use;
//! the next step runs only once the frame for the previous one is on
//! screen, so a script's screenshots are deterministic.
//!
//! ```text
//! drag 120 -40        # pixels, as a mouse drag with the button held
//! wheel 2             # notches; positive zooms in
//! key e               # a key by name: see `Command::key` (e, t, i, up, 1..6, s, c, space, ...)
//! resize 640 480
//! wait 200            # milliseconds
//! screenshot out.png  # the current rendering, as PNG
//! ```

use crate::view_state::{Action, Command};
use crate::ViewerError;
use std::path::{Path, PathBuf};

/// Longest script, in steps.
pub const MAX_STEPS: usize = 100_000;

/// One line of a script.
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    Act(Action),
    Wait { milliseconds: u64 },
    Screenshot(PathBuf),
}

/// Read a script file.
pub fn read(path: &Path) -> Result<Vec<Step>, ViewerError> {
    let text = std::fs::read_to_string(path).map_err(|e| ViewerError::Script {
        path: path.to_path_buf(),
        line: 0,
        reason: e.to_string(),
    })?;
    parse(&text).map_err(|(line, reason)| ViewerError::Script {
        path: path.to_path_buf(),
        line,
        reason,
    })
}

/// Parse a script; errors carry the 1-based line number.
pub fn parse(text: &str) -> Result<Vec<Step>, (usize, String)> {
    let mut steps = Vec::new();
    for (number, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        if steps.len() == MAX_STEPS {
            return Err((number + 1, format!("more than {MAX_STEPS} steps")));
        }
        steps.push(parse_step(line).map_err(|r| (number + 1, r))?);
    }
    Ok(steps)
}

fn parse_step(line: &str) -> Result<Step, String> {
    let mut words = line.split_whitespace();
    let verb = words.next().unwrap_or("");
    let args: Vec<&str> = words.collect();
    let number = |s: &str, range: (f64, f64)| -> Result<f64, String> {
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() && (range.0..=range.1).contains(&v) => Ok(v),
            _ => Err(format!(
                "'{s}' is not a number in {}..={}",
                range.0, range.1
            )),
        }
    };
    let want = |n: usize, usage: &str| {
        if args.len() == n {
            Ok(())
        } else {
            Err(format!("expected `{usage}`"))
        }
    };
    match verb {
        "drag" => {
            want(2, "drag DX DY")?;
            let r = (-100_000.0, 100_000.0);
            Ok(Step::Act(Action::Drag {
                dx: number(args[0], r)?,
                dy: number(args[1], r)?,
            }))
        }
        "wheel" => {
            want(1, "wheel NOTCHES")?;
            Ok(Step::Act(Action::Wheel(number(args[0], (-100.0, 100.0))?)))
        }
        "key" => {
            want(1, "key NAME")?;
            let command = Command::from_key(args[0]).ok_or_else(|| {
                let names: Vec<&str> = Command::ALL.iter().map(|c| c.key()).collect();
                format!("unknown key '{}'; one of {}", args[0], names.join(" "))
            })?;
            Ok(Step::Act(Action::Key(command)))
        }
        "resize" => {
            want(2, "resize W H")?;
            let r = (1.0, volshade_core::render::MAX_IMAGE_EDGE as f64);
            Ok(Step::Act(Action::Resize([
                number(args[0], r)? as usize,
                number(args[1], r)? as usize,
            ])))
        }
        "wait" => {
            want(1, "wait MILLISECONDS")?;
            Ok(Step::Wait {
                milliseconds: number(args[0], (0.0, 600_000.0))? as u64,
            })
        }
        "screenshot" => {
            want(1, "screenshot FILE.png")?;
            let path = PathBuf::from(args[0]);
            volshade_formats::output::check_extension(&path, &[".png"], ".png")
                .map_err(|e| e.to_string())?;
            Ok(Step::Screenshot(path))
        }
        _ => Err(format!(
            "unknown step '{verb}'; one of drag, wheel, key, resize, wait, screenshot"
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_step_and_skips_comments() {
        let steps = parse("# a demo\ndrag 10 -5\n\nwheel 2 # closer\nkey e\nkey Up\nresize 320 240\nwait 50\nscreenshot a.png\n").unwrap();
        assert_eq!(
            steps,
            vec![
                Step::Act(Action::Drag { dx: 10.0, dy: -5.0 }),
                Step::Act(Action::Wheel(2.0)),
                Step::Act(Action::Key(Command::NextEstimator)),
                Step::Act(Action::Key(Command::ThresholdUp)),
                Step::Act(Action::Resize([320, 240])),
                Step::Wait { milliseconds: 50 },
                Step::Screenshot(PathBuf::from("a.png")),
            ]
        );
    }

    #[test]
    fn errors_name_the_line_and_the_valid_forms() {
        let (line, reason) = parse("drag 1 2\nkey zz\n").unwrap_err();
        assert_eq!(line, 2);
        assert!(
            reason.contains("unknown key 'zz'") && reason.contains(" e "),
            "{reason}"
        );
        assert_eq!(parse("resize 0 10").unwrap_err().0, 1);
        assert!(parse("drag 1").unwrap_err().1.contains("drag DX DY"));
        assert!(parse("fly away")
            .unwrap_err()
            .1
            .contains("unknown step 'fly'"));
        assert!(parse("wheel nan").is_err());
    }
}
