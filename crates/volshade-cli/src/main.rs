//! `volshade`: glue between the command line and the libraries.

#![forbid(unsafe_code)]

/// Print a line on standard output; a closed pipe (`volshade info … | head`)
/// ends the output quietly instead of panicking.
macro_rules! out {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stdout(), $($t)*);
    }};
}

mod animate;
mod args;
mod bench;
mod convert;
mod experiment;
mod gradient;
mod hwsim;
mod info;
mod input;
mod render;
mod view;

use args::{Cli, Command};
use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            use clap::error::ErrorKind;
            if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) {
                let _ = e.print();
                return ExitCode::SUCCESS;
            }
            if e.kind() == ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand {
                let _ = e.print();
                return ExitCode::from(2);
            }
            eprintln!("{}", args::one_line(&e.render().to_string()));
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Render(a) => render::run(a),
        Command::Gradient(a) => gradient::run(a),
        Command::Info(a) => info::run(a),
        Command::Convert(a) => convert::run(a),
        Command::Hwsim(a) => hwsim::run(a),
        Command::Animate(a) => animate::run(a),
        Command::View(a) => view::run(a),
        Command::Bench(a) => bench::run(a),
        Command::Experiment(args::Experiment::Sphere(a)) => experiment::sphere(a),
        Command::Experiment(args::Experiment::Normals(a)) => experiment::normals(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // One line: the chain of causes joined, as anyhow's alternate form does.
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
