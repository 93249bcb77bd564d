//! Non-blocking loopback connections for the emulators: accept, read what is there,
//! queue writes; a client that stops reading is dropped rather than waited for.

use std::io::{ErrorKind, Read, Write};
use std::net::{TcpListener, TcpStream};

/// Bytes queued for one client at most before it is dropped as too slow (a few
/// seconds of frames).
const MAX_OUT: usize = 16 << 20;

/// One client.
#[derive(Debug)]
pub struct Conn {
    stream: TcpStream,
    out: Vec<u8>,
    /// Whether the connection is still usable.
    pub open: bool,
    /// Whether it ended by a reset (the peer closed it with bytes it had not read),
    /// not by an orderly close.
    pub reset: bool,
}

impl Conn {
    fn new(stream: TcpStream) -> Option<Self> {
        stream.set_nonblocking(true).ok()?;
        stream.set_nodelay(true).ok()?;
        Some(Self {
            stream,
            out: Vec::new(),
            open: true,
            reset: false,
        })
    }

    /// Read what has arrived into `into`; marks the connection closed on EOF or error.
    pub fn read_available(&mut self, into: &mut Vec<u8>) {
        let mut buf = [0u8; 8192];
        while self.open {
            match self.stream.read(&mut buf) {
                Ok(0) => self.open = false,
                Ok(n) => into.extend_from_slice(&buf[..n]),
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => {
                    self.reset |= e.kind() == ErrorKind::ConnectionReset;
                    self.open = false;
                }
            }
        }
    }

    /// Whether the peer has reset the connection since (a reset that came after its
    /// orderly close: bytes sent to it arrived after it had closed the socket, unread).
    pub fn peer_reset(&self) -> bool {
        self.reset
            // After the peer's orderly close, Linux reports a later reset as EPIPE.
            || matches!(
                self.stream.take_error(),
                Ok(Some(e)) if matches!(e.kind(), ErrorKind::ConnectionReset | ErrorKind::BrokenPipe)
            )
    }

    /// Queue bytes and write what the socket takes now.
    pub fn send(&mut self, bytes: &[u8]) {
        if !self.open {
            return;
        }
        self.out.extend_from_slice(bytes);
        if self.out.len() > MAX_OUT {
            self.open = false;
            return;
        }
        self.flush();
    }

    /// Write what the socket takes now.
    pub fn flush(&mut self) {
        while self.open && !self.out.is_empty() {
            match self.stream.write(&self.out) {
                Ok(0) => self.open = false,
                Ok(n) => {
                    self.out.drain(..n);
                }
                Err(e) if e.kind() == ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(_) => self.open = false,
            }
        }
    }

    /// Close the connection now.
    pub fn close(&mut self) {
        let _ = self.stream.shutdown(std::net::Shutdown::Both);
        self.open = false;
    }
}

/// Accept every pending connection on `l`.
pub fn accept_all(l: &TcpListener, into: &mut Vec<Conn>) {
    while let Ok((s, _)) = l.accept() {
        if let Some(c) = Conn::new(s) {
            into.push(c);
        }
    }
}

/// A non-blocking listener on `host:port` (port 0: any free port) and its port.
pub fn listen(host: std::net::IpAddr, port: u16) -> std::io::Result<(TcpListener, u16)> {
    let l = TcpListener::bind((host, port))?;
    l.set_nonblocking(true)?;
    let p = l.local_addr()?.port();
    Ok((l, p))
}
