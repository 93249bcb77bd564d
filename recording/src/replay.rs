//! Replaying a recording: devices that play the recorded stream back in time order, so
//! the same core (localizer, filter, procedure, metrics, reconstruction) runs on it with
//! no arm to move. Commands are accepted and dropped.

use super::{FRAME_ENCODING, TOPIC_ARM, TOPIC_CONFIG, TOPIC_FRAME, TOPIC_WRENCH};
use spinetwin_core::hal::{
    Arm, ArmState, Clock, DeviceError, DeviceKind, ForceTorqueSensor, FrameSource, ImagingSettings,
    SpeedCommand, UltrasoundFrame, WrenchSample,
};
use spinetwin_core::scan_loop::Devices;
use spinetwin_core::truth::{FrameTruth, TruthSource};

/// A recording could not be read at all.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// Not an MCAP file at all.
    #[error("recording {path}: not an MCAP file ({detail})")]
    NotMcap {
        /// The file.
        path: String,
        /// Why not.
        detail: String,
    },
    /// An MCAP file, but not one of ours.
    #[error("recording {path}: {detail}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        detail: String,
    },
}

/// What a recording held, read up to its end or its first damaged byte.
#[derive(Clone, Debug)]
pub struct Recording {
    /// The scenario text (TOML) that produced it.
    pub scenario_toml: String,
    /// Arm states, in time order.
    pub arm: Vec<ArmState>,
    /// Force samples, in time order.
    pub wrenches: Vec<WrenchSample>,
    /// Frames, in time order.
    pub frames: Vec<UltrasoundFrame>,
    /// The simulation truth recorded with each frame (`None` where there was none: a
    /// real rig), index for index with `frames`.
    pub frame_truths: Vec<Option<FrameTruth>>,
    /// Messages read.
    pub messages: u64,
    /// Where and why the file ended before its footer, if it did (a crash, a cut).
    pub truncated: Option<String>,
    /// Every damaged stretch found, first first; reading stopped at the first.
    pub damage: Vec<crate::walk::Damage>,
    /// Intact messages found after the first damage (counted, not replayed).
    pub recovered_after_damage: u64,
}

fn decode_frame(data: &[u8]) -> Result<(UltrasoundFrame, Option<FrameTruth>), String> {
    #[derive(serde::Deserialize)]
    struct Header {
        t: f64,
        #[serde(default)]
        arrived_t: Option<f64>,
        width: u32,
        height: u32,
        settings: ImagingSettings,
        truth: Option<FrameTruth>,
    }
    let len = data
        .get(..4)
        .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
        .ok_or("frame message shorter than its length field")?;
    let json = data
        .get(4..4 + len)
        .ok_or("frame header runs past the message")?;
    let h: Header = serde_json::from_slice(json).map_err(|e| format!("frame header: {e}"))?;
    let pixels = data[4 + len..].to_vec();
    let mut frame = UltrasoundFrame::new(h.t, h.width, h.height, pixels, h.settings)
        .map_err(|e| e.to_string())?;
    frame.arrived_t = h.arrived_t;
    Ok((frame, h.truth))
}

/// A force sample as recorded. JSON has no NaN or infinity: a non-finite reading (a
/// faulty sensor's) is written as `null`, and read back as NaN, so the replay meets the
/// same non-finite sample the live loop did.
fn decode_wrench(data: &[u8]) -> Result<WrenchSample, String> {
    if let Ok(s) = serde_json::from_slice::<WrenchSample>(data) {
        return Ok(s);
    }
    let mut v: serde_json::Value = serde_json::from_slice(data).map_err(|e| e.to_string())?;
    // Each `null` component is noted and given a placeholder the sample parses with.
    let mut nulls = [[false; 3]; 2];
    for (part, name) in nulls.iter_mut().zip(["force", "torque"]) {
        let Some(serde_json::Value::Array(xs)) = v.pointer_mut(&format!("/wrench_tcp/{name}"))
        else {
            return Err(format!("a force sample without `wrench_tcp.{name}`"));
        };
        for (null, x) in part.iter_mut().zip(xs.iter_mut()) {
            if x.is_null() {
                *null = true;
                *x = serde_json::json!(0.0);
            }
        }
    }
    let mut s: WrenchSample = serde_json::from_value(v).map_err(|e| e.to_string())?;
    for i in 0..3 {
        if nulls[0][i] {
            s.wrench_tcp.force[i] = f64::NAN;
        }
        if nulls[1][i] {
            s.wrench_tcp.torque[i] = f64::NAN;
        }
    }
    Ok(s)
}

impl Recording {
    /// Read a recording's bytes; `path` names it in errors. A file cut short gives
    /// everything before the cut and says where in `truncated`. A damaged file (a chunk
    /// whose CRC does not match, a damaged record header) gives everything before the
    /// first damage, never a damaged message; every damaged stretch is listed in
    /// `damage` with its offset, and the intact messages found after the first one are
    /// counted in `recovered_after_damage` (not replayed: the stream has a gap there).
    pub fn read(bytes: &[u8], path: &str) -> Result<Self, ReplayError> {
        let format = |detail: String| ReplayError::Format {
            path: path.to_owned(),
            detail,
        };
        let walk = crate::walk::walk(bytes).map_err(|detail| ReplayError::NotMcap {
            path: path.to_owned(),
            detail,
        })?;
        let mut r = Recording {
            scenario_toml: String::new(),
            arm: Vec::new(),
            wrenches: Vec::new(),
            frames: Vec::new(),
            frame_truths: Vec::new(),
            messages: 0,
            truncated: None,
            damage: walk.damage.clone(),
            recovered_after_damage: 0,
        };
        let first_damage = walk.damage.first().map(|d| d.offset);
        let mut have_config = false;
        for m in &walk.messages {
            if first_damage.is_some_and(|d| m.offset > d) {
                r.recovered_after_damage += 1;
                continue;
            }
            let bad = |what: &str, e: &dyn std::fmt::Display| {
                format!("message {} on {what}: {e}", m.sequence)
            };
            let decoded: Result<(), String> = match m.topic.as_str() {
                TOPIC_CONFIG => String::from_utf8(m.data.to_vec())
                    .map(|s| {
                        r.scenario_toml = s;
                        have_config = true;
                    })
                    .map_err(|e| bad(TOPIC_CONFIG, &e)),
                TOPIC_ARM => serde_json::from_slice(&m.data)
                    .map(|s| r.arm.push(s))
                    .map_err(|e| bad(TOPIC_ARM, &e)),
                TOPIC_WRENCH => decode_wrench(&m.data)
                    .map(|s| r.wrenches.push(s))
                    .map_err(|e| bad(TOPIC_WRENCH, &e)),
                TOPIC_FRAME if m.encoding == FRAME_ENCODING => decode_frame(&m.data)
                    .map(|(f, truth)| {
                        r.frames.push(f);
                        r.frame_truths.push(truth);
                    })
                    .map_err(|e| bad(TOPIC_FRAME, &e)),
                _ => Ok(()),
            };
            if let Err(e) = decoded {
                // A message whose chunk was intact but whose content is not ours to read.
                r.damage.insert(
                    0,
                    crate::walk::Damage {
                        offset: m.offset,
                        resumed_at: None,
                        detail: e,
                    },
                );
                break;
            }
            r.messages += 1;
        }
        if r.damage.is_empty() {
            if let Some((at, why)) = &walk.truncated {
                r.truncated = Some(format!(
                    "at byte {at}, after {} messages: {why}",
                    r.messages
                ));
            }
        }
        if !have_config {
            return Err(format(
                "no /spinetwin/config message: not a spinetwin recording".into(),
            ));
        }
        Ok(r)
    }

    /// Devices that play this recording back.
    pub fn player(&self) -> Player<'_> {
        Player {
            rec: self,
            now: std::cell::Cell::new(self.arm.first().map_or(0.0, |s| s.t)),
        }
    }

    /// When the recording ends (s): its last message's time.
    pub fn end_t(&self) -> f64 {
        let last = |v: Option<f64>| v.unwrap_or(f64::NEG_INFINITY);
        last(self.arm.last().map(|s| s.t))
            .max(last(self.wrenches.last().map(|s| s.t)))
            .max(last(self.frames.last().map(|f| f.t)))
    }
}

/// The recorded truth beside the replayed frames: looked up by the frame's time.
impl TruthSource for Recording {
    fn frame_truth(&self, frame: &UltrasoundFrame) -> Option<FrameTruth> {
        let i = self.frames.partition_point(|f| f.t < frame.t);
        let same_time = self.frames.get(i)?.t.to_bits() == frame.t.to_bits();
        if same_time {
            self.frame_truths.get(i).copied().flatten()
        } else {
            None
        }
    }
}

/// Plays a recording back through the device traits: the clock is moved by the loop's
/// sleeps; each poll returns what was recorded up to the clock; the arm reports the
/// newest recorded state and drops commands. A second after the recording's end the arm
/// reports an error, which ends a scan the recording itself does not end (a cut file).
#[derive(Debug)]
pub struct Player<'r> {
    rec: &'r Recording,
    now: std::cell::Cell<f64>,
}

impl<'r> Player<'r> {
    /// The device views, for [`spinetwin_core::scan_loop::run_scan`].
    pub fn views(&self) -> PlayerDevices<'_, 'r> {
        PlayerDevices {
            arm: PlayArm { p: self, next: 0 },
            force: PlayForce { p: self, next: 0 },
            frames: PlayFrames { p: self, next: 0 },
            clock: PlayClock { p: self },
        }
    }
}

/// The four device views of one [`Player`].
#[derive(Debug)]
pub struct PlayerDevices<'p, 'r> {
    arm: PlayArm<'p, 'r>,
    force: PlayForce<'p, 'r>,
    frames: PlayFrames<'p, 'r>,
    clock: PlayClock<'p, 'r>,
}

impl PlayerDevices<'_, '_> {
    /// As [`Devices`].
    pub fn devices(&mut self) -> Devices<'_> {
        let rec = self.clock.p.rec;
        Devices {
            arm: &mut self.arm,
            force: &mut self.force,
            frames: &mut self.frames,
            clock: &mut self.clock,
            stop: None,
            truth: Some(rec),
        }
    }
}

/// The recorded arm.
#[derive(Debug)]
pub struct PlayArm<'p, 'r> {
    p: &'p Player<'r>,
    next: usize,
}

/// The recorded force sensor.
#[derive(Debug)]
pub struct PlayForce<'p, 'r> {
    p: &'p Player<'r>,
    next: usize,
}

/// The recorded frame source.
#[derive(Debug)]
pub struct PlayFrames<'p, 'r> {
    p: &'p Player<'r>,
    next: usize,
}

/// The replay clock.
#[derive(Debug)]
pub struct PlayClock<'p, 'r> {
    p: &'p Player<'r>,
}

/// Advance `next` over the items at or before `now`; returns the range passed.
fn advance<T>(items: &[T], next: &mut usize, now: f64, t: fn(&T) -> f64) -> std::ops::Range<usize> {
    let from = *next;
    while *next < items.len() && t(&items[*next]) <= now + 1e-9 {
        *next += 1;
    }
    from..*next
}

impl Arm for PlayArm<'_, '_> {
    fn state(&mut self) -> Result<ArmState, DeviceError> {
        let now = self.p.now.get();
        let arm = &self.p.rec.arm;
        advance(arm, &mut self.next, now, |s| s.t);
        if now > self.p.rec.end_t() + 1.0 {
            return Err(DeviceError::Disconnected {
                device: DeviceKind::Arm,
                detail: "the recording has ended".into(),
            });
        }
        self.next
            .checked_sub(1)
            .and_then(|i| arm.get(i))
            .or(arm.first())
            .copied()
            .ok_or(DeviceError::Disconnected {
                device: DeviceKind::Arm,
                detail: "the recording has no arm states".into(),
            })
    }
    fn speed_tcp(&mut self, _: &SpeedCommand) -> Result<(), DeviceError> {
        Ok(())
    }
    fn stop(&mut self, _: f64) -> Result<(), DeviceError> {
        Ok(())
    }
    fn stopped_state(&mut self) -> Option<ArmState> {
        self.state().ok()
    }
}

impl ForceTorqueSensor for PlayForce<'_, '_> {
    fn poll(&mut self, out: &mut Vec<WrenchSample>) -> Result<(), DeviceError> {
        let w = &self.p.rec.wrenches;
        let r = advance(w, &mut self.next, self.p.now.get(), |s| s.t);
        out.extend_from_slice(&w[r]);
        Ok(())
    }
    fn zero_bias(&mut self) -> Result<(), DeviceError> {
        // The recorded samples were taken after the live zeroing.
        Ok(())
    }
}

impl FrameSource for PlayFrames<'_, '_> {
    fn poll(&mut self, out: &mut Vec<UltrasoundFrame>) -> Result<(), DeviceError> {
        let f = &self.p.rec.frames;
        // A frame reaches the loop when it arrived live (after its transfer and
        // inference), not when it was acquired.
        let r = advance(f, &mut self.next, self.p.now.get(), |f| {
            f.arrived_t.unwrap_or(f.t)
        });
        out.extend(f[r].iter().cloned());
        Ok(())
    }
}

impl Clock for PlayClock<'_, '_> {
    fn now(&self) -> f64 {
        self.p.now.get()
    }
    fn sleep_until(&mut self, t: f64) -> Result<(), DeviceError> {
        // The live clock landed on the first tick at or after `t` and the loop read the
        // arm right after: land on that recorded state's time.
        let arm = &self.p.rec.arm;
        let i = arm.partition_point(|s| s.t < t - 1e-12);
        let landed = arm.get(i).map_or(t, |s| s.t.max(t));
        if landed > self.p.now.get() {
            self.p.now.set(landed);
        }
        Ok(())
    }
}

/// The result of replaying a recording through the core.
#[derive(Debug)]
pub struct Replayed {
    /// The procedure's outcome on the replayed stream.
    pub outcome: spinetwin_core::scan_loop::ScanOutcome,
    /// Metrics of the replayed scan (perception against the recorded truth included).
    pub metrics: spinetwin_core::metrics::ScanMetrics,
    /// Frames the recording held.
    pub frames: usize,
    /// Why the recording ended early, if it did.
    pub truncated: Option<String>,
    /// The recording's damaged stretches (replayed up to the first).
    pub damage: Vec<crate::walk::Damage>,
    /// Intact messages after the first damage, not replayed.
    pub recovered_after_damage: u64,
}

/// Feed `recording` through the same core as a live scan of `scenario` (the localizer,
/// Kalman filter, procedure, metrics and any `observer`: reconstruction, logging), with
/// no arm to move.
pub fn replay_scan(
    recording: &Recording,
    scenario: &spinetwin_core::config::Scenario,
    localizer: &mut dyn spinetwin_core::localizer::Localizer,
    observer: &mut dyn spinetwin_core::scan_loop::ScanObserver,
) -> Replayed {
    let player = recording.player();
    let mut views = player.views();
    let session =
        spinetwin_core::session::run_session(views.devices(), localizer, scenario, None, observer);
    Replayed {
        outcome: session.outcome,
        metrics: session.metrics,
        frames: recording.frames.len(),
        truncated: recording.truncated.clone(),
        damage: recording.damage.clone(),
        recovered_after_damage: recording.recovered_after_damage,
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use crate::record::{Recorder, RecordingDevices};
    use spinetwin_core::hal::MockClock;
    use spinetwin_core::hal::{DummyArm, DummyForceSensor, DummyFrames};
    use spinetwin_core::scan_loop::Devices;

    #[test]
    fn a_non_finite_force_sample_replays_as_non_finite_not_as_damage() {
        let nan = WrenchSample {
            t: 0.5,
            wrench_tcp: spinetwin_core::hal::Wrench {
                force: nalgebra::Vector3::new(0.0, f64::NAN, 12.0),
                torque: nalgebra::Vector3::new(f64::INFINITY, 0.0, 0.0),
            },
        };
        let mut out = std::io::Cursor::new(Vec::new());
        {
            let rec = Recorder::new(&mut out, "name = \"t\"").unwrap();
            let (mut arm, mut frames) = (DummyArm::default(), DummyFrames::default());
            let mut force = DummyForceSensor {
                queued: vec![nan],
                zeroed: 0,
            };
            let (mut clock, _handle) = MockClock::mock();
            let mut devices = RecordingDevices::new(
                Devices {
                    arm: &mut arm,
                    force: &mut force,
                    frames: &mut frames,
                    clock: &mut clock,
                    stop: None,
                    truth: None,
                },
                &rec,
            );
            devices.devices().force.poll(&mut Vec::new()).unwrap();
            rec.finish().unwrap();
        }
        let r = Recording::read(out.get_ref(), "mem").unwrap();
        assert!(r.damage.is_empty(), "{:?}", r.damage);
        let w = r.wrenches[0].wrench_tcp;
        assert!(w.force.y.is_nan() && w.torque.x.is_nan());
        assert_eq!((w.force.x, w.force.z), (0.0, 12.0));
    }

    #[test]
    fn a_frame_is_recorded_with_its_acquisition_and_its_arrival() {
        let f = UltrasoundFrame::new(1.25, 2, 2, vec![1, 2, 3, 4], ImagingSettings::default())
            .unwrap()
            .with_arrival(1.28);
        let plain =
            UltrasoundFrame::new(1.5, 2, 2, vec![5; 4], ImagingSettings::default()).unwrap();
        let mut out = std::io::Cursor::new(Vec::new());
        {
            let rec = Recorder::new(&mut out, "name = \"t\"").unwrap();
            let (mut arm, mut force) = (DummyArm::default(), DummyForceSensor::default());
            let mut frames = DummyFrames {
                queued: vec![f.clone(), plain.clone()],
            };
            let (mut clock, _handle) = MockClock::mock();
            let mut devices = RecordingDevices::new(
                Devices {
                    arm: &mut arm,
                    force: &mut force,
                    frames: &mut frames,
                    clock: &mut clock,
                    stop: None,
                    truth: None,
                },
                &rec,
            );
            devices.devices().frames.poll(&mut Vec::new()).unwrap();
            rec.finish().unwrap();
        }
        let r = Recording::read(out.get_ref(), "mem").unwrap();
        assert_eq!(r.frames, [f, plain]);
        assert_eq!(r.frames[0].arrived_t, Some(1.28));
        assert_eq!(r.frames[1].arrived_t, None);
    }
}
