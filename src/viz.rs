//! Streaming a scan to Rerun: one observer on the control loop, on the scan's own
//! timeline (`scan_time`: simulated time in simulation, the wall on hardware).
//!
//! Entities: `robot/tcp` (probe pose, base frame), `us/frame` (B-mode image),
//! `us/detection` and `us/estimate` (the raw detection and the Kalman estimate on the
//! image), `tracking/detection_px`, `tracking/estimate_px`, `tracking/confidence`,
//! `force_n` (measured, setpoint), `moment_nm` (pitch, roll), `command_mm_s` (commanded
//! TCP velocity x, y, z), `procedure` (state transitions as text log),
//! `spine/path` (accepted detections placed in space, base frame).
//!
//! The SDK sends from its own thread; a log call queues and returns, so a slow viewer
//! does not hold the loop up. Errors while logging are counted, reported once at the end.

use anyhow::{Context, Result};
use spinetwin_core::controller::CycleRecord;
use spinetwin_core::probe::ProbeGeometry;
use spinetwin_core::procedure::Transition;
use spinetwin_core::scan_loop::{FrameRecord, ScanObserver};

/// Where the stream goes.
#[derive(Clone, Debug)]
pub enum Sink {
    /// An .rrd file.
    File(std::path::PathBuf),
    /// A viewer started for the purpose (needs `rerun` on the PATH).
    Spawn,
    /// A running viewer at this gRPC URL.
    Connect(String),
}

/// The Rerun logging layer.
pub struct RerunLogger {
    rec: rerun::RecordingStream,
    geometry: ProbeGeometry,
    path: Vec<[f32; 3]>,
    errors: usize,
    first_error: Option<String>,
}

impl RerunLogger {
    /// Open the stream.
    pub fn new(sink: &Sink, geometry: ProbeGeometry) -> Result<Self> {
        let builder = rerun::RecordingStreamBuilder::new("spinetwin");
        let rec = match sink {
            Sink::File(p) => builder
                .save(p)
                .with_context(|| format!("opening {} for Rerun", p.display()))?,
            Sink::Spawn => builder
                .spawn()
                .context("starting a Rerun viewer (is `rerun` installed?)")?,
            Sink::Connect(url) => builder
                .connect_grpc_opts(url.clone())
                .with_context(|| format!("connecting to the Rerun viewer at {url}"))?,
        };
        Ok(Self {
            rec,
            geometry,
            path: Vec::new(),
            errors: 0,
            first_error: None,
        })
    }

    fn check<E: std::fmt::Display>(&mut self, r: Result<(), E>) {
        if let Err(e) = r {
            self.errors += 1;
            if self.first_error.is_none() {
                self.first_error = Some(e.to_string());
            }
        }
    }

    fn scalar(&mut self, path: &str, v: f64) {
        if v.is_finite() {
            let r = self.rec.log(path, &rerun::Scalars::single(v));
            self.check(r);
        }
    }

    /// Flush the stream; reports the logging errors, if any.
    pub fn finish(mut self) -> Result<()> {
        if !self.path.is_empty() {
            let r = self.rec.log_static(
                "spine/path_final",
                &rerun::LineStrips3D::new([self.path.clone()]),
            );
            self.check(r);
        }
        self.rec
            .flush_blocking()
            .context("flushing the Rerun stream")?;
        if let Some(e) = self.first_error {
            anyhow::bail!("{} Rerun log calls failed, the first: {e}", self.errors);
        }
        Ok(())
    }
}

impl ScanObserver for RerunLogger {
    fn on_frame(&mut self, f: &FrameRecord<'_>) {
        self.rec.set_duration_secs("scan_time", f.frame.t);
        let img = rerun::Image::from_l8(
            f.frame.pixels().to_vec(),
            [f.frame.width(), f.frame.height()],
        );
        let r = self.rec.log("us/frame", &img);
        self.check(r);
        if let Some(d) = f.detection {
            let r = self.rec.log(
                "us/detection",
                &rerun::Points2D::new([(d.u_px as f32, d.v_px as f32)]).with_radii([6.0]),
            );
            self.check(r);
            self.scalar("tracking/detection_px", d.u_px);
            self.scalar("tracking/confidence", d.confidence);
            let v = d.v_px;
            let r = self.rec.log(
                "us/estimate",
                &rerun::Points2D::new([(f.track.estimate_px as f32, v as f32)]).with_radii([4.0]),
            );
            self.check(r);
            if f.track.accepted {
                let p = f.arm.base_from_tcp * self.geometry.tcp_from_image(d.u_px, d.v_px);
                self.path.push([p.x as f32, p.y as f32, p.z as f32]);
                let r = self.rec.log(
                    "spine/path",
                    &rerun::Points3D::new([[p.x as f32, p.y as f32, p.z as f32]])
                        .with_radii([0.002]),
                );
                self.check(r);
            }
        }
        self.scalar("tracking/estimate_px", f.track.estimate_px);
        let t = f.arm.base_from_tcp.translation.vector;
        let q = f.arm.base_from_tcp.rotation.coords;
        let r = self.rec.log(
            "robot/tcp",
            &rerun::Transform3D::from_translation_rotation(
                [t.x as f32, t.y as f32, t.z as f32],
                rerun::Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32]),
            ),
        );
        self.check(r);
    }

    fn on_cycle(&mut self, c: &CycleRecord) {
        self.rec.set_duration_secs("scan_time", c.t);
        // One row per entity per cycle: measured and setpoint together, the two moments
        // together, the three command components together (fewer calls, same data).
        let force = [c.force_n.unwrap_or(f64::NAN), c.setpoint_n];
        let r = self.rec.log("force_n", &rerun::Scalars::new(force));
        self.check(r);
        if let Some(w) = c.wrench_tcp {
            let r = self
                .rec
                .log("moment_nm", &rerun::Scalars::new([w.torque.x, w.torque.y]));
            self.check(r);
        }
        let v = c.command_tcp.linear * 1e3;
        let r = self
            .rec
            .log("command_mm_s", &rerun::Scalars::new([v.x, v.y, v.z]));
        self.check(r);
    }

    fn on_transition(&mut self, t: &Transition) {
        self.rec.set_duration_secs("scan_time", t.t);
        let r = self.rec.log(
            "procedure",
            &rerun::TextLog::new(format!("{} -> {}: {}", t.from, t.to, t.reason)),
        );
        self.check(r);
    }
}
