//! A small OpenIGTLink server: it accepts any number of clients (3D Slicer, pyigtl) and
//! sends each the messages it is given. Every client has its own writer thread and a
//! short queue; a client that cannot keep up loses messages (counted), never the scan.

use std::io::Write;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// Messages a client's queue holds: about 2 s of frames and poses at 10 frames/s.
const CLIENT_QUEUE: usize = 40;

/// How often the accepting thread looks for a new client or the stop.
const ACCEPT_POLL: Duration = Duration::from_millis(20);

/// How long one write may block before the client is given up (a stalled reader).
const WRITE_TIMEOUT: Duration = Duration::from_secs(2);

/// Why the server cannot start.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    /// The address does not resolve or cannot be bound.
    #[error("serving OpenIGTLink on {addr}")]
    Bind {
        /// The address asked for.
        addr: String,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The accepting thread could not start.
    #[error("starting the OpenIGTLink server's thread")]
    Thread(#[source] std::io::Error),
}

struct Client {
    tx: SyncSender<Arc<Vec<u8>>>,
    writer: JoinHandle<()>,
}

/// What the clients were sent, for the end of the scan.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ServeStats {
    /// Clients that connected.
    pub clients: u64,
    /// Messages handed to a client's queue.
    pub queued: u64,
    /// Messages a full queue had no room for.
    pub dropped: u64,
}

/// The running server.
pub struct Server {
    local: SocketAddr,
    clients: Arc<Mutex<Vec<Client>>>,
    stop: Arc<AtomicBool>,
    accept: Option<JoinHandle<()>>,
    connected: Arc<AtomicU64>,
    queued: u64,
    dropped: u64,
}

fn write_all(mut stream: TcpStream, rx: Receiver<Arc<Vec<u8>>>) {
    for msg in rx {
        if stream.write_all(&msg).is_err() {
            return;
        }
    }
    let _ = stream.flush();
    let _ = stream.shutdown(std::net::Shutdown::Both);
}

impl Server {
    /// Bind `addr` (HOST:PORT; port 0 picks a free one) and start accepting.
    pub fn bind(addr: &str) -> Result<Self, ServeError> {
        let bind_err = |source| ServeError::Bind {
            addr: addr.to_owned(),
            source,
        };
        let listener = TcpListener::bind(addr).map_err(bind_err)?;
        let local = listener.local_addr().map_err(bind_err)?;
        listener.set_nonblocking(true).map_err(bind_err)?;
        let clients: Arc<Mutex<Vec<Client>>> = Arc::default();
        let stop = Arc::new(AtomicBool::new(false));
        let connected = Arc::new(AtomicU64::new(0));
        let accept = {
            let (clients, stop, connected) = (clients.clone(), stop.clone(), connected.clone());
            std::thread::Builder::new()
                .name("igtl-accept".into())
                .spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        match listener.accept() {
                            Ok((stream, _peer)) => {
                                let ready = stream.set_nonblocking(false).is_ok()
                                    && stream.set_write_timeout(Some(WRITE_TIMEOUT)).is_ok();
                                if !ready {
                                    continue;
                                }
                                let _ = stream.set_nodelay(true);
                                let (tx, rx) = sync_channel(CLIENT_QUEUE);
                                let Ok(writer) = std::thread::Builder::new()
                                    .name("igtl-client".into())
                                    .spawn(move || write_all(stream, rx))
                                else {
                                    continue;
                                };
                                connected.fetch_add(1, Ordering::Relaxed);
                                if let Ok(mut c) = clients.lock() {
                                    c.push(Client { tx, writer });
                                }
                            }
                            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                                std::thread::sleep(ACCEPT_POLL)
                            }
                            Err(_) => std::thread::sleep(ACCEPT_POLL),
                        }
                    }
                })
                .map_err(ServeError::Thread)?
        };
        Ok(Self {
            local,
            clients,
            stop,
            accept: Some(accept),
            connected,
            queued: 0,
            dropped: 0,
        })
    }

    /// The address bound (the port chosen where 0 was asked for).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// Clients connected now.
    #[cfg(test)]
    pub fn client_count(&self) -> usize {
        self.clients.lock().map(|c| c.len()).unwrap_or(0)
    }

    /// Hand one message (header and body) to every client; a client that has gone is
    /// forgotten, one whose queue is full loses this message.
    pub fn broadcast(&mut self, msg: Vec<u8>) {
        let msg = Arc::new(msg);
        let Ok(mut clients) = self.clients.lock() else {
            return;
        };
        let (mut queued, mut dropped) = (0, 0);
        clients.retain(|c| match c.tx.try_send(msg.clone()) {
            Ok(()) => {
                queued += 1;
                true
            }
            Err(TrySendError::Full(_)) => {
                dropped += 1;
                true
            }
            Err(TrySendError::Disconnected(_)) => false,
        });
        self.queued += queued;
        self.dropped += dropped;
    }

    /// Stop accepting, let every client's writer send what it holds, and close.
    pub fn finish(mut self) -> ServeStats {
        self.close();
        ServeStats {
            clients: self.connected.load(Ordering::Relaxed),
            queued: self.queued,
            dropped: self.dropped,
        }
    }

    fn close(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(a) = self.accept.take() {
            let _ = a.join();
        }
        let clients = match self.clients.lock() {
            Ok(mut c) => std::mem::take(&mut *c),
            Err(_) => Vec::new(),
        };
        for c in clients {
            drop(c.tx);
            let _ = c.writer.join();
        }
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        self.close();
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;
    use std::io::Read;

    #[test]
    fn every_client_gets_every_message_in_order_and_the_end_closes_them() {
        let mut s = Server::bind("127.0.0.1:0").unwrap();
        let addr = s.local_addr();
        let mut a = TcpStream::connect(addr).unwrap();
        let mut b = TcpStream::connect(addr).unwrap();
        for _ in 0..200 {
            if s.client_count() == 2 {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(s.client_count(), 2);
        for k in 0..10u8 {
            s.broadcast(vec![k; 3]);
        }
        let stats = s.finish();
        assert_eq!(
            stats,
            ServeStats {
                clients: 2,
                queued: 20,
                dropped: 0
            }
        );
        for c in [&mut a, &mut b] {
            c.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
            let mut got = Vec::new();
            c.read_to_end(&mut got).unwrap();
            let want: Vec<u8> = (0..10u8).flat_map(|k| [k; 3]).collect();
            assert_eq!(got, want);
        }
    }

    #[test]
    fn a_client_that_left_is_forgotten_and_a_bad_address_is_named() {
        let mut s = Server::bind("127.0.0.1:0").unwrap();
        let c = TcpStream::connect(s.local_addr()).unwrap();
        for _ in 0..200 {
            if s.client_count() == 1 {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        drop(c);
        // Writes to a closed peer fail within a few messages; the client is then gone.
        for _ in 0..200 {
            s.broadcast(vec![0; 100_000]);
            if s.client_count() == 0 {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(s.client_count(), 0);
        let e = Server::bind("256.0.0.1:1").err().unwrap();
        assert!(e.to_string().contains("256.0.0.1:1"), "{e}");
    }
}
