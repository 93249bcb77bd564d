//! The arguments of `spinetwin scan`, and the sinks they name (recording, Rerun).

use crate::localizer_arg::LocalizerChoice;
use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use spinetwin_recording::record::Recorder;
use std::path::PathBuf;

/// Which backend drives the scan.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Backend {
    /// The simulated twin.
    Sim,
    /// The real UR5, FT300 and probe.
    Hw,
    /// A recording (`--recording FILE`) played back through the core, no arm.
    Replay,
}

/// Who holds the probe.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Operator {
    /// The robot, under the control core.
    Robot,
    /// A simulated sonographer, by hand (the manual baseline).
    Manual,
}

/// Arguments of `spinetwin scan`.
#[derive(Args, Debug)]
pub struct ScanArgs {
    /// Scenario file (TOML); the embedded default (moderate) when omitted.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Backend.
    #[arg(long, value_enum, default_value_t = Backend::Sim)]
    pub backend: Backend,
    /// Who holds the probe.
    #[arg(long, value_enum, default_value_t = Operator::Robot)]
    pub operator: Operator,
    /// Localizer: the learned network on rendered frames, or the simulation's oracle;
    /// default: the scenario's `[localizer] kind` (the network unless it says otherwise).
    #[arg(long, value_enum)]
    pub localizer: Option<LocalizerChoice>,
    /// ONNX model file for the network (default: the scenario's, else the shipped model).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Gains file (TOML, the `[gains]` tables at top level) replacing the scenario's gains.
    #[arg(long)]
    pub gains: Option<PathBuf>,
    /// Where to write the JSON report (inside `--out` when that is given).
    #[arg(long, default_value = DEFAULT_REPORT)]
    pub report: PathBuf,
    /// Replace outputs that exist (`--record`, `--report`, `--trace`, `--rrd`, the files
    /// of `--out`); without it a scan refuses before anything moves.
    #[arg(long)]
    pub force: bool,
    /// Write everything to this folder: report.json, volume.nrrd, coronal.png,
    /// coronal_measured.png, path.csv. Turns the B-mode renderer on.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Voxel size of the reconstructed volume (mm), with `--out`.
    #[arg(long, default_value_t = 0.5)]
    pub voxel_mm: f64,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Also write every control cycle as CSV here.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Record the raw device stream (frames, force samples, arm states, commands, the
    /// scenario) losslessly to this MCAP file.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// The rig file for `--backend hw` (addresses, mounting, limits).
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Start the hardware scan without asking (after the preflight passed).
    #[arg(long)]
    pub yes: bool,
    /// The recording `--backend replay` plays (its scenario is used unless `--scenario`).
    #[arg(long)]
    pub recording: Option<PathBuf>,
    /// Stream the scan to Rerun and save it to this .rrd file.
    #[arg(long, conflicts_with_all = ["spawn", "connect"])]
    pub rrd: Option<PathBuf>,
    /// Stream the scan to a Rerun viewer started for it (needs `rerun` installed).
    #[arg(long, conflicts_with = "connect")]
    pub spawn: bool,
    /// Stream the scan to a running Rerun viewer at this gRPC URL
    /// (e.g. rerun+http://127.0.0.1:9876/proxy).
    #[arg(long)]
    pub connect: Option<String>,
    /// Serve the scan live over OpenIGTLink on HOST:PORT, as PLUS Server does (IMAGE
    /// `Image_Reference`, TRANSFORM `ProbeToReference`, STRING `ScanState`), for 3D
    /// Slicer's OpenIGTLinkIF; 18944 is the usual port. Turns the B-mode renderer on.
    #[arg(long, value_name = "HOST:PORT")]
    pub igtl_serve: Option<String>,
    /// Hold a simulated or replayed scan to the wall clock, so it can be watched live
    /// (a hardware scan is real time already).
    #[arg(long)]
    pub realtime: bool,
}

/// Where the report goes when neither `--report` nor `--out` says (replaced on each run).
pub const DEFAULT_REPORT: &str = "out/scan/report.json";

/// The MCAP recorder `--record FILE` asks for, with the scenario (TOML) stored in it.
pub fn open_recorder(
    args: &ScanArgs,
    scenario_toml: &str,
) -> Result<Option<Recorder<spinetwin_recording::record::SyncedFile>>> {
    let Some(path) = &args.record else {
        return Ok(None);
    };
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    Ok(Some(Recorder::new(
        spinetwin_recording::record::SyncedFile::new(file),
        scenario_toml,
    )?))
}

/// Says at once when the recording fails (the scan goes on; the report is still
/// written at the end).
pub struct RecorderWatch<'a, W: std::io::Write + std::io::Seek> {
    /// The recorder watched.
    pub recorder: Option<&'a spinetwin_recording::record::Recorder<W>>,
    /// Whether the failure was reported.
    pub warned: bool,
}

impl<W: std::io::Write + std::io::Seek> spinetwin_core::scan_loop::ScanObserver
    for RecorderWatch<'_, W>
{
    fn on_cycle(&mut self, r: &spinetwin_core::controller::CycleRecord) {
        if self.warned {
            return;
        }
        if let Some(why) = self.recorder.and_then(|rec| rec.failure()) {
            self.warned = true;
            errln!(
                "  warning: the recording failed at t = {:.2} s: {why}; the scan goes on, the report will be written",
                r.t
            );
        }
    }
}

/// After the report is written: close the Rerun stream and finish the recording, each
/// failure said (with `failures`, those found before), as one error that says the
/// report was written.
pub fn finish_outputs(
    outlets: crate::outlets::Outlets,
    recorder: Option<Recorder<spinetwin_recording::record::SyncedFile>>,
    record_path: Option<&std::path::Path>,
    mut failures: Vec<String>,
) -> Result<()> {
    if let Err(e) = outlets.finish() {
        failures.push(format!("{e:#}"));
    }
    if let (Some(rec), Some(path)) = (recorder, record_path) {
        match rec.finish() {
            Ok(n) => outln!("  recorded {n} messages to {}", path.display()),
            Err(e) => failures.push(format!(
                "recording {}: {}",
                path.display(),
                spinetwin_core::hal::error_chain(&e)
            )),
        }
    }
    if !failures.is_empty() {
        anyhow::bail!("{} (the report was written)", failures.join("; "));
    }
    Ok(())
}

/// Where `--rrd`, `--spawn` or `--connect` send the Rerun stream, if anywhere.
pub fn rerun_sink(args: &ScanArgs) -> Option<crate::viz::Sink> {
    match (&args.rrd, args.spawn, &args.connect) {
        (Some(p), _, _) => Some(crate::viz::Sink::File(p.clone())),
        (None, true, _) => Some(crate::viz::Sink::Spawn),
        (None, false, Some(url)) => Some(crate::viz::Sink::Connect(url.clone())),
        (None, false, None) => None,
    }
}
