//! The `volshade` program: one module per command, glue between the flags
//! (`volshade_settings`, shared with the Python binding and `volshade-mpi`)
//! and the libraries. The viewer is behind the `viewer` feature (on by
//! default). A library only so that its integration tests and benches can
//! call the commands.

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
pub mod render;
pub use volshade_settings::input;
#[cfg(feature = "viewer")]
pub mod view;
