//! Writing a recording: device wrappers that forward to the real (or simulated) devices
//! and write what passes through them.

use super::{
    FRAME_ENCODING, TOPIC_ARM, TOPIC_COMMAND, TOPIC_CONFIG, TOPIC_FRAME, TOPIC_STOP, TOPIC_WRENCH,
    nanos,
};
use spinetwin_core::hal::{
    Arm, ArmState, Clock, DeviceError, DeviceKind, ForceTorqueSensor, FrameSource, SpeedCommand,
    StopRequest, UltrasoundFrame, WrenchSample,
};
use spinetwin_core::scan_loop::{DeviceLayer, Devices, ScanOutcome};
use spinetwin_core::truth::{FrameTruth, TruthSource};
use std::cell::RefCell;
use std::collections::BTreeMap;
use std::io::{Seek, Write};

/// A recording could not be written.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The MCAP writer failed (the file system, usually).
    #[error("recording: writing the MCAP file")]
    Mcap {
        /// The writer's error.
        #[source]
        source: mcap::McapError,
    },
    /// A message could not be encoded.
    #[error("recording: encoding a message as JSON")]
    Encode {
        /// The encoder's error.
        #[source]
        source: serde_json::Error,
    },
}

fn err(source: mcap::McapError) -> RecordError {
    RecordError::Mcap { source }
}

struct Channels {
    arm: u16,
    wrench: u16,
    frame: u16,
    command: u16,
    stop: u16,
}

struct Inner<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channels: Channels,
    sequence: u32,
    last_flush_t: f64,
    error: Option<RecordError>,
    messages: u64,
    required: bool,
}

/// The MCAP writer the device wrappers share.
pub struct Recorder<W: Write + Seek> {
    inner: RefCell<Inner<W>>,
}

impl<W: Write + Seek> Recorder<W> {
    /// Start a recording into `out` (a file, usually behind a `BufWriter`), beginning with
    /// the scenario text that configures the run.
    pub fn new(out: W, scenario_toml: &str) -> Result<Self, RecordError> {
        // Chunks end only when the recorder flushes (every second), each with its CRC.
        let mut writer = mcap::WriteOptions::new()
            .use_chunks(true)
            .chunk_size(None)
            .compression(None)
            .calculate_chunk_crcs(true)
            .profile("spinetwin")
            .create(out)
            .map_err(err)?;
        let none = BTreeMap::new();
        let mut add = |topic: &str, enc: &str| writer.add_channel(0, topic, enc, &none);
        let config = add(TOPIC_CONFIG, "toml").map_err(err)?;
        let channels = Channels {
            arm: add(TOPIC_ARM, "json").map_err(err)?,
            wrench: add(TOPIC_WRENCH, "json").map_err(err)?,
            frame: add(TOPIC_FRAME, FRAME_ENCODING).map_err(err)?,
            command: add(TOPIC_COMMAND, "json").map_err(err)?,
            stop: add(TOPIC_STOP, "json").map_err(err)?,
        };
        let header = mcap::records::MessageHeader {
            channel_id: config,
            sequence: 0,
            log_time: 0,
            publish_time: 0,
        };
        writer
            .write_to_known_channel(&header, scenario_toml.as_bytes())
            .map_err(err)?;
        writer.flush().map_err(err)?;
        Ok(Self {
            inner: RefCell::new(Inner {
                writer,
                channels,
                sequence: 1,
                last_flush_t: 0.0,
                error: None,
                messages: 1,
                required: false,
            }),
        })
    }

    /// Make the recording required: once it fails, the recorded arm reports a recorder
    /// fault on its next state, so the scan stops (a rig whose protocol needs every
    /// scan recorded).
    pub fn required(self) -> Self {
        self.inner.borrow_mut().required = true;
        self
    }

    /// Why the scan must stop, when the recording is required and has failed.
    fn required_failure(&self) -> Option<DeviceError> {
        let i = self.inner.try_borrow().ok()?;
        if !i.required {
            return None;
        }
        let why = i
            .error
            .as_ref()
            .map(|e| spinetwin_core::hal::error_chain(e))?;
        Some(DeviceError::Fault {
            device: DeviceKind::Recorder,
            detail: format!("the recording this rig requires failed: {why}"),
        })
    }

    fn write(&self, pick: fn(&Channels) -> u16, t: f64, data: &[u8]) {
        let mut i = self.inner.borrow_mut();
        if i.error.is_some() {
            return;
        }
        let header = mcap::records::MessageHeader {
            channel_id: pick(&i.channels),
            sequence: i.sequence,
            log_time: nanos(t),
            publish_time: nanos(t),
        };
        i.sequence = i.sequence.wrapping_add(1);
        let mut r = i.writer.write_to_known_channel(&header, data);
        if r.is_ok() && t - i.last_flush_t >= 1.0 {
            i.last_flush_t = t;
            r = i.writer.flush();
        }
        match r {
            Ok(()) => i.messages += 1,
            Err(e) => i.error = Some(err(e)),
        }
    }

    fn write_json(&self, pick: fn(&Channels) -> u16, t: f64, v: &impl serde::Serialize) {
        match serde_json::to_vec(v) {
            Ok(bytes) => self.write(pick, t, &bytes),
            Err(e) => {
                let mut i = self.inner.borrow_mut();
                if i.error.is_none() {
                    i.error = Some(RecordError::Encode { source: e });
                }
            }
        }
    }

    fn write_frame(&self, f: &UltrasoundFrame, truth: Option<FrameTruth>) {
        let header = serde_json::json!({
            "t": f.t,
            "arrived_t": f.arrived_t,
            "width": f.width(),
            "height": f.height(),
            "settings": f.settings,
            "truth": truth,
        });
        let Ok(h) = serde_json::to_vec(&header) else {
            return;
        };
        let mut data = Vec::with_capacity(4 + h.len() + f.pixels().len());
        data.extend_from_slice(&(h.len() as u32).to_le_bytes());
        data.extend_from_slice(&h);
        data.extend_from_slice(f.pixels());
        self.write(|c| c.frame, f.t, &data);
    }

    /// Messages written so far (the scenario included).
    pub fn messages(&self) -> u64 {
        self.inner.borrow().messages
    }

    /// The first error of the recording so far, with its causes, if it failed: a scan
    /// checks it as it goes, so the failure is seen at once, not at the end.
    pub fn failure(&self) -> Option<String> {
        self.inner.try_borrow().ok().and_then(|i| {
            i.error
                .as_ref()
                .map(|e| spinetwin_core::hal::error_chain(e))
        })
    }

    /// Write the summary and footer; returns the first error of the whole recording.
    pub fn finish(self) -> Result<u64, RecordError> {
        let mut i = self.inner.into_inner();
        if let Some(e) = i.error.take() {
            return Err(e);
        }
        i.writer.finish().map_err(err)?;
        // The summary and footer on disk (a `SyncedFile` syncs on flush).
        i.writer
            .into_inner()
            .flush()
            .map_err(|e| err(mcap::McapError::Io(e)))?;
        Ok(i.messages)
    }
}

/// A buffered file whose `flush` also syncs its data to the disk: the recorder flushes
/// every second and at the end, so a power cut loses at most the last second.
pub struct SyncedFile(std::io::BufWriter<std::fs::File>);

impl SyncedFile {
    /// Buffer writes to `file`.
    pub fn new(file: std::fs::File) -> Self {
        Self(std::io::BufWriter::new(file))
    }
}

impl Write for SyncedFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        self.0.write(buf)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.0.flush()?;
        self.0.get_ref().sync_data()
    }
}

impl Seek for SyncedFile {
    fn seek(&mut self, pos: std::io::SeekFrom) -> std::io::Result<u64> {
        self.0.seek(pos)
    }
}

/// The arm, forwarding and recording its states, commands and stops.
pub struct RecordingArm<'a, W: Write + Seek> {
    rec: &'a Recorder<W>,
    inner: &'a mut dyn Arm,
    last_t: f64,
}

/// The force sensor, forwarding and recording its samples.
pub struct RecordingForce<'a, W: Write + Seek> {
    rec: &'a Recorder<W>,
    inner: &'a mut dyn ForceTorqueSensor,
}

/// The frame source, forwarding and recording its frames.
pub struct RecordingFrames<'a, W: Write + Seek> {
    rec: &'a Recorder<W>,
    inner: &'a mut dyn FrameSource,
    truth: Option<&'a dyn TruthSource>,
}

/// The devices of a scan with every reading and command also written to a [`Recorder`]
/// (the clock passes through: every message carries its device time).
pub struct RecordingDevices<'a, W: Write + Seek> {
    arm: RecordingArm<'a, W>,
    force: RecordingForce<'a, W>,
    frames: RecordingFrames<'a, W>,
    clock: &'a mut dyn Clock,
    stop: Option<&'a dyn StopRequest>,
    truth: Option<&'a dyn TruthSource>,
}

impl<'a, W: Write + Seek> RecordingDevices<'a, W> {
    /// Wrap `devices`.
    pub fn new(devices: Devices<'a>, rec: &'a Recorder<W>) -> Self {
        Self {
            arm: RecordingArm {
                rec,
                inner: devices.arm,
                last_t: 0.0,
            },
            force: RecordingForce {
                rec,
                inner: devices.force,
            },
            frames: RecordingFrames {
                rec,
                inner: devices.frames,
                truth: devices.truth,
            },
            clock: devices.clock,
            stop: devices.stop,
            truth: devices.truth,
        }
    }

    /// The wrapped devices, for [`spinetwin_core::scan_loop::run_scan`].
    pub fn devices(&mut self) -> Devices<'_> {
        Devices {
            arm: &mut self.arm,
            force: &mut self.force,
            frames: &mut self.frames,
            clock: &mut *self.clock,
            stop: self.stop,
            truth: self.truth,
        }
    }
}

impl<W: Write + Seek> DeviceLayer for Recorder<W> {
    fn run<'a>(
        &'a self,
        devices: Devices<'a>,
        scan: &mut dyn FnMut(Devices<'_>) -> ScanOutcome,
    ) -> ScanOutcome {
        let mut recorded = RecordingDevices::new(devices, self);
        scan(recorded.devices())
    }
}

impl<W: Write + Seek> Arm for RecordingArm<'_, W> {
    fn state(&mut self) -> Result<ArmState, DeviceError> {
        let s = self.inner.state()?;
        self.last_t = s.t;
        self.rec.write_json(|c| c.arm, s.t, &s);
        match self.rec.required_failure() {
            Some(e) => Err(e),
            None => Ok(s),
        }
    }
    fn speed_tcp(&mut self, c: &SpeedCommand) -> Result<(), DeviceError> {
        self.rec.write_json(|ch| ch.command, self.last_t, c);
        self.inner.speed_tcp(c)
    }
    fn stop(&mut self, decel: f64) -> Result<(), DeviceError> {
        self.rec.write_json(|ch| ch.stop, self.last_t, &decel);
        self.inner.stop(decel)
    }
    fn stopped_state(&mut self) -> Option<ArmState> {
        // Recorded with the other states: a replay sees the arm come to rest too.
        let s = self.inner.stopped_state()?;
        self.last_t = s.t;
        self.rec.write_json(|c| c.arm, s.t, &s);
        Some(s)
    }
}

impl<W: Write + Seek> ForceTorqueSensor for RecordingForce<'_, W> {
    fn poll(&mut self, out: &mut Vec<WrenchSample>) -> Result<(), DeviceError> {
        let from = out.len();
        let r = self.inner.poll(out);
        for s in &out[from.min(out.len())..] {
            self.rec.write_json(|c| c.wrench, s.t, s);
        }
        r
    }
    fn zero_bias(&mut self) -> Result<(), DeviceError> {
        self.inner.zero_bias()
    }
}

impl<W: Write + Seek> FrameSource for RecordingFrames<'_, W> {
    fn poll(&mut self, out: &mut Vec<UltrasoundFrame>) -> Result<(), DeviceError> {
        let from = out.len();
        let r = self.inner.poll(out);
        for f in &out[from.min(out.len())..] {
            self.rec
                .write_frame(f, self.truth.and_then(|t| t.frame_truth(f)));
        }
        r
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use spinetwin_core::hal::{DummyArm, DummyForceSensor, DummyFrames, MockClock};

    /// A disk that fills after `room` bytes: an in-memory file (writes, seeks) that
    /// refuses any write reaching past `room`.
    struct Full {
        file: std::io::Cursor<Vec<u8>>,
        room: usize,
    }
    impl Write for Full {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            if self.file.position() as usize + b.len() > self.room {
                return Err(std::io::Error::other("no space left on device"));
            }
            self.file.write(b)
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    impl Seek for Full {
        fn seek(&mut self, to: std::io::SeekFrom) -> std::io::Result<u64> {
            self.file.seek(to)
        }
    }

    fn states_until_error(required: bool) -> (usize, Option<DeviceError>, Option<String>) {
        let mut rec = Recorder::new(
            Full {
                file: std::io::Cursor::new(Vec::new()),
                room: 4000,
            },
            "name = \"t\"",
        )
        .unwrap();
        if required {
            rec = rec.required();
        }
        let (mut arm, mut force, mut frames) = (
            DummyArm::default(),
            DummyForceSensor::default(),
            DummyFrames::default(),
        );
        let (mut clock, _h) = MockClock::mock();
        let mut d = RecordingDevices::new(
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
        let mut ok = 0;
        let mut err = None;
        for _ in 0..200 {
            match d.devices().arm.state() {
                Ok(_) => ok += 1,
                Err(e) => {
                    err = Some(e);
                    break;
                }
            }
        }
        let failure = rec.failure();
        (ok, err, failure)
    }

    #[test]
    fn a_required_recording_that_fails_stops_the_scan_an_optional_one_is_said() {
        let (ok, err, failure) = states_until_error(true);
        assert!(failure.is_some_and(|f| f.contains("no space left")));
        let e = err.unwrap();
        assert_eq!(e.device(), DeviceKind::Recorder);
        assert!(e.to_string().contains("requires"), "{e}");
        assert!(ok > 0 && ok < 200);
        let (ok, err, failure) = states_until_error(false);
        assert!(failure.is_some(), "the failure is known at once");
        assert!(err.is_none() && ok == 200, "the scan goes on");
    }
}
