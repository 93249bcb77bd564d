//! `spinetwin`: the command-line interface of the spinetwin digital twin.

#[macro_use]
mod console;
mod commands;
mod igtl_serve;
mod localizer_arg;
mod outlets;
mod pace;
mod scenario_arg;
mod viz;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Simulation-first digital twin and control stack for robotic-ultrasound scoliosis scanning.
#[derive(Parser, Debug)]
#[command(name = "spinetwin", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run a closed-loop scan of a scenario (simulation by default).
    Scan(commands::scan::ScanArgs),
    /// Generate a scenario's anatomy and write its meshes and ground truth.
    Anatomy(commands::anatomy::AnatomyArgs),
    /// Parse and validate scenario files and print what they resolve to.
    Check(commands::check::CheckArgs),
    /// Time simulated scans: the real-time factor, single run and median.
    Bench(commands::bench::BenchArgs),
    /// Tune gains against scenario files and generated cohorts (one machine; `cluster/` for Ray).
    Tune(commands::tune::TuneArgs),
    /// Write the example B-mode frames (synthetic images).
    Frames(commands::frames::FramesArgs),
    /// Export synthetic frames and labels for training the localizer.
    Dataset(commands::dataset::DatasetArgs),
    /// Robotic against manual scans per scenario, as in the paper's evaluation.
    Evaluate(commands::evaluate::EvaluateArgs),
    /// Run the ONNX localizer over a labelled dataset: accuracy and latency per frame.
    Localize(commands::localize::LocalizeArgs),
    /// Serve the twin over the rig's real protocols on loopback (UR RTDE, FT300,
    /// OpenIGTLink).
    Emulate(commands::emulate::EmulateArgs),
    /// Connect a rig's devices and print the preflight checklist, without moving.
    Preflight(commands::preflight::PreflightArgs),
}

/// The exit code of a scan the procedure aborted (it ran, and stopped for safety).
const EXIT_ABORTED: u8 = 2;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        // 0: the scan completed; 2: the procedure aborted it (a report was written);
        // 1: an error.
        Command::Scan(a) => match commands::scan::run(a) {
            Ok(true) => Ok(()),
            Ok(false) => return ExitCode::from(EXIT_ABORTED),
            Err(e) => Err(e),
        },
        Command::Anatomy(a) => commands::anatomy::run(a),
        Command::Check(a) => commands::check::run(a),
        Command::Bench(a) => commands::bench::run(a),
        Command::Tune(a) => commands::tune::run(a),
        Command::Frames(a) => commands::frames::run(a),
        Command::Dataset(a) => commands::dataset::run(a),
        Command::Evaluate(a) => commands::evaluate::run(a),
        Command::Localize(a) => commands::localize::run(a),
        Command::Emulate(a) => commands::emulate::run(a),
        Command::Preflight(a) => commands::preflight::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            console::errln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
