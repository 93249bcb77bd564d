//! Frames from a live source as the core's [`FrameSource`]: a reader thread turns
//! messages into frames stamped with their arrival time; a frame of the wrong size or a
//! broken message is rejected with a counted reason and never passed on.
//!
//! Sources: OpenIGTLink ([`igtl`]) and the Sonoptek WebSocket ([`sonoptek`]).

pub mod igtl;
pub mod sonoptek;

use crate::clock::WallClock;
use crate::net::ReaderStopped;
use spinetwin_core::hal::{DeviceError, DeviceKind, FrameSource, ImagingSettings, UltrasoundFrame};
use std::collections::{BTreeMap, VecDeque};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// Frames held between polls at most (5 s at 30 frames/s); older ones are dropped and
/// counted.
const MAX_QUEUED: usize = 150;

/// What a frame reader counted.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameStats {
    /// Frames passed on.
    pub frames: u64,
    /// Messages rejected, by reason.
    pub rejected: BTreeMap<String, u64>,
    /// Frames dropped because nobody polled.
    pub overflowed: u64,
    /// The newest header that came with a frame, where the source sends one.
    pub last_header: Option<Vec<u8>>,
    /// The newest text message from the source.
    pub last_note: Option<String>,
    /// Frames stamped with the sender's acquisition time.
    pub stamped_by_sender: u64,
    /// Frames stamped with their arrival time less the configured latency (the sender
    /// set no timestamp, or one too far from this computer's clock to trust).
    pub stamped_on_arrival: u64,
    /// Sender stamps rejected as implausible (in the future, or older than
    /// [`MAX_SENDER_AGE_S`]): the clocks are not synchronised.
    pub implausible_stamps: u64,
    /// The largest delay from a sender stamp to arrival seen (s).
    pub max_sender_age_s: f64,
}

/// The oldest a sender's stamp may be at arrival to be trusted (s).
pub const MAX_SENDER_AGE_S: f64 = 1.0;
/// How far in the future a sender's stamp may be (clock jitter) and still be trusted (s).
const MAX_SENDER_LEAD_S: f64 = 0.005;

/// When a frame was taken, as the source says.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SentAt {
    /// The source sets no timestamp.
    Unknown,
    /// The sender's Unix time of acquisition (s since 1970).
    Unix(f64),
}

/// State shared between a reader thread and its [`LiveFrames`].
#[derive(Debug)]
pub struct Shared {
    clock: WallClock,
    latency_s: f64,
    queue: VecDeque<UltrasoundFrame>,
    error: Option<Arc<ReaderStopped>>,
    stats: FrameStats,
}

impl Shared {
    /// Empty, stamping frames on `clock`; `latency_s` is taken off the arrival time of
    /// a frame without a trusted sender stamp.
    pub fn new(clock: WallClock, latency_s: f64) -> Self {
        Self {
            clock,
            latency_s,
            queue: VecDeque::new(),
            error: None,
            stats: FrameStats::default(),
        }
    }

    /// When a frame that arrives now was taken (on the clock), and how it was found.
    fn acquired_at(&mut self, arrived: f64, sent: SentAt) -> f64 {
        if let SentAt::Unix(u) = sent {
            let age = WallClock::age_of_unix(u);
            if (-MAX_SENDER_LEAD_S..=MAX_SENDER_AGE_S).contains(&age) {
                self.stats.stamped_by_sender += 1;
                self.stats.max_sender_age_s = self.stats.max_sender_age_s.max(age);
                return arrived - age.max(0.0);
            }
            self.stats.implausible_stamps += 1;
        }
        self.stats.stamped_on_arrival += 1;
        arrived - self.latency_s
    }

    /// A frame arrived now, taken when `sent` says: check its size, stamp it (the
    /// sender's time where it is trusted, else the arrival less the latency; the arrival
    /// is kept too) and queue it.
    pub fn frame(
        &mut self,
        width: u32,
        height: u32,
        pixels: Vec<u8>,
        expected: (u32, u32),
        sent: SentAt,
    ) {
        if (width, height) != expected {
            self.reject(format!(
                "frame {width}x{height}, expected {}x{}",
                expected.0, expected.1
            ));
            return;
        }
        let arrived = self.clock.now_s();
        let t = self.acquired_at(arrived, sent);
        match UltrasoundFrame::new(t, width, height, pixels, ImagingSettings::default()) {
            Ok(f) => {
                let f = f.with_arrival(arrived);
                if self.queue.len() >= MAX_QUEUED {
                    self.queue.pop_front();
                    self.stats.overflowed += 1;
                }
                self.queue.push_back(f);
                self.stats.frames += 1;
            }
            Err(e) => self.reject(e.to_string()),
        }
    }

    /// A message was thrown away, for this reason.
    pub fn reject(&mut self, why: String) {
        *self.stats.rejected.entry(why).or_default() += 1;
    }

    /// Keep the header that came with the frame being passed on.
    pub fn set_header(&mut self, h: &[u8]) {
        self.stats.last_header = Some(h.to_vec());
    }

    /// A text message from the source.
    pub fn note(&mut self, text: &str) {
        self.stats.last_note = Some(text.chars().take(200).collect());
    }

    /// The link failed while doing `what`, with `source`; the source reports it on
    /// every later poll.
    pub fn fail(
        &mut self,
        what: impl Into<String>,
        source: impl std::error::Error + Send + Sync + 'static,
    ) {
        self.stop(what, Some(Box::new(source)));
    }

    /// The source ended the stream (`what` says how); it is reported on every later poll.
    pub fn ended(&mut self, what: impl Into<String>) {
        self.stop(what, None);
    }

    fn stop(
        &mut self,
        what: impl Into<String>,
        source: Option<Box<dyn std::error::Error + Send + Sync>>,
    ) {
        self.error
            .get_or_insert_with(|| Arc::new(ReaderStopped::new(what, source)));
    }
}

/// A frame source fed by a reader thread.
pub struct LiveFrames {
    shared: Arc<Mutex<Shared>>,
    quit: Arc<AtomicBool>,
    reader: Option<JoinHandle<()>>,
}

impl LiveFrames {
    /// Start `read(shared, quit)` on its own thread; frames are stamped on `clock`,
    /// `latency_s` taken off the arrival time of a frame without a trusted sender stamp.
    pub fn spawn(
        name: &str,
        clock: WallClock,
        latency_s: f64,
        read: impl FnOnce(Arc<Mutex<Shared>>, Arc<AtomicBool>) + Send + 'static,
    ) -> Result<Self, DeviceError> {
        let shared = Arc::new(Mutex::new(Shared::new(clock, latency_s)));
        let quit = Arc::new(AtomicBool::new(false));
        let reader = {
            let (shared, quit) = (Arc::clone(&shared), Arc::clone(&quit));
            std::thread::Builder::new()
                .name(name.into())
                .spawn(move || read(shared, quit))
                .map_err(|e| DeviceError::Link {
                    device: DeviceKind::Ultrasound,
                    what: "starting the frame reader".into(),
                    source: e,
                })?
        };
        Ok(Self {
            shared,
            quit,
            reader: Some(reader),
        })
    }

    /// What the reader counted so far.
    pub fn stats(&self) -> FrameStats {
        self.shared
            .lock()
            .map(|s| s.stats.clone())
            .unwrap_or_default()
    }
}

impl FrameSource for LiveFrames {
    fn poll(&mut self, out: &mut Vec<UltrasoundFrame>) -> Result<(), DeviceError> {
        let mut s = self.shared.lock().map_err(|_| DeviceError::Disconnected {
            device: DeviceKind::Ultrasound,
            detail: "frame reader state poisoned".into(),
        })?;
        if let Some(e) = &s.error {
            return Err(e.to_device_error(DeviceKind::Ultrasound));
        }
        out.extend(s.queue.drain(..));
        Ok(())
    }
}

impl Drop for LiveFrames {
    fn drop(&mut self) {
        self.quit.store(true, Ordering::Relaxed);
        if let Some(h) = self.reader.take() {
            let _ = h.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Now, in Unix time (the age of the Unix epoch).
    fn unix_now() -> f64 {
        WallClock::age_of_unix(0.0)
    }

    #[test]
    fn a_trusted_sender_stamp_sets_the_time_else_arrival_less_latency() {
        let mut s = Shared::new(WallClock::new(), 0.1);
        let px = || vec![0u8; 4 * 3];
        s.frame(4, 3, px(), (4, 3), SentAt::Unix(unix_now() - 0.05));
        s.frame(4, 3, px(), (4, 3), SentAt::Unknown);
        // Unsynchronised clocks: ten seconds old, or in the future.
        s.frame(4, 3, px(), (4, 3), SentAt::Unix(unix_now() - 10.0));
        s.frame(4, 3, px(), (4, 3), SentAt::Unix(unix_now() + 1.0));
        let f: Vec<UltrasoundFrame> = s.queue.drain(..).collect();
        let delay = |i: usize| f[i].arrived_t.unwrap() - f[i].t;
        assert!((delay(0) - 0.05).abs() < 0.01, "{}", delay(0));
        for i in 1..4 {
            assert!((delay(i) - 0.1).abs() < 1e-12, "{i}: {}", delay(i));
        }
        let st = &s.stats;
        assert_eq!(
            (
                st.stamped_by_sender,
                st.stamped_on_arrival,
                st.implausible_stamps
            ),
            (1, 3, 2)
        );
        assert!(st.max_sender_age_s > 0.04 && st.max_sender_age_s < 0.06);
    }
}
