//! `spinetwin bench`: the real-time factor of simulated closed-loop scans.

use crate::scenario_arg;
use anyhow::{Context, Result};
use clap::Args;
use spinetwin_sim::scan::run_sim_scan;
use std::path::PathBuf;

/// Arguments of `spinetwin bench`.
#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Scenario file (TOML); the embedded default (moderate) when omitted.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Number of scans to time.
    #[arg(long, default_value_t = 5)]
    pub runs: usize,
    /// Time the B-mode renderer instead: frames per second with the scenario's probe and
    /// imaging settings (the default: 640x480, 256 lines).
    #[arg(long)]
    pub render: bool,
}

fn bench_render(scenario: &spinetwin_sim::scenario::SimScenario, runs: usize) -> Result<()> {
    use spinetwin_sim::anatomy::Anatomy;
    use spinetwin_sim::render::{RenderParams, Renderer, Scene, probe_on_skin};
    let a = Anatomy::generate(&scenario.patient);
    let build = std::time::Instant::now();
    let scene = Scene::new(&a).context("building the tissue meshes")?;
    let params = RenderParams::for_probe(&scenario.probe, &scenario.sim.imaging, 0);
    let renderer = Renderer::new(scene, params);
    outln!(
        "scene and renderer built in {:.0} ms",
        build.elapsed().as_secs_f64() * 1e3
    );
    // A climb from S1 to T1 along the midline, 100 frames per run.
    let (y0, y1) = (a.vertebrae[0].sp_tip.y, a.vertebrae[17].sp_tip.y);
    let poses: Vec<_> = (0..100)
        .map(|k| {
            let y = y0 + (y1 - y0) * f64::from(k) / 99.0;
            probe_on_skin(&a, a.back.midline(y).x, y, 0.003, 0.0)
        })
        .collect();
    let mut img = vec![0u8; params.width_px as usize * params.height_px as usize];
    let mut fps = Vec::new();
    // FNV-1a over every frame of a run: two builds that render the same frames print
    // the same checksum.
    let mut checksum = 0xcbf2_9ce4_8422_2325u64;
    for i in 0..runs {
        let t = std::time::Instant::now();
        for p in &poses {
            renderer.render(p, &mut img);
            if i == 0 {
                checksum = img.iter().fold(checksum, |h, &b| {
                    (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
                });
            }
        }
        let f = poses.len() as f64 / t.elapsed().as_secs_f64();
        outln!(
            "  run {}: {:.0} frames/s ({:.2} ms per frame)",
            i + 1,
            f,
            1e3 / f
        );
        fps.push(f);
    }
    let single = fps[0];
    fps.sort_by(f64::total_cmp);
    outln!(
        "renderer: {}x{}, {} lines: single run {single:.0} frames/s, median of {runs} {:.0} frames/s",
        params.width_px,
        params.height_px,
        params.lines,
        fps[fps.len() / 2]
    );
    outln!("frames checksum {checksum:016x}");
    Ok(())
}

/// Run the subcommand.
pub fn run(args: BenchArgs) -> Result<()> {
    let scenario = scenario_arg::load(args.scenario.as_deref())?;
    let runs = args.runs.max(1);
    if args.render {
        return bench_render(&scenario, runs);
    }
    outln!(
        "benchmark: {} closed-loop scans of `{}` (simulation, oracle localizer, {} Hz physics), {} CPU threads available",
        runs,
        scenario.name,
        scenario.sim.physics_hz,
        std::thread::available_parallelism().map_or(1, |n| n.get())
    );
    let mut factors = Vec::with_capacity(runs);
    for i in 0..runs {
        let r = run_sim_scan(&scenario, &mut ())
            .context("simulation failed")?
            .report;
        outln!(
            "  run {}: {:.1} s simulated in {:.3} s wall: {:.1}x real time{}",
            i + 1,
            r.sim_time_s,
            r.wall_time_s,
            r.realtime_factor,
            if r.completed {
                ""
            } else {
                " (scan did not complete)"
            }
        );
        factors.push(r.realtime_factor);
    }
    let single = factors[0];
    factors.sort_by(f64::total_cmp);
    let median = factors[factors.len() / 2];
    outln!("real-time factor: single run {single:.1}x, median of {runs} {median:.1}x");
    Ok(())
}
