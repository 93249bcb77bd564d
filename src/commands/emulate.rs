//! `spinetwin emulate --scenario F`: the twin's protocol emulators as a standalone
//! process on loopback (a UR controller over RTDE and the script interface, the FT300
//! over the URCap socket and a pseudo-terminal, OpenIGTLink frames), so existing UR,
//! FT300 or OpenIGTLink software, or `scan --backend hw`, can be pointed at the twin.

use crate::scenario_arg;
use anyhow::{Context, Result};
use clap::Args;
use spinetwin_emulate::{Emulator, EmulatorConfig};
use spinetwin_protocols::ur::Generation;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Arguments of `spinetwin emulate`.
#[derive(Args, Debug)]
pub struct EmulateArgs {
    /// Scenario file (TOML); the embedded default (moderate) when omitted.
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Emulate a CB3 controller (125 Hz, version 3) instead of an e-Series (500 Hz).
    #[arg(long)]
    pub cb3: bool,
    /// Take any free ports instead of the standard ones (30004, 30002, 63351, 18944,
    /// 4100).
    #[arg(long)]
    pub any_port: bool,
    /// No pseudo-terminal for the FT300 Modbus stream.
    #[arg(long)]
    pub no_serial: bool,
    /// Blank frames instead of rendered ones (less CPU).
    #[arg(long)]
    pub no_render: bool,
    /// Write a rig file pointing at these emulators here (for `scan --backend hw`).
    #[arg(long)]
    pub write_rig: Option<PathBuf>,
    /// Stop after this many seconds (default: run until Ctrl-C).
    #[arg(long)]
    pub duration_s: Option<f64>,
}

/// A rig file for the emulators' ports.
fn rig_text(ports: &spinetwin_emulate::Ports, generation: Generation) -> String {
    let (link, serial) = match &ports.ft_serial {
        Some(p) => ("serial", format!("serial_path = \"{p}\"\n")),
        None => ("urcap", String::new()),
    };
    let g = match generation {
        Generation::Cb3 => "cb3",
        Generation::ESeries => "e-series",
    };
    format!(
        "# Rig file for the spinetwin emulators (simulated rig, loopback).
name = \"spinetwin-emulator\"

[robot]
host = \"127.0.0.1\"
# generation: read from the controller version ({g} here)
rtde_port = {}
script_port = {}
dashboard_port = {}
# The emulated controller shares this computer's cores with the simulation and its
# renderer, and the control loop shares them too: allow more than a real rig's 0.1 s
# between state packages and between commands.
link_timeout_s = 0.25
watchdog_hz = 5

[force]
link = \"{link}\"
# The emulator has no operator at the probe to push it: the mounting check is
# tested against the emulator in tests/hil_mounting.rs, and runs on a real rig.
verify_mounting = false
{serial}urcap_port = {}

[frames]
source = \"openigtlink\"
host = \"127.0.0.1\"
port = {}
# or the Sonoptek-style WebSocket stream:
# source = \"sonoptek\"
# port = {}
",
        ports.rtde, ports.script, ports.dashboard, ports.urcap, ports.igtl, ports.sonoptek
    )
}

/// Run the subcommand.
pub fn run(args: EmulateArgs) -> Result<()> {
    let scenario = scenario_arg::load(args.scenario.as_deref())?;
    let generation = if args.cb3 {
        Generation::Cb3
    } else {
        Generation::ESeries
    };
    let std_port = |p: u16| if args.any_port { 0 } else { p };
    let cfg = EmulatorConfig {
        rtde_port: std_port(spinetwin_protocols::rtde::PORT),
        script_port: std_port(spinetwin_protocols::ur::program::SCRIPT_PORT),
        dashboard_port: std_port(spinetwin_protocols::ur::dashboard::PORT),
        // A controller takes programs on its primary and real-time interfaces too
        // (other clients, SDU's ur_rtde for one, send theirs to 30003).
        more_script_ports: if args.any_port {
            Vec::new()
        } else {
            vec![30001, 30003]
        },
        urcap_port: std_port(spinetwin_protocols::ft300::urcap::PORT),
        igtl_port: std_port(spinetwin_protocols::igtl::PORT),
        sonoptek_port: std_port(spinetwin_protocols::sonoptek::PORT),
        ft_serial: !args.no_serial,
        render: !args.no_render,
        generation,
        ..EmulatorConfig::default()
    };
    let emu = Emulator::start(&scenario, &cfg).context("starting the emulators")?;
    let p = emu.ports().clone();
    outln!(
        "spinetwin emulators for `{}` (simulated rig) on 127.0.0.1:",
        scenario.name
    );
    outln!(
        "  UR controller ({generation:?}): RTDE {}, script interface {}, dashboard server {}",
        p.rtde,
        p.script,
        p.dashboard
    );
    outln!("  FT300: URCap socket {}", p.urcap);
    if let Some(s) = &p.ft_serial {
        outln!("  FT300: Modbus RTU stream on {s} (19200 8N1, slave 9)");
    }
    outln!("  OpenIGTLink IMAGE server {}", p.igtl);
    outln!(
        "  Sonoptek-style WebSocket frames ws://127.0.0.1:{}/",
        p.sonoptek
    );
    if let Some(path) = &args.write_rig {
        std::fs::write(path, rig_text(&p, generation))
            .with_context(|| format!("writing {}", path.display()))?;
        outln!("  rig file written to {}", path.display());
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = Arc::clone(&stop);
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("installing the Ctrl-C handler")?;
    }
    outln!(
        "running until Ctrl-C{}",
        match args.duration_s {
            Some(s) => format!(" or {s} s"),
            None => String::new(),
        }
    );
    let t0 = Instant::now();
    while !stop.load(Ordering::Relaxed)
        && args
            .duration_s
            .is_none_or(|d| t0.elapsed().as_secs_f64() < d)
    {
        std::thread::sleep(Duration::from_millis(50));
    }
    let s = emu.stop().context("the emulators failed")?;
    outln!(
        "  ran {:.1} s of simulation in {:.1} s: {} RTDE packages, {} force samples, {} frames sent; {} scripts from other clients (held the arm, not interpreted), {} discarded",
        s.seconds,
        t0.elapsed().as_secs_f64(),
        s.rtde_packages,
        s.ft_samples,
        s.frames,
        s.foreign_scripts,
        s.rejected_scripts
    );
    if let Some(why) = &s.last_rejection {
        outln!("  the last discarded script: {why}");
    }
    if s.ignored_inputs > 0 {
        outln!(
            "  {} RTDE input packages came before Start and were not taken",
            s.ignored_inputs
        );
    }
    if !s.dashboard_commands.is_empty() {
        outln!("  dashboard commands: {}", s.dashboard_commands.join(", "));
    }
    if let Some(p) = &s.program {
        outln!("  the program loaded at the end: {p}");
    }
    if let Some(why) = s.program_stop {
        outln!("  the control program last stopped: {why}");
    }
    Ok(())
}
