//! Where a scan is watched while it runs, besides its own outputs: the Rerun stream
//! (`--rrd`, `--spawn`, `--connect`), the OpenIGTLink server (`--igtl-serve`) and the
//! wall-clock pace (`--realtime`). One observer for every backend.

use crate::commands::scan::args::{ScanArgs, rerun_sink};
use crate::igtl_serve::IgtlStream;
use crate::pace::Pacer;
use crate::viz::{PatientScene, RerunLogger};
use anyhow::{Context, Result};
use spinetwin_core::controller::CycleRecord;
use spinetwin_core::probe::ProbeGeometry;
use spinetwin_core::procedure::Transition;
use spinetwin_core::scan_loop::{FrameRecord, FrameRejection, ScanObserver};

/// The live outlets of one scan.
pub struct Outlets {
    /// The Rerun stream.
    pub viz: Option<RerunLogger>,
    igtl: Option<IgtlStream>,
    pace: Option<Pacer>,
}

impl Outlets {
    /// Open what `args` asks for. `realtime_clock`: the scan runs on the wall clock
    /// (hardware), so the Rerun stream drops what it cannot take in time.
    pub fn open(
        args: &ScanArgs,
        geometry: ProbeGeometry,
        patient: Option<PatientScene>,
        realtime_clock: bool,
    ) -> Result<Self> {
        let igtl = match &args.igtl_serve {
            Some(addr) => {
                let s = IgtlStream::bind(addr, geometry)
                    .with_context(|| format!("--igtl-serve {addr}"))?;
                outln!(
                    "  OpenIGTLink: serving {} and {} on {}",
                    crate::igtl_serve::IMAGE_REFERENCE,
                    crate::igtl_serve::PROBE_TO_REFERENCE,
                    s.local_addr()
                );
                Some(s)
            }
            None => None,
        };
        let viz = rerun_sink(args)
            .map(|s| RerunLogger::new(&s, geometry, patient, realtime_clock))
            .transpose()?;
        Ok(Self {
            viz,
            igtl,
            pace: args.realtime.then(Pacer::new),
        })
    }

    /// Close the stream and the server; the Rerun stream's failure, if any.
    pub fn finish(self) -> Result<()> {
        if let Some(s) = self.igtl {
            let st = s.finish();
            outln!(
                "  OpenIGTLink: {} clients, {} messages sent, {} dropped by slow clients",
                st.clients,
                st.queued,
                st.dropped
            );
        }
        match self.viz {
            Some(v) => v.finish(),
            None => Ok(()),
        }
    }
}

impl ScanObserver for Outlets {
    fn on_frame(&mut self, f: &FrameRecord<'_>) {
        self.viz.on_frame(f);
        self.igtl.on_frame(f);
    }
    fn on_rejected_frame(&mut self, t: f64, r: &FrameRejection) {
        self.viz.on_rejected_frame(t, r);
    }
    fn on_cycle(&mut self, c: &CycleRecord) {
        self.viz.on_cycle(c);
        self.igtl.on_cycle(c);
        // Last: the others have what this cycle showed before the wait.
        self.pace.on_cycle(c);
    }
    fn on_transition(&mut self, t: &Transition) {
        self.viz.on_transition(t);
        self.igtl.on_transition(t);
    }
}
