//! Sending the control program to the script interface the way UR's script manual asks:
//! write the one `def ... end` program, then read at least 79 bytes of the controller's
//! state packages before closing the socket (a client that closes at once may have its
//! program discarded), and check that what came back is one.

use super::codec;
use crate::net::link;
use spinetwin_core::hal::{DeviceError, DeviceKind};
use spinetwin_protocols::ur::secondary::{MIN_READ_BYTES, PackageHeader};
use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

/// Send `text` to the script interface at `addr`; returns the header of the first
/// package the controller sent back.
pub fn upload(
    addr: SocketAddr,
    text: &str,
    timeout: Duration,
) -> Result<PackageHeader, DeviceError> {
    let mut s = TcpStream::connect_timeout(&addr, timeout)
        .map_err(link(DeviceKind::Arm, format!("script interface {addr}")))?;
    s.set_read_timeout(Some(timeout))
        .map_err(link(DeviceKind::Arm, "script interface socket"))?;
    s.write_all(text.as_bytes())
        .and_then(|()| s.flush())
        .map_err(link(DeviceKind::Arm, "sending the control program"))?;
    let mut got = Vec::with_capacity(256);
    let mut buf = [0u8; 512];
    while got.len() < MIN_READ_BYTES {
        let n = s.read(&mut buf).map_err(link(
            DeviceKind::Arm,
            format!(
                "reading the controller's state from the script interface ({} of {MIN_READ_BYTES} bytes)",
                got.len()
            ),
        ))?;
        if n == 0 {
            return Err(DeviceError::Disconnected {
                device: DeviceKind::Arm,
                detail: format!(
                    "the script interface closed after {} of the {MIN_READ_BYTES} bytes to read",
                    got.len()
                ),
            });
        }
        got.extend_from_slice(&buf[..n]);
    }
    let header =
        PackageHeader::decode(&got).map_err(codec("the script interface's state package"))?;
    // Everything that has arrived is read, so the close is an orderly one.
    s.set_read_timeout(Some(Duration::from_millis(5)))
        .map_err(link(DeviceKind::Arm, "script interface socket"))?;
    while matches!(s.read(&mut buf), Ok(n) if n > 0) {}
    let _ = s.shutdown(std::net::Shutdown::Both);
    Ok(header)
}
