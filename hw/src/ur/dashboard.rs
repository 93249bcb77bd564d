//! A client of the controller's dashboard server (port 29999): one command a line, one
//! reply a line. The driver uses it before sending its program: whether the robot is in
//! Remote Control, whether a program runs, and to stop it.

use crate::net::link;
use spinetwin_core::hal::{DeviceError, DeviceKind};
use spinetwin_protocols::ur::dashboard::GREETING;
use std::io::{BufRead, BufReader, Write};
use std::net::TcpStream;
use std::time::Duration;

/// A connected dashboard client.
pub struct Dashboard {
    reader: BufReader<TcpStream>,
    writer: TcpStream,
    /// The greeting line the server sent.
    pub greeting: String,
}

fn protocol(detail: String) -> DeviceError {
    DeviceError::Protocol {
        device: DeviceKind::Arm,
        detail,
    }
}

impl Dashboard {
    /// Connect to `host:port` and read the greeting.
    pub fn connect(host: &str, port: u16, timeout: Duration) -> Result<Self, DeviceError> {
        let stream = crate::net::connect(
            host,
            port,
            DeviceKind::Arm,
            "dashboard server",
            timeout,
            timeout,
        )?;
        let writer = stream
            .try_clone()
            .map_err(link(DeviceKind::Arm, "dashboard server socket"))?;
        let mut d = Self {
            reader: BufReader::new(stream),
            writer,
            greeting: String::new(),
        };
        let greeting = d.line("the dashboard server's greeting")?;
        if !greeting.starts_with(GREETING) {
            return Err(protocol(format!(
                "{host}:{port} is not a UR dashboard server (it greeted {greeting:?})"
            )));
        }
        d.greeting = greeting;
        Ok(d)
    }

    fn line(&mut self, what: &str) -> Result<String, DeviceError> {
        let mut raw = Vec::new();
        let n = self
            .reader
            .read_until(b'\n', &mut raw)
            .map_err(link(DeviceKind::Arm, format!("reading {what}")))?;
        if n == 0 {
            return Err(DeviceError::Disconnected {
                device: DeviceKind::Arm,
                detail: format!("the dashboard server closed the connection before {what}"),
            });
        }
        Ok(String::from_utf8_lossy(&raw).trim().to_owned())
    }

    /// Send `command` and read its reply.
    pub fn ask(&mut self, command: &str) -> Result<String, DeviceError> {
        self.writer
            .write_all(format!("{command}\n").as_bytes())
            .map_err(link(DeviceKind::Arm, format!("dashboard `{command}`")))?;
        self.line(&format!("the reply to `{command}`"))
    }
}

impl Drop for Dashboard {
    fn drop(&mut self) {
        let _ = self.writer.write_all(b"quit\n");
        let _ = self.writer.shutdown(std::net::Shutdown::Both);
    }
}
