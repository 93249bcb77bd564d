//! Opening a driver's TCP connection: resolve, connect with a timeout, set the read
//! timeout; every failure a [`DeviceError`] naming the device and the address.

use spinetwin_core::hal::{DeviceError, DeviceKind};
use std::net::{TcpStream, ToSocketAddrs};
use std::time::Duration;

/// Connect to `host:port` for `device` (`what` names the service in errors).
pub fn connect(
    host: &str,
    port: u16,
    device: DeviceKind,
    what: &str,
    connect_timeout: Duration,
    read_timeout: Duration,
) -> Result<TcpStream, DeviceError> {
    let addr = (host, port)
        .to_socket_addrs()
        .map_err(link(device, format!("resolving {host}:{port} ({what})")))?
        .next()
        .ok_or_else(|| DeviceError::Disconnected {
            device,
            detail: format!("{host}:{port} ({what}) resolves to no address"),
        })?;
    let s = TcpStream::connect_timeout(&addr, connect_timeout)
        .map_err(link(device, format!("connecting to {what} at {addr}")))?;
    s.set_read_timeout(Some(read_timeout))
        .and_then(|()| s.set_nodelay(true))
        .map_err(link(device, format!("setting up the {what} socket")))?;
    Ok(s)
}

/// The error of an I/O call on `device`'s link while doing `what`, keeping the I/O
/// error as its source.
pub fn link(
    device: DeviceKind,
    what: impl Into<String>,
) -> impl FnOnce(std::io::Error) -> DeviceError {
    let what = what.into();
    move |source| DeviceError::Link {
        device,
        what,
        source,
    }
}

/// Whether a read error only means "nothing yet" (a read timeout, an interrupted
/// call): the reader tries again.
pub fn is_retry(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::WouldBlock
            | std::io::ErrorKind::TimedOut
            | std::io::ErrorKind::Interrupted
    )
}

/// Why a device's reader thread stopped: what it was doing, and the error that stopped
/// it where there was one (a peer that closes the stream has none). Kept behind an `Arc`
/// so every later call on the device reports the same failure
/// ([`DeviceError::Lost`]).
#[derive(Debug, thiserror::Error)]
#[error("{what}")]
pub struct ReaderStopped {
    what: String,
    #[source]
    source: Option<Box<dyn std::error::Error + Send + Sync>>,
}

impl ReaderStopped {
    /// Stopped while doing `what`, by `source` where there was an error.
    pub fn new(
        what: impl Into<String>,
        source: Option<Box<dyn std::error::Error + Send + Sync>>,
    ) -> Self {
        Self {
            what: what.into(),
            source,
        }
    }

    /// The failure as the device reports it.
    pub fn to_device_error(self: &std::sync::Arc<Self>, device: DeviceKind) -> DeviceError {
        DeviceError::Lost {
            device,
            source: std::sync::Arc::clone(self)
                as std::sync::Arc<dyn std::error::Error + Send + Sync>,
        }
    }
}
