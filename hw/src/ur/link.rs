//! The RTDE link: request/reply during setup, and the reader thread that keeps the
//! newest state (and the first failure) for the driver.

use crate::clock::WallClock;
use crate::net::link;
use spinetwin_core::hal::{DeviceError, DeviceKind};
use spinetwin_protocols::rtde::message::{Reply, Request};
use spinetwin_protocols::rtde::recipe::Recipe;
use spinetwin_protocols::rtde::wire::Deframer;
use spinetwin_protocols::ur::status::Status;
use std::io::{Read, Write};
use std::net::TcpStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

use super::{codec, err};

/// Why the RTDE reader thread stopped.
#[derive(Debug, thiserror::Error)]
pub(super) enum ReaderFailure {
    /// The byte stream is not RTDE framing: corrupt (RTDE has no resynchronisation, so
    /// the link is given up).
    #[error("the RTDE stream is corrupt (no resynchronisation after a bad package size)")]
    Framing(#[source] spinetwin_protocols::rtde::wire::FrameError),
    /// A package could not be decoded.
    #[error("an RTDE package is corrupt")]
    Package(#[source] spinetwin_protocols::rtde::message::MessageError),
    /// A data package does not fit the output recipe.
    #[error("RTDE data package does not match the output recipe")]
    RecipeMismatch,
    /// The controller closed the connection.
    #[error("the controller closed the RTDE connection")]
    Closed,
    /// Reading the socket failed.
    #[error("RTDE read")]
    Read(#[source] std::io::Error),
}

#[derive(Debug, Default)]
pub(super) struct Shared {
    pub(super) status: Option<(f64, Status)>,
    pub(super) link_error: Option<Arc<ReaderFailure>>,
    pub(super) packages: u64,
    pub(super) max_gap_s: f64,
    pub(super) texts: Vec<String>,
}

/// Send a request and wait for the reply of the same type (text messages are kept).
pub(super) fn exchange(
    stream: &mut TcpStream,
    deframer: &mut Deframer,
    request: &Request,
    texts: &mut Vec<String>,
) -> Result<Reply, DeviceError> {
    let bytes = request.encode().map_err(codec("RTDE request"))?;
    stream
        .write_all(&bytes)
        .map_err(link(DeviceKind::Arm, "RTDE write"))?;
    let want = bytes[2];
    let mut buf = [0u8; 4096];
    loop {
        while let Some(p) = deframer.next_package().map_err(codec("RTDE framing"))? {
            match Reply::decode(&p).map_err(codec("RTDE reply"))? {
                Reply::Text(t) => texts.push(t.message),
                r if p.kind == want => return Ok(r),
                _ => {} // data from an earlier start: ignored during setup
            }
        }
        let n = match stream.read(&mut buf) {
            Ok(n) => n,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                let after = stream.read_timeout().ok().flatten().map_or_else(
                    || "the read timeout".to_owned(),
                    |d| format!("{:.1} s", d.as_secs_f64()),
                );
                let at = stream
                    .peer_addr()
                    .map_or_else(|_| "the controller".to_owned(), |a| a.to_string());
                return Err(err(format!(
                    "timed out after {after} waiting for the controller at {at} to answer `{}`",
                    char::from(want)
                )));
            }
            Err(e) => {
                return Err(link(
                    DeviceKind::Arm,
                    format!("RTDE: no reply to `{}`", char::from(want)),
                )(e));
            }
        };
        if n == 0 {
            return Err(err("RTDE: the controller closed the connection"));
        }
        deframer.push(&buf[..n]);
    }
}

pub(super) fn reader_loop(
    mut stream: TcpStream,
    mut deframer: Deframer,
    recipe: Recipe,
    shared: Arc<Mutex<Shared>>,
    quit: Arc<AtomicBool>,
    clock: WallClock,
) {
    let mut buf = vec![0u8; 16384];
    let fail = |why: ReaderFailure| {
        if let Ok(mut s) = shared.lock() {
            s.link_error.get_or_insert(Arc::new(why));
        }
    };
    while !quit.load(Ordering::Relaxed) {
        loop {
            let p = match deframer.next_package() {
                Ok(Some(p)) => p,
                Ok(None) => break,
                Err(e) => return fail(ReaderFailure::Framing(e)),
            };
            let t = clock.now_s();
            match Reply::decode(&p) {
                Ok(Reply::Data { recipe: id, values }) if id == recipe.id => {
                    let status = recipe
                        .decode(&values)
                        .ok()
                        .and_then(|v| Status::from_values(&recipe, &v));
                    match status {
                        Some(st) => {
                            if let Ok(mut s) = shared.lock() {
                                if let Some((prev, _)) = s.status {
                                    s.max_gap_s = s.max_gap_s.max(t - prev);
                                }
                                s.status = Some((t, st));
                                s.packages += 1;
                            }
                        }
                        None => {
                            return fail(ReaderFailure::RecipeMismatch);
                        }
                    }
                }
                Ok(Reply::Text(m)) => {
                    if let Ok(mut s) = shared.lock() {
                        s.texts.push(m.message);
                    }
                }
                Ok(_) => {}
                Err(e) => return fail(ReaderFailure::Package(e)),
            }
        }
        match stream.read(&mut buf) {
            Ok(0) => return fail(ReaderFailure::Closed),
            Ok(n) => deframer.push(&buf[..n]),
            Err(e) if crate::net::is_retry(&e) => {}
            Err(e) => return fail(ReaderFailure::Read(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use std::net::TcpListener;

    #[test]
    fn a_bad_package_size_is_reported_as_corruption_not_as_a_closed_link() {
        let l = TcpListener::bind("127.0.0.1:0").unwrap();
        let addr = l.local_addr().unwrap();
        let client = TcpStream::connect(addr).unwrap();
        client
            .set_read_timeout(Some(std::time::Duration::from_millis(50)))
            .unwrap();
        let (mut server, _) = l.accept().unwrap();
        // A package header declaring 1 byte (less than its own 3-byte header).
        server.write_all(&[0, 1, b'U', 0xAA, 0xBB]).unwrap();
        let recipe =
            Recipe::from_reply(1, &["timestamp".to_owned()], &["DOUBLE".to_owned()]).unwrap();
        let shared = Arc::new(Mutex::new(Shared::default()));
        let quit = Arc::new(AtomicBool::new(false));
        let reader = {
            let (shared, quit) = (Arc::clone(&shared), Arc::clone(&quit));
            std::thread::spawn(move || {
                reader_loop(
                    client,
                    Deframer::new(),
                    recipe,
                    shared,
                    quit,
                    WallClock::new(),
                )
            })
        };
        reader.join().unwrap();
        let failure = shared.lock().unwrap().link_error.clone().unwrap();
        assert!(matches!(*failure, ReaderFailure::Framing(_)), "{failure:?}");
        let shown = spinetwin_core::hal::error_chain(&*failure);
        assert!(
            shown.contains("corrupt") && !shown.contains("closed"),
            "{shown}"
        );
        drop(server);
    }
}
