//! `volshade`: glue between the command line and the libraries.

#![forbid(unsafe_code)]

use clap::Parser;
use std::process::ExitCode;
use volshade_cli::args::{self, Cli, Command};
use volshade_cli::{animate, bench, convert, experiment, gradient, hwsim, info, render, view};
use volshade_formats::OutputPolicy;

/// On SIGINT, SIGTERM, SIGHUP, SIGUSR1, SIGUSR2 or SIGALRM (each of which
/// would end the process): remove every output still being written (their
/// temporaries), then exit as the signal would (128 + its number). Outputs
/// already renamed into place are complete and stay.
///
/// SIGXFSZ (a file-size limit: `ulimit -f`, a quota) is caught and
/// dropped, so the write that crossed the limit fails with EFBIG instead,
/// and that error reaches the user as one line while the temporary goes.
fn remove_partial_outputs_on_signals() {
    use signal_hook::consts::{SIGALRM, SIGHUP, SIGINT, SIGTERM, SIGUSR1, SIGUSR2, SIGXFSZ};
    let _ = signal_hook::flag::register(
        SIGXFSZ,
        std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false)),
    );
    let Ok(mut signals) =
        signal_hook::iterator::Signals::new([SIGINT, SIGTERM, SIGHUP, SIGUSR1, SIGUSR2, SIGALRM])
    else {
        return;
    };
    std::thread::spawn(move || {
        if let Some(signal) = signals.forever().next() {
            volshade_formats::output::remove_pending();
            std::process::exit(128 + signal);
        }
    });
}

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
    // A cap on the SIMD level that names no level would be ignored.
    if let Some(cap) = std::env::var_os("VOLSHADE_CPU") {
        let cap = cap.to_string_lossy();
        if !volshade_core::simd::CpuLevel::ALL
            .iter()
            .any(|l| l.name() == cap)
        {
            eprintln!("error: VOLSHADE_CPU is not a SIMD level; valid: scalar, sse2, avx2, avx512");
            return ExitCode::from(2);
        }
    }
    remove_partial_outputs_on_signals();
    let policy = OutputPolicy {
        follow_symlinks: cli.follow_symlinks,
        inputs: Vec::new(),
    };
    let result = match cli.command {
        Command::Render(a) => render::run(a, &policy),
        Command::Gradient(a) => gradient::run(a, &policy),
        Command::Info(a) => info::run(a),
        Command::Convert(a) => convert::run(a, &policy),
        Command::Hwsim(a) => hwsim::run(a, &policy),
        Command::Animate(a) => animate::run(a, &policy),
        Command::View(a) => view::run(a, &policy),
        Command::Bench(a) => bench::run(a),
        Command::Serve(a) => {
            volshade_server::ServeOptions::parse(&a.words).and_then(volshade_server::serve)
        }
        Command::Experiment(args::Experiment::Sphere(a)) => experiment::sphere(a, &policy),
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
