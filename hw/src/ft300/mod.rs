//! The FT300 as the core's [`ForceTorqueSensor`], over either link: the Modbus RTU stream
//! on its serial adapter, or the URCap's text socket on the controller. A reader thread
//! decodes samples as they arrive and stamps them with the wall clock; `poll` hands
//! them over in the TCP frame, bias removed.

mod startup;

pub use startup::FtIdentity;

use crate::clock::WallClock;
use spinetwin_core::hal::Mounting;
use spinetwin_core::hal::{DeviceError, DeviceKind, ForceTorqueSensor, WrenchSample};
use spinetwin_protocols::ft300::stream::{StreamDecoder, frame_wrench, stop_stream_command};
use spinetwin_protocols::ft300::urcap::TupleDecoder;
use std::collections::VecDeque;
use std::io::{Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// How the sensor is reached.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FtLink {
    /// Modbus RTU on a serial device (19200 8N1), stream mode.
    Serial {
        /// Device path (e.g. /dev/ttyUSB0).
        path: String,
    },
    /// The URCap's data socket on the controller.
    Urcap {
        /// Controller host.
        host: String,
        /// Port (63351).
        port: u16,
    },
}

/// How long samples are kept for zeroing (s).
const RECENT_S: f64 = 0.5;
/// The window a bias is averaged over (s).
const BIAS_WINDOW_S: f64 = 0.2;
/// Samples held between polls at most (10 s at 100 Hz): older ones are dropped and
/// counted.
const MAX_QUEUED: usize = 1000;

/// What the reader counted.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FtStats {
    /// Samples decoded.
    pub samples: u64,
    /// Frames or tuples thrown away (CRC, malformed).
    pub rejected: u64,
    /// Bytes skipped while resynchronising.
    pub skipped_bytes: u64,
    /// Samples dropped because nobody polled.
    pub overflowed: u64,
}

#[derive(Debug, Default)]
struct Shared {
    queue: VecDeque<(f64, [f64; 6])>,
    recent: VecDeque<(f64, [f64; 6])>,
    error: Option<Arc<crate::net::ReaderStopped>>,
    stats: FtStats,
    last_reject: Option<String>,
}

/// The connected sensor.
pub struct Ft300 {
    shared: Arc<Mutex<Shared>>,
    quit: Arc<AtomicBool>,
    reader: Option<JoinHandle<()>>,
    stopper: Option<Box<dyn Write + Send>>,
    mounting: Mounting,
    bias: [f64; 6],
    clock: WallClock,
    /// Who the sensor said it is (the serial link's start-up; the URCap's socket does
    /// not say).
    pub identity: Option<FtIdentity>,
}

fn disconnected(detail: impl Into<String>) -> DeviceError {
    DeviceError::Disconnected {
        device: DeviceKind::ForceSensor,
        detail: detail.into(),
    }
}

/// A serial-port error while doing `what`, as the I/O error it is.
fn serial(what: String) -> impl FnOnce(serialport::Error) -> DeviceError {
    move |e| crate::net::link(DeviceKind::ForceSensor, what)(e.into())
}

enum Decoder {
    Modbus(StreamDecoder),
    Text(TupleDecoder),
}

fn reader_loop(
    mut link: Box<dyn Read + Send>,
    mut decoder: Decoder,
    shared: Arc<Mutex<Shared>>,
    quit: Arc<AtomicBool>,
    clock: WallClock,
) {
    let mut buf = [0u8; 1024];
    let mut raw = Vec::new();
    let mut text = Vec::new();
    while !quit.load(Ordering::Relaxed) {
        let n = match link.read(&mut buf) {
            Ok(0) => {
                if let Ok(mut s) = shared.lock() {
                    s.error.get_or_insert_with(|| {
                        Arc::new(crate::net::ReaderStopped::new(
                            "the FT300 link closed",
                            None,
                        ))
                    });
                }
                return;
            }
            Ok(n) => n,
            Err(e) if crate::net::is_retry(&e) => {
                continue;
            }
            Err(e) => {
                if let Ok(mut s) = shared.lock() {
                    s.error.get_or_insert_with(|| {
                        Arc::new(crate::net::ReaderStopped::new(
                            "FT300 read",
                            Some(Box::new(e)),
                        ))
                    });
                }
                return;
            }
        };
        let t = clock.now_s();
        let mut got: Vec<[f64; 6]> = Vec::new();
        let mut rejected = Vec::new();
        let (mut skipped, mut crc) = (0, 0);
        match &mut decoder {
            Decoder::Modbus(d) => {
                let before = d.stats();
                raw.clear();
                d.push(&buf[..n], &mut raw);
                got.extend(raw.iter().map(|r| frame_wrench(*r)));
                let after = d.stats();
                skipped = after.skipped_bytes - before.skipped_bytes;
                crc = after.crc_errors - before.crc_errors;
            }
            Decoder::Text(d) => {
                text.clear();
                d.push(&buf[..n], &mut text);
                for r in text.drain(..) {
                    match r {
                        Ok(w) => got.push(w),
                        Err(e) => rejected.push(e.to_string()),
                    }
                }
            }
        }
        if let Ok(mut s) = shared.lock() {
            s.stats.skipped_bytes += skipped;
            s.stats.rejected += crc + rejected.len() as u64;
            if crc > 0 {
                s.last_reject = Some(format!("{crc} FT300 frames failed their CRC"));
            }
            if let Some(r) = rejected.pop() {
                s.last_reject = Some(r);
            }
            for w in got {
                s.stats.samples += 1;
                if s.queue.len() >= MAX_QUEUED {
                    s.queue.pop_front();
                    s.stats.overflowed += 1;
                }
                s.queue.push_back((t, w));
                s.recent.push_back((t, w));
            }
            while s.recent.front().is_some_and(|(ts, _)| *ts < t - RECENT_S) {
                s.recent.pop_front();
            }
        }
    }
}

impl Ft300 {
    /// Open the link (for the serial one, start the stream) and start reading.
    pub fn connect(
        link: &FtLink,
        mounting: Mounting,
        clock: WallClock,
    ) -> Result<Self, DeviceError> {
        let mut identity = None;
        let (reader, stopper, decoder): (
            Box<dyn Read + Send>,
            Option<Box<dyn Write + Send>>,
            Decoder,
        ) = match link {
            FtLink::Serial { path } => {
                let mut port = serialport::new(path, 19200)
                    .data_bits(serialport::DataBits::Eight)
                    .parity(serialport::Parity::None)
                    .stop_bits(serialport::StopBits::One)
                    .timeout(Duration::from_millis(50))
                    .open()
                    .map_err(serial(format!("opening {path}")))?;
                // The stream bytes that came with the echo are left to the reader's
                // resynchronisation (a frame or two at most).
                let (id, _rest) = startup::start_up(&mut *port, path)?;
                identity = Some(id);
                let writer = port
                    .try_clone()
                    .map_err(serial(format!("a second handle on {path}")))?;
                (
                    Box::new(port),
                    Some(Box::new(writer)),
                    Decoder::Modbus(StreamDecoder::new()),
                )
            }
            FtLink::Urcap { host, port } => {
                let s = crate::net::connect(
                    host,
                    *port,
                    DeviceKind::ForceSensor,
                    "FT300 URCap",
                    Duration::from_secs(3),
                    Duration::from_millis(50),
                )?;
                (Box::new(s), None, Decoder::Text(TupleDecoder::new()))
            }
        };
        let shared = Arc::new(Mutex::new(Shared::default()));
        let quit = Arc::new(AtomicBool::new(false));
        let handle = {
            let (shared, quit) = (Arc::clone(&shared), Arc::clone(&quit));
            std::thread::Builder::new()
                .name("ft300-reader".into())
                .spawn(move || reader_loop(reader, decoder, shared, quit, clock))
                .map_err(crate::net::link(
                    DeviceKind::ForceSensor,
                    "starting the FT300 reader",
                ))?
        };
        Ok(Self {
            shared,
            quit,
            reader: Some(handle),
            stopper,
            mounting,
            bias: [0.0; 6],
            clock,
            identity,
        })
    }

    /// What the reader counted so far, and the last reason a frame was thrown away.
    pub fn stats(&self) -> (FtStats, Option<String>) {
        self.shared.lock().map_or((FtStats::default(), None), |s| {
            (s.stats, s.last_reject.clone())
        })
    }

    /// The bias being removed (sensor units: N, N m).
    pub fn bias(&self) -> [f64; 6] {
        self.bias
    }
}

impl ForceTorqueSensor for Ft300 {
    fn poll(&mut self, out: &mut Vec<WrenchSample>) -> Result<(), DeviceError> {
        let mut s = self
            .shared
            .lock()
            .map_err(|_| disconnected("FT300 reader state poisoned"))?;
        if let Some(e) = &s.error {
            return Err(e.to_device_error(DeviceKind::ForceSensor));
        }
        for (t, w) in s.queue.drain(..) {
            let reading: [f64; 6] = std::array::from_fn(|i| w[i] - self.bias[i]);
            out.push(WrenchSample {
                t,
                wrench_tcp: self.mounting.tcp_wrench(&reading),
            });
        }
        Ok(())
    }

    fn zero_bias(&mut self) -> Result<(), DeviceError> {
        let s = self
            .shared
            .lock()
            .map_err(|_| disconnected("FT300 reader state poisoned"))?;
        let now = self.clock.now_s();
        let window: Vec<&[f64; 6]> = s
            .recent
            .iter()
            .filter(|(t, _)| *t >= now - BIAS_WINDOW_S)
            .map(|(_, w)| w)
            .collect();
        if window.len() < 5 {
            return Err(DeviceError::Fault {
                device: DeviceKind::ForceSensor,
                detail: format!(
                    "{} FT300 samples in the last {BIAS_WINDOW_S} s: too few to zero on",
                    window.len()
                ),
            });
        }
        let n = window.len() as f64;
        self.bias = std::array::from_fn(|i| window.iter().map(|w| w[i]).sum::<f64>() / n);
        Ok(())
    }
}

impl Drop for Ft300 {
    fn drop(&mut self) {
        if let Some(w) = self.stopper.as_mut() {
            let _ = w.write_all(&stop_stream_command());
        }
        self.quit.store(true, Ordering::Relaxed);
        if let Some(h) = self.reader.take() {
            let _ = h.join();
        }
    }
}
