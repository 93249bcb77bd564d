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
    let fail = |detail: String| DeviceError::Disconnected { device, detail };
    let addr = (host, port)
        .to_socket_addrs()
        .map_err(|e| fail(format!("cannot resolve {host}:{port} ({what}): {e}")))?
        .next()
        .ok_or_else(|| fail(format!("{host}:{port} ({what}) resolves to no address")))?;
    let s = TcpStream::connect_timeout(&addr, connect_timeout)
        .map_err(|e| fail(format!("{what} at {addr}: {e}")))?;
    s.set_read_timeout(Some(read_timeout))
        .and_then(|()| s.set_nodelay(true))
        .map_err(|e| fail(format!("{what} socket: {e}")))?;
    Ok(s)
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
