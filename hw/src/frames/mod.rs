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
#[derive(Clone, Debug, Default, PartialEq, Eq)]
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
}

/// State shared between a reader thread and its [`LiveFrames`].
#[derive(Debug)]
pub struct Shared {
    clock: WallClock,
    queue: VecDeque<UltrasoundFrame>,
    error: Option<Arc<ReaderStopped>>,
    stats: FrameStats,
}

impl Shared {
    /// Empty, stamping frames on `clock`.
    fn new(clock: WallClock) -> Self {
        Self {
            clock,
            queue: VecDeque::new(),
            error: None,
            stats: FrameStats::default(),
        }
    }

    /// A frame arrived now: check its size and queue it.
    pub fn frame(&mut self, width: u32, height: u32, pixels: Vec<u8>, expected: (u32, u32)) {
        if (width, height) != expected {
            self.reject(format!(
                "frame {width}x{height}, expected {}x{}",
                expected.0, expected.1
            ));
            return;
        }
        match UltrasoundFrame::new(
            self.clock.now_s(),
            width,
            height,
            pixels,
            ImagingSettings::default(),
        ) {
            Ok(f) => {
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
    /// Start `read(shared, quit)` on its own thread; frames are stamped on `clock`.
    pub fn spawn(
        name: &str,
        clock: WallClock,
        read: impl FnOnce(Arc<Mutex<Shared>>, Arc<AtomicBool>) + Send + 'static,
    ) -> Result<Self, DeviceError> {
        let shared = Arc::new(Mutex::new(Shared::new(clock)));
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
