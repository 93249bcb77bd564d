//! A Sonoptek-style WebSocket frame server: after the client's JSON configuration it
//! answers two text messages, then sends each frame as one binary message of a 129-byte
//! header and the 640x480 pixels. The real header's layout is not published; this one
//! is the emulator's own (magic `STWN`, frame index u32, time f64, width and height u16,
//! all little-endian, zero padding).

use spinetwin_protocols::sonoptek::HEADER_LEN;
use std::net::TcpStream;
use std::sync::Arc;
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::time::Duration;
use tungstenite::Message;

/// Frames queued per client before it counts as too slow and frames are skipped.
const QUEUE: usize = 8;

/// One frame as the server sends it.
pub fn message(index: u32, t: f64, width: u16, height: u16, pixels: &[u8]) -> Vec<u8> {
    let mut m = Vec::with_capacity(HEADER_LEN + pixels.len());
    m.extend_from_slice(b"STWN");
    m.extend_from_slice(&index.to_le_bytes());
    m.extend_from_slice(&t.to_le_bytes());
    m.extend_from_slice(&width.to_le_bytes());
    m.extend_from_slice(&height.to_le_bytes());
    m.resize(HEADER_LEN, 0);
    m.extend_from_slice(pixels);
    m
}

/// A connected client's queue.
pub struct Client {
    tx: SyncSender<Arc<Vec<u8>>>,
    /// Whether the client's thread still runs.
    pub open: bool,
}

impl Client {
    /// Queue a frame; a full queue skips it, a gone client closes.
    pub fn send(&mut self, m: &Arc<Vec<u8>>) {
        match self.tx.try_send(Arc::clone(m)) {
            Ok(()) | Err(TrySendError::Full(_)) => {}
            Err(TrySendError::Disconnected(_)) => self.open = false,
        }
    }
}

fn serve(stream: TcpStream, rx: Receiver<Arc<Vec<u8>>>) {
    if stream.set_nonblocking(false).is_err()
        || stream
            .set_read_timeout(Some(Duration::from_secs(5)))
            .is_err()
    {
        return;
    }
    let Ok(mut ws) = tungstenite::accept(stream) else {
        return;
    };
    // The configuration command first.
    match ws.read() {
        Ok(Message::Text(t)) if t.as_str().contains("Us_Config") => {}
        _ => {
            let _ = ws.close(None);
            return;
        }
    }
    for reply in [
        "connected to the scanning software (spinetwin emulator)",
        "ready to stream",
    ] {
        if ws.send(Message::text(reply)).is_err() {
            return;
        }
    }
    while let Ok(m) = rx.recv() {
        if ws.send(Message::binary((*m).clone())).is_err() {
            return;
        }
    }
    let _ = ws.close(None);
}

/// Start serving a client that connected.
pub fn accept(stream: TcpStream) -> Option<Client> {
    let (tx, rx) = sync_channel(QUEUE);
    std::thread::Builder::new()
        .name("sonoptek-client".into())
        .spawn(move || serve(stream, rx))
        .ok()?;
    Some(Client { tx, open: true })
}
