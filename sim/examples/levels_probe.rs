//! Print, per climb frame of one generated patient, the detection and the true level:
//! a look at what the perception could count levels from. Simulated.
//!
//! `cargo run --release -p spinetwin-sim --example levels_probe -- SEED INDEX`

use spinetwin_core::controller::CycleRecord;
use spinetwin_core::procedure::ScanState;
use spinetwin_core::scan_loop::{FrameRecord, ScanObserver};
use spinetwin_sim::cohort::clinical_patient;
use spinetwin_sim::scan::run_sim_scan;

struct Print {
    climbed: f64,
    counted: String,
}

impl ScanObserver for Print {
    fn on_cycle(&mut self, r: &CycleRecord) {
        self.climbed = r.scanned_length;
        self.counted = r.level.to_string();
    }
    fn on_frame(&mut self, f: &FrameRecord<'_>) {
        if f.state != ScanState::Scan {
            return;
        }
        let (v, c) = f
            .detection
            .map_or((f64::NAN, 0.0), |d| (d.v_px, d.confidence));
        let truth = f
            .truth
            .and_then(|t| t.level)
            .map_or("-".into(), |l| l.to_string());
        let seen = f.truth.and_then(|t| t.sp_px).is_some();
        println!(
            "{:.4} {:.1} {:.2} {} {} {}",
            self.climbed, v, c, seen as u8, truth, self.counted
        );
    }
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seed: u64 = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(1601);
    let index: usize = args.get(2).and_then(|a| a.parse().ok()).unwrap_or(0);
    let s = clinical_patient(seed, index);
    let mut p = Print {
        climbed: 0.0,
        counted: String::new(),
    };
    match run_sim_scan(&s, &mut p) {
        Ok(r) => eprintln!(
            "completed {} counted {:?} truth {:?}",
            r.report.completed, r.report.levels_counted, r.report.top_level_truth
        ),
        Err(e) => eprintln!("{e}"),
    }
}
