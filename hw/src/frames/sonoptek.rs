//! Frames from the Sonoptek scanning software's WebSocket (codec in
//! `spinetwin_protocols::sonoptek`): one configuration command, then one binary message
//! a frame; the header is kept in the reader's stats, not interpreted.

use crate::clock::WallClock;
use crate::frames::{LiveFrames, SentAt};
use spinetwin_core::hal::{DeviceError, DeviceKind};
use spinetwin_protocols::sonoptek::{config_command, decode_frame};
use std::sync::atomic::Ordering;
use std::time::Duration;
use tungstenite::Message;

/// Connect to the scanning software at `host:port`, send the configuration and read
/// frames of `expected` size.
pub fn connect(
    host: &str,
    port: u16,
    expected: (u32, u32),
    us_module: u8,
    clock: WallClock,
    latency_s: f64,
) -> Result<LiveFrames, DeviceError> {
    let fail = |what: String| {
        move |e: tungstenite::Error| DeviceError::Codec {
            device: DeviceKind::Ultrasound,
            what,
            source: Box::new(e),
        }
    };
    let s = crate::net::connect(
        host,
        port,
        DeviceKind::Ultrasound,
        "Sonoptek stream",
        Duration::from_secs(3),
        Duration::from_secs(3),
    )?;
    let handshake = format!("WebSocket handshake with {host}:{port}");
    let (mut ws, _) =
        tungstenite::client(format!("ws://{host}:{port}/"), s).map_err(|e| match e {
            tungstenite::HandshakeError::Failure(e) => fail(handshake)(e),
            tungstenite::HandshakeError::Interrupted(_) => DeviceError::Disconnected {
                device: DeviceKind::Ultrasound,
                detail: format!("{handshake}: interrupted"),
            },
        })?;
    ws.send(Message::text(config_command(us_module)))
        .map_err(fail("sending the configuration".into()))?;
    ws.get_mut()
        .set_read_timeout(Some(Duration::from_millis(50)))
        .map_err(crate::net::link(DeviceKind::Ultrasound, "Sonoptek socket"))?;
    LiveFrames::spawn("sonoptek-reader", clock, latency_s, move |shared, quit| {
        while !quit.load(Ordering::Relaxed) {
            let msg = match ws.read() {
                Ok(m) => m,
                Err(tungstenite::Error::Io(e)) if crate::net::is_retry(&e) => {
                    continue;
                }
                Err(e) => {
                    if let Ok(mut sh) = shared.lock() {
                        sh.fail("Sonoptek stream", e);
                    }
                    return;
                }
            };
            let Ok(mut sh) = shared.lock() else { return };
            match msg {
                Message::Binary(b) => match decode_frame(&b, expected) {
                    Ok((header, pixels)) => {
                        sh.set_header(header);
                        // The header's layout is unpublished: no timestamp is read.
                        sh.frame(
                            expected.0,
                            expected.1,
                            pixels.to_vec(),
                            expected,
                            SentAt::Unknown,
                        );
                    }
                    Err(e) => sh.reject(e.to_string()),
                },
                Message::Text(t) => sh.note(t.as_str()),
                Message::Close(_) => {
                    sh.ended("the scanning software closed the stream");
                    return;
                }
                _ => {}
            }
        }
        let _ = ws.close(None);
    })
}
