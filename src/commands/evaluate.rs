//! `spinetwin evaluate`: robotic against manual scans per scenario, as in the paper's
//! evaluation (simulated: synthetic patients, oracle localizer, simulated sonographer).

use anyhow::{Context, Result};
use clap::Args;
use image::{Rgb, RgbImage};
use spinetwin_core::procedure::ScanState;
use spinetwin_core::report::ScanReport;
use spinetwin_core::scan_loop::{FrameRecord, ScanObserver};
use spinetwin_sim::manual::run_manual_scan;
use spinetwin_sim::scan::run_sim_scan;
use spinetwin_sim::scenario::load_sim_scenario;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Arguments of `spinetwin evaluate`.
#[derive(Args, Debug)]
pub struct EvaluateArgs {
    /// Scenario files (one or more).
    #[arg(long = "scenario", required = true)]
    pub scenarios: Vec<PathBuf>,
    /// Output folder: evaluation.md, evaluation.csv, path_<scenario>.png.
    #[arg(long, default_value = "out/evaluate")]
    pub out: PathBuf,
}

/// The true spinous-process column per climb frame.
#[derive(Default)]
struct Columns(Vec<Option<f64>>);

impl ScanObserver for Columns {
    fn on_frame(&mut self, f: &FrameRecord<'_>) {
        if f.state == ScanState::Scan {
            self.0.push(f.truth.and_then(|t| t.sp_px).map(|p| p.0));
        }
    }
}

fn opt(v: Option<f64>, d: usize) -> String {
    v.map_or("-".into(), |v| format!("{v:.d$}"))
}

fn spa(r: &ScanReport) -> String {
    r.measured.as_ref().map_or("-".into(), |m| {
        m.spa_deg
            .iter()
            .map(|v| opt(*v, 1))
            .collect::<Vec<_>>()
            .join(" / ")
    })
}

fn plot(robot: &[Option<f64>], manual: &[Option<f64>], path: &std::path::Path) -> Result<()> {
    let (w, h, m) = (900u32, 320u32, 20u32);
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    let n = robot.len().max(manual.len()).max(2) as f64;
    let px = |i: usize| m as f64 + i as f64 / (n - 1.0) * f64::from(w - 2 * m);
    let py = |u: f64| f64::from(m) + u / 640.0 * f64::from(h - 2 * m);
    for x in m..w - m {
        img.put_pixel(x, py(320.0) as u32, Rgb([40, 170, 40]));
    }
    for (series, colour) in [(manual, Rgb([220, 60, 60])), (robot, Rgb([40, 80, 220]))] {
        for (i, u) in series.iter().enumerate() {
            if let Some(u) = u {
                let (x, y) = (px(i) as u32, py(u.clamp(0.0, 639.0)) as u32);
                img.put_pixel(x.min(w - 1), y.min(h - 1), colour);
                img.put_pixel((x + 1).min(w - 1), y.min(h - 1), colour);
            }
        }
    }
    img.save(path)
        .with_context(|| format!("writing {}", path.display()))
}

/// Run the subcommand.
pub fn run(args: EvaluateArgs) -> Result<()> {
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let mut md = String::from(
        "# Robotic against manual scans (simulated)\n\nSynthetic patients, oracle localizer, simulated sonographer; deviation of the true spinous process from the image centre.\n\n| scenario | operator | deviation mean (px) | mean abs (mm) | STD (px) | STD (mm) | force RMS error (N) | force max (N) | SPA measured (deg) | SPA true (deg) | Cobb (deg) |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let mut figures = String::new();
    let mut csv = String::from(
        "scenario,operator,deviation_mean_px,deviation_mean_abs_mm,deviation_std_px,deviation_std_mm,force_rms_error_n,force_max_n,spa_measured_deg,spa_true_deg\n",
    );
    for path in &args.scenarios {
        let s = load_sim_scenario(path)?;
        let (mut cr, mut cm) = (Columns::default(), Columns::default());
        let robot = run_sim_scan(&s, &mut cr).context("robotic scan")?.report;
        let manual = run_manual_scan(&s, &Default::default(), &mut cm)
            .context("manual scan")?
            .report;
        for (label, r) in [("robot", &robot), ("manual", &manual)] {
            let truth = r.truth.as_ref().map_or("-".into(), |t| {
                t.spa_deg
                    .iter()
                    .map(|v| format!("{v:.1}"))
                    .collect::<Vec<_>>()
                    .join(" / ")
            });
            let cobb = r.truth.as_ref().map_or("-".into(), |t| {
                t.cobb_deg
                    .iter()
                    .map(|v| format!("{v:.1}"))
                    .collect::<Vec<_>>()
                    .join(" / ")
            });
            let _ = writeln!(
                md,
                "| {} | {label} | {} | {} | {} | {} | {} | {} | {} | {truth} | {cobb} |",
                s.name,
                opt(r.deviation_mean_px, 1),
                opt(r.deviation_mean_abs_mm, 2),
                opt(r.deviation_std_px, 1),
                opt(r.deviation_std_mm, 2),
                opt(r.force_rms_error_n, 2),
                opt(r.force_max_n, 1),
                spa(r)
            );
            let _ = writeln!(
                csv,
                "{},{label},{},{},{},{},{},{},{},{}",
                s.name,
                opt(r.deviation_mean_px, 3),
                opt(r.deviation_mean_abs_mm, 4),
                opt(r.deviation_std_px, 3),
                opt(r.deviation_std_mm, 4),
                opt(r.force_rms_error_n, 4),
                opt(r.force_max_n, 3),
                spa(r).replace(" / ", ";"),
                truth.replace(" / ", ";")
            );
        }
        let figure = args.out.join(format!("path_{}.png", s.name));
        plot(&cr.0, &cm.0, &figure)?;
        let _ = writeln!(figures, "\n![{}](path_{}.png)", s.name, s.name);
        println!(
            "{}: robot |dev| {} mm, manual |dev| {} mm; figure {}",
            s.name,
            opt(robot.deviation_mean_abs_mm, 2),
            opt(manual.deviation_mean_abs_mm, 2),
            figure.display()
        );
    }
    md.push_str(&figures);
    md.push_str("\nFigures: the true spinous-process column frame by frame (blue robot, red manual) against the image centre (green), as in the paper's figures.\n");
    std::fs::write(args.out.join("evaluation.md"), &md).context("writing evaluation.md")?;
    std::fs::write(args.out.join("evaluation.csv"), &csv).context("writing evaluation.csv")?;
    print!("{md}");
    Ok(())
}
