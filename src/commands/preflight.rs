//! `spinetwin preflight --rig RIG.toml`: connect the rig's devices and print the
//! checklist, without moving the arm (its control program is sent and holds it at
//! rest). `--frames-only` checks the frame source alone.

use anyhow::{Context, Result, bail};
use clap::Args;
use spinetwin_hw::clock::WallClock;
use spinetwin_hw::preflight::{Check, HwRig, check_frames, connect_frames};
use spinetwin_hw::rig::RigConfig;
use std::path::PathBuf;

/// Ask the operator for a push of the mounting check, on the terminal.
pub fn ask_push(axis: spinetwin_hw::mounting_check::PushAxis) {
    use std::io::Write;
    outln!("  >> mounting check: {}", axis.instruction());
    let _ = std::io::stdout().flush();
}

/// Arguments of `spinetwin preflight`.
#[derive(Args, Debug)]
pub struct PreflightArgs {
    /// The rig file.
    #[arg(long)]
    pub rig: PathBuf,
    /// Check only the frame source (no robot, no sensor).
    #[arg(long)]
    pub frames_only: bool,
    /// How long to watch the devices (s).
    #[arg(long, default_value_t = 1.0)]
    pub seconds: f64,
}

/// Print the checklist; fails unless every line passed.
pub fn print(checks: &[Check]) -> Result<()> {
    for c in checks {
        outln!(
            "  [{}] {}: {}",
            if c.ok { " ok " } else { "FAIL" },
            c.item,
            c.detail
        );
    }
    if checks.iter().any(|c| !c.ok) {
        bail!("preflight failed");
    }
    Ok(())
}

/// Run the subcommand.
pub fn run(args: PreflightArgs) -> Result<()> {
    let rig = RigConfig::load(&args.rig)?;
    if !(args.seconds > 0.0 && args.seconds <= 60.0) {
        bail!("--seconds {} must be above 0, at most 60", args.seconds);
    }
    outln!("preflight of rig `{}` ({}):", rig.name, args.rig.display());
    let checks = if args.frames_only {
        let mut frames =
            connect_frames(&rig, WallClock::new()).context("connecting the frame source")?;
        vec![check_frames(&mut frames, &rig, args.seconds, || {})]
    } else {
        let mut hw = HwRig::connect(&rig, WallClock::new())
            .context("connecting to the rig; nothing was moved")?;
        hw.preflight(&rig, args.seconds, &mut ask_push)
    };
    print(&checks)
}
