//! `spinetwin scan`: one closed-loop scan, with a progress bar, a summary table and a
//! JSON report.

use crate::localizer_arg::{self, LocalizerChoice};
use crate::scenario_arg;
use anyhow::{Context, Result, bail};
use clap::{Args, ValueEnum};
use indicatif::{ProgressBar, ProgressStyle};
use spinetwin_core::controller::CycleRecord;
use spinetwin_core::procedure::Transition;
use spinetwin_core::report::ScanReport;
use spinetwin_core::scan_loop::ScanObserver;
use spinetwin_sim::anatomy::Anatomy;
use spinetwin_sim::scan::run_sim_scan_recorded;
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
    #[arg(long, default_value = "out/scan/report.json")]
    pub report: PathBuf,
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
}

/// Drives the progress bar from the control loop's records.
struct Progress {
    bar: ProgressBar,
    viz: Option<crate::viz::RerunLogger>,
    trace: Option<std::io::BufWriter<std::fs::File>>,
    truth_u: Option<f64>,
}

impl ScanObserver for Progress {
    fn on_frame(&mut self, f: &spinetwin_core::scan_loop::FrameRecord<'_>) {
        self.viz.on_frame(f);
        self.truth_u = f.frame.truth.and_then(|t| t.sp_px).map(|p| p.0);
    }
    fn on_cycle(&mut self, r: &CycleRecord) {
        self.viz.on_cycle(r);
        if let Some(w) = self.trace.as_mut() {
            use std::io::Write;
            let wr = r.wrench_tcp.unwrap_or_default();
            let c = &r.command_tcp;
            let p = &r.position_init;
            // A failed trace write is reported once at the end by the flush.
            let _ = writeln!(
                w,
                "{:.4},{},{},{:.3},{:.3},{:.4},{:.4},{:.4},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{:.2},{},{:.5},{:.5},{:.5}",
                r.t,
                r.state,
                r.level,
                r.force_n.unwrap_or(f64::NAN),
                r.setpoint_n,
                wr.torque.x,
                wr.torque.y,
                wr.force.y,
                c.linear.x,
                c.linear.y,
                c.linear.z,
                c.angular.x,
                c.angular.y,
                c.angular.z,
                r.estimate_px,
                self.truth_u.map_or(String::new(), |u| format!("{u:.2}")),
                p.x,
                p.y,
                p.z
            );
        }
        self.bar
            .set_position((r.scanned_length * 1e3).max(0.0) as u64);
        self.bar.set_message(format!(
            "{} {} {:.1} N",
            r.state,
            r.level,
            r.force_n.unwrap_or(0.0)
        ));
    }
    fn on_transition(&mut self, t: &Transition) {
        self.viz.on_transition(t);
        let line = format!("  t={:7.2} s  {} -> {}: {}", t.t, t.from, t.to, t.reason);
        self.bar.suspend(|| println!("{line}"));
    }
}

fn fmt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".to_owned(), |v| format!("{v:.digits$}"))
}

/// The summary's heading line.
fn summary_heading(r: &ScanReport) -> String {
    let what = match r.backend.as_str() {
        "replay" => "a recorded stream played back",
        "hw" => "live devices of the rig file",
        _ => "simulated: synthetic patient and images",
    };
    format!(
        "scan of `{}` on the {} backend ({what}; localizer {})",
        r.scenario, r.backend, r.localizer
    )
}

/// Print the summary table.
pub fn print_summary(r: &ScanReport) {
    println!("{}", summary_heading(r));
    for (k, v) in summary_rows(r) {
        println!("  {k:<38} {v}");
    }
}

/// The angles of the summary, as the viewer shows them beside the coronal image.
fn angles_text(r: &ScanReport) -> String {
    let mut s = summary_heading(r);
    s.push_str("\n\n");
    for (k, v) in summary_rows(r) {
        if k.contains("SPA") || k.contains("angle") {
            s.push_str(&format!("{k}: {v}\n"));
        }
    }
    s
}

/// The summary table's rows.
fn summary_rows(r: &ScanReport) -> Vec<(&'static str, String)> {
    vec![
        ("completed", r.completed.to_string()),
        (
            "abort reason",
            r.abort_reason.clone().unwrap_or_else(|| "-".into()),
        ),
        ("scanned length", format!("{:.0} mm", r.scanned_length_mm)),
        (
            "top level (reached / counted / true)",
            format!(
                "{} / {} / {}",
                r.top_level_reached.map_or("-".into(), |l| l.to_string()),
                r.levels_counted.map_or("-".into(), |l| l.to_string()),
                r.top_level_truth.map_or("-".into(), |l| l.to_string())
            ),
        ),
        ("frames", r.frames.to_string()),
        (
            "deviation from centre (truth)",
            format!(
                "mean {} mm, mean |.| {} mm, std {} mm ({} / {} / {} px)",
                fmt(r.deviation_mean_mm, 2),
                fmt(r.deviation_mean_abs_mm, 2),
                fmt(r.deviation_std_mm, 2),
                fmt(r.deviation_mean_px, 1),
                fmt(r.deviation_mean_abs_px, 1),
                fmt(r.deviation_std_px, 1)
            ),
        ),
        (
            "deviation of the Kalman path",
            format!("mean |.| {} mm", fmt(r.estimate_deviation_mean_abs_mm, 2)),
        ),
        (
            "force RMS error / max",
            format!(
                "{} N / {} N",
                fmt(r.force_rms_error_n, 2),
                fmt(r.force_max_n, 1)
            ),
        ),
        (
            "contact lost (total / longest)",
            format!("{:.2} s / {:.2} s", r.contact_lost_s, r.contact_lost_max_s),
        ),
        (
            "truth Cobb / SPA",
            r.truth.as_ref().map_or("-".into(), |t| {
                format!("{:.1?} deg / {:.1?} deg", t.cobb_deg, t.spa_deg)
            }),
        ),
        (
            "SPA measured on the path",
            r.measured.as_ref().map_or("-".into(), |m| {
                let v: Vec<String> = m
                    .spa_deg
                    .iter()
                    .map(|a| a.map_or("-".into(), |a| format!("{a:.1}")))
                    .collect();
                format!("[{}] deg", v.join(", "))
            }),
        ),
        (
            "lamina-line angle (coronal image)",
            r.measured.as_ref().and_then(|m| m.lamina.as_ref()).map_or(
                "- (needs --out)".into(),
                |l| {
                    let v: Vec<String> = l
                        .angle_deg
                        .iter()
                        .map(|a| a.map_or("-".into(), |a| format!("{a:.1}")))
                        .collect();
                    format!("[{}] deg from {} vertebrae", v.join(", "), l.pairs)
                },
            ),
        ),
        (
            "time (sim / wall)",
            format!(
                "{:.1} s / {:.2} s, {:.0}x real time",
                r.sim_time_s, r.wall_time_s, r.realtime_factor
            ),
        ),
    ]
}

/// The MCAP recorder `--record FILE` asks for, with the scenario stored in it.
pub fn open_recorder(
    args: &ScanArgs,
    scenario: &spinetwin_core::config::Scenario,
) -> Result<Option<spinetwin_core::recording::record::Recorder<std::io::BufWriter<std::fs::File>>>>
{
    let Some(path) = &args.record else {
        return Ok(None);
    };
    let file =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let text = toml::to_string(scenario).context("the scenario as TOML")?;
    Ok(Some(spinetwin_core::recording::record::Recorder::new(
        std::io::BufWriter::new(file),
        &text,
    )?))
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

/// The simulated patient for the viewer, at rest.
fn patient_scene(anatomy: &Anatomy) -> crate::viz::PatientScene {
    let mesh = |m: &spinetwin_sim::mesh::TriMesh| crate::viz::Mesh {
        vertices: m
            .vertices
            .iter()
            .map(|v| [v.x as f32, v.y as f32, v.z as f32])
            .collect(),
        triangles: m.triangles.clone(),
    };
    crate::viz::PatientScene {
        base_from_patient: spinetwin_sim::world::base_from_patient_rest(anatomy),
        skin: mesh(&spinetwin_sim::anatomy::skin_display_mesh(anatomy)),
        spine: mesh(&anatomy.spine_mesh()),
    }
}

/// Run the subcommand.
pub fn run(args: ScanArgs) -> Result<()> {
    let mut scenario = scenario_arg::load(args.scenario.as_deref())?;
    if let Some(path) = &args.gains {
        scenario.gains = spinetwin_core::config::load_gains(path)?;
        scenario.check(&path.display().to_string())?;
    }
    if args.backend == Backend::Replay {
        return crate::commands::replay::run(&args);
    }
    if args.backend == Backend::Hw {
        return crate::commands::hw_scan::run(&args, scenario);
    }
    let mut localizer = if args.operator == Operator::Robot {
        Some(localizer_arg::build(
            args.localizer,
            args.model.as_deref(),
            &mut scenario,
        )?)
    } else {
        None
    };
    let anatomy = Anatomy::generate(&scenario.patient);
    let top = anatomy.vertebrae[scenario.scan.top.index()].sp_tip.y - anatomy.vertebrae[0].sp_tip.y;
    let length_mm = scenario.scan.length_mm.unwrap_or(top * 1e3).max(1.0);
    let bar = if args.quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(length_mm as u64)
    };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos:>4}/{len} mm  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let trace = match &args.trace {
        Some(path) => {
            use std::io::Write;
            let f = std::fs::File::create(path)
                .with_context(|| format!("creating {}", path.display()))?;
            let mut w = std::io::BufWriter::new(f);
            writeln!(
                w,
                "t,state,level,force_n,setpoint_n,mx,my,fy,vx,vy,vz,rx,ry,rz,estimate_px,truth_px,x_init,y_init,z_init"
            )?;
            Some(w)
        }
        None => None,
    };
    let viz = rerun_sink(&args)
        .map(|s| {
            crate::viz::RerunLogger::new(
                &s,
                spinetwin_core::probe::ProbeGeometry::from(&scenario.probe),
                Some(patient_scene(&anatomy)),
                false,
            )
        })
        .transpose()?;
    let mut progress = Progress {
        bar,
        viz,
        trace,
        truth_u: None,
    };
    let mut report_path = args.report.clone();
    let recorder = open_recorder(&args, &scenario)?;
    if recorder.is_some() && args.operator == Operator::Manual {
        bail!("--record records the robot's devices; the manual sweep has none");
    }
    let result = if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        scenario.sim.render = true;
        report_path = dir.join("report.json");
        if !(args.voxel_mm >= 0.1 && args.voxel_mm <= 5.0) {
            bail!("--voxel-mm {} must be from 0.1 to 5", args.voxel_mm);
        }
        let mut volume = crate::commands::outputs::recorder(&scenario, args.voxel_mm * 1e-3);
        let mut csv = crate::commands::outputs::PathCsv::create(dir)?;
        let mut result = {
            let observers: &mut [&mut dyn ScanObserver] =
                &mut [&mut progress, &mut volume, &mut csv];
            let localizer = localizer
                .as_deref_mut()
                .context("--out needs the robot operator")?;
            run_sim_scan_recorded(
                &scenario,
                localizer,
                &mut spinetwin_core::scan_loop::Fanout(observers),
                recorder.as_ref(),
            )
            .context("simulation failed")?
        };
        progress.bar.finish_and_clear();
        csv.finish()?;
        let coronal = crate::commands::outputs::write(dir, volume, &mut result)?;
        if let Some(v) = progress.viz.as_mut() {
            v.show_result(crate::viz::ResultView {
                t: result.report.sim_time_s,
                coronal,
                text: angles_text(&result.report),
            });
        }
        result
    } else if args.operator == Operator::Manual {
        spinetwin_sim::manual::run_manual_scan(&scenario, &Default::default(), &mut progress)
            .context("simulation failed")?
    } else {
        let localizer = localizer
            .as_deref_mut()
            .context("the robot operator needs a localizer")?;
        run_sim_scan_recorded(&scenario, localizer, &mut progress, recorder.as_ref())
            .context("simulation failed")?
    };
    progress.bar.finish_and_clear();
    if let Some(mut w) = progress.trace.take() {
        use std::io::Write;
        w.flush().context("writing the trace")?;
    }
    if let Some(v) = progress.viz.take() {
        v.finish()?;
    }
    if let (Some(rec), Some(path)) = (recorder, &args.record) {
        let n = rec.finish()?;
        println!("  recorded {n} messages to {}", path.display());
    }
    print_summary(&result.report);
    if let Some(dir) = report_path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let json = serde_json::to_string_pretty(&result.to_json()?)?;
    std::fs::write(&report_path, json)
        .with_context(|| format!("writing {}", report_path.display()))?;
    println!("  report written to {}", report_path.display());
    Ok(())
}
