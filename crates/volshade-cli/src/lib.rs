//! The volshade command line as a library: its flags, its reading of
//! INPUT and its settings, shared by the `volshade` binary and the Python
//! binding (`volshade-py`), so that both make the same frame of the same
//! flags. The viewer is behind the `viewer` feature (on by default).

#![forbid(unsafe_code)]

/// Print a line on standard output; a closed pipe (`volshade info … | head`)
/// ends the output quietly instead of panicking.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

pub mod animate;
pub mod args;
pub mod bench;
pub mod convert;
pub mod experiment;
pub mod gradient;
pub mod hwsim;
pub mod info;
pub mod input;
pub mod render;
#[cfg(feature = "viewer")]
pub mod view;
