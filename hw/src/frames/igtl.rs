//! Frames from an OpenIGTLink server (PLUS Server, or the emulator): IMAGE messages of
//! one 8-bit slice become frames; everything else is counted and skipped.

use crate::clock::WallClock;
use crate::frames::{LiveFrames, SentAt};
use spinetwin_core::hal::{DeviceError, DeviceKind};
use spinetwin_protocols::igtl::header::{Deframer, HeaderError};
use spinetwin_protocols::igtl::image;
use std::io::Read;
use std::sync::atomic::Ordering;
use std::time::Duration;

/// An OpenIGTLink timestamp (seconds in the high 32 bits, the fraction in the low 32)
/// in seconds.
pub fn timestamp_s(ts: u64) -> f64 {
    (ts >> 32) as f64 + (ts & 0xffff_ffff) as f64 / 4_294_967_296.0
}

/// Connect to `host:port` and read IMAGE messages; frames must be `expected` pixels and
/// are stamped on `clock` with the header's timestamp where the sender sets one (PLUS
/// does: Unix time, 32.32 fixed point), else their arrival less `latency_s`.
pub fn connect(
    host: &str,
    port: u16,
    expected: (u32, u32),
    clock: WallClock,
    latency_s: f64,
) -> Result<LiveFrames, DeviceError> {
    let mut s = crate::net::connect(
        host,
        port,
        DeviceKind::Ultrasound,
        "OpenIGTLink server",
        Duration::from_secs(3),
        Duration::from_millis(50),
    )?;
    LiveFrames::spawn("igtl-reader", clock, latency_s, move |shared, quit| {
        let mut d = Deframer::new();
        let mut buf = vec![0u8; 1 << 16];
        while !quit.load(Ordering::Relaxed) {
            match s.read(&mut buf) {
                Ok(0) => {
                    if let Ok(mut sh) = shared.lock() {
                        sh.ended("the OpenIGTLink server closed the connection");
                    }
                    return;
                }
                Ok(n) => d.push(&buf[..n]),
                Err(e) if crate::net::is_retry(&e) => {
                    continue;
                }
                Err(e) => {
                    if let Ok(mut sh) = shared.lock() {
                        sh.fail("OpenIGTLink read", e);
                    }
                    return;
                }
            }
            loop {
                let m = match d.next_message() {
                    Ok(Some(m)) => m,
                    Ok(None) => break,
                    Err(e @ HeaderError::TooLarge { .. }) => {
                        if let Ok(mut sh) = shared.lock() {
                            sh.fail("OpenIGTLink header", e);
                        }
                        return;
                    }
                    Err(e) => {
                        if let Ok(mut sh) = shared.lock() {
                            sh.reject(e.to_string());
                        }
                        continue;
                    }
                };
                let Ok(mut sh) = shared.lock() else { return };
                if m.header.type_name != "IMAGE" {
                    sh.reject(format!("`{}` message (not IMAGE)", m.header.type_name));
                    continue;
                }
                let content = if m.header.version >= 2 {
                    image::v2_content(&m.body)
                } else {
                    Ok(&m.body[..])
                };
                match content.and_then(image::decode) {
                    Ok(img) => {
                        let sent = match m.header.timestamp {
                            0 => SentAt::Unknown,
                            ts => SentAt::Unix(timestamp_s(ts)),
                        };
                        sh.frame(img.width, img.height, img.pixels, expected, sent);
                    }
                    Err(e) => sh.reject(e.to_string()),
                }
            }
        }
    })
}
