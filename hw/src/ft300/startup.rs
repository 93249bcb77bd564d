//! The FT300's start-up on its serial link, as Robotiq's driver does it: stop any
//! stream (the sensor streams after power-up, and ignores requests while it does) with
//! the jam signal until the line is quiet, read its identity (firmware version, serial
//! number, production year) with Modbus function 0x03, then start the stream with
//! function 0x10 and check the sensor's echo. A device that does not answer, or does not
//! answer as an FT300, is refused with what to check.

use spinetwin_core::hal::{DeviceError, DeviceKind};
use spinetwin_protocols::ft300::modbus::{
    ModbusError, REGISTER_FIRMWARE, REGISTER_SERIAL, REGISTER_YEAR, check_start_echo,
    decode_read_reply, firmware_string, read_request, serial_string,
};
use spinetwin_protocols::ft300::stream::{start_stream_command, stop_stream_command};
use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};

/// The line counts as quiet after this long without a byte (Robotiq: 80 ms).
const QUIET: Duration = Duration::from_millis(80);
/// Jam signals sent at most before giving up.
const JAM_TRIES: usize = 5;
/// How long a reply may take.
const REPLY_TIMEOUT: Duration = Duration::from_millis(300);

/// Who the sensor says it is.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct FtIdentity {
    /// Firmware version (`FTS-3.0.5`).
    pub firmware: String,
    /// Serial number, where set.
    pub serial: Option<String>,
    /// Production year, where it answered.
    pub production_year: Option<u16>,
}

fn fault(detail: String) -> DeviceError {
    DeviceError::Fault {
        device: DeviceKind::ForceSensor,
        detail,
    }
}

fn io(what: String) -> impl FnOnce(std::io::Error) -> DeviceError {
    crate::net::link(DeviceKind::ForceSensor, what)
}

/// Read until `QUIET` passes without a byte; `false` if bytes keep coming for `within`.
fn wait_quiet(port: &mut (impl Read + ?Sized), within: Duration) -> Result<bool, DeviceError> {
    let t0 = Instant::now();
    let mut last = Instant::now();
    let mut buf = [0u8; 256];
    while t0.elapsed() < within {
        match port.read(&mut buf) {
            Ok(0) => {}
            Ok(_) => last = Instant::now(),
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {}
            Err(e) => return Err(io("reading the FT300 line".into())(e)),
        }
        if last.elapsed() >= QUIET {
            return Ok(true);
        }
    }
    Ok(false)
}

/// Send `request` and read until `decode` takes the reply; the reply and the bytes
/// after it.
fn exchange<T>(
    port: &mut (impl Read + Write + ?Sized),
    request: &[u8],
    what: &str,
    decode: impl Fn(&[u8]) -> Result<(T, usize), ModbusError>,
) -> Result<(T, Vec<u8>), DeviceError> {
    port.write_all(request)
        .map_err(io(format!("sending the FT300 {what} request")))?;
    let t0 = Instant::now();
    let mut got = Vec::new();
    let mut buf = [0u8; 256];
    loop {
        match decode(&got) {
            Ok((v, used)) => return Ok((v, got.split_off(used.min(got.len())))),
            Err(ModbusError::Incomplete { .. }) => {}
            Err(e) => {
                return Err(fault(format!(
                    "the FT300 answered the {what} request with {e}: is this an FT300?"
                )));
            }
        }
        if t0.elapsed() > REPLY_TIMEOUT {
            return Err(fault(format!(
                "no answer to the {what} request within {} ms ({} bytes came): is the FT300 powered (24 V), on this port, at 19200 8N1, slave 9?",
                REPLY_TIMEOUT.as_millis(),
                got.len()
            )));
        }
        match port.read(&mut buf) {
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(e) if matches!(e.kind(), ErrorKind::TimedOut | ErrorKind::WouldBlock) => {}
            Err(e) => return Err(io(format!("reading the FT300 {what} reply"))(e)),
        }
    }
}

fn read_registers(
    port: &mut (impl Read + Write + ?Sized),
    base: u16,
    count: u16,
    what: &str,
) -> Result<Vec<u16>, DeviceError> {
    exchange(port, &read_request(base, count), what, |b| {
        decode_read_reply(b, count).map(|r| (r, 5 + 2 * usize::from(count)))
    })
    .map(|(r, _)| r)
}

/// Start the sensor on `port` (named `path` in errors); returns its identity and the
/// stream bytes that came with the echo.
pub fn start_up(
    port: &mut (impl Read + Write + ?Sized),
    path: &str,
) -> Result<(FtIdentity, Vec<u8>), DeviceError> {
    let mut quiet = false;
    for _ in 0..JAM_TRIES {
        port.write_all(&stop_stream_command())
            .map_err(io(format!("stopping the FT300 stream on {path}")))?;
        if wait_quiet(port, Duration::from_millis(500))? {
            quiet = true;
            break;
        }
    }
    if !quiet {
        return Err(fault(format!(
            "the device on {path} keeps sending after {JAM_TRIES} stop signals: not an FT300 stream, or a stuck one"
        )));
    }
    let fw = read_registers(port, REGISTER_FIRMWARE, 3, "firmware version")?;
    let firmware = firmware_string(&fw)
        .filter(|f| f.starts_with('F'))
        .ok_or_else(|| {
            fault(format!(
                "the device on {path} is not an FT300: its firmware version registers read {fw:04x?}"
            ))
        })?;
    let serial = read_registers(port, REGISTER_SERIAL, 4, "serial number")
        .ok()
        .and_then(|r| serial_string(&r));
    let production_year = read_registers(port, REGISTER_YEAR, 1, "production year")
        .ok()
        .and_then(|r| r.first().copied());
    let ((), rest) = exchange(port, &start_stream_command(), "stream start", |b| {
        check_start_echo(b).map(|()| ((), 8))
    })?;
    Ok((
        FtIdentity {
            firmware,
            serial,
            production_year,
        },
        rest,
    ))
}
