//! The FT300's Modbus RTU requests and replies around the stream (slave 9): reading its
//! identity (firmware version at register 500, serial number at 510, production year at
//! 514, as Robotiq's driver reads them) with function 0x03, and the echo of the stream
//! start (function 0x10 at register 410). Requests carry the CRC-16 low byte first.

use super::stream::{SLAVE, STREAM_REGISTER, STREAM_VALUE, crc16};

/// First register of the firmware version (three registers).
pub const REGISTER_FIRMWARE: u16 = 500;
/// First register of the serial number (four registers).
pub const REGISTER_SERIAL: u16 = 510;
/// The production year register.
pub const REGISTER_YEAR: u16 = 514;

/// Why bytes are not the reply expected.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ModbusError {
    /// Not all of it has arrived yet.
    #[error("{got} of {want} bytes")]
    Incomplete {
        /// Bytes there.
        got: usize,
        /// Bytes a whole reply has.
        want: usize,
    },
    /// From another slave or for another function.
    #[error("slave {slave}, function {function:#04x}: not a reply to this request")]
    Unexpected {
        /// The slave address.
        slave: u8,
        /// The function code.
        function: u8,
    },
    /// The slave answered with an exception.
    #[error("exception {code} for function {function:#04x}")]
    Exception {
        /// The request's function.
        function: u8,
        /// The exception code.
        code: u8,
    },
    /// The CRC does not match.
    #[error("CRC {got:#06x}, computed {computed:#06x}")]
    Crc {
        /// The CRC sent.
        got: u16,
        /// The CRC of the bytes.
        computed: u16,
    },
    /// The reply's byte count is not the registers asked for.
    #[error("a reply of {got} data bytes to a read of {want}")]
    ByteCount {
        /// The byte count the reply says.
        got: u8,
        /// Bytes asked for.
        want: usize,
    },
    /// The echo names another register or count.
    #[error("echo of register {register}, {count} registers; expected {STREAM_REGISTER}, 1")]
    WrongEcho {
        /// Register echoed.
        register: u16,
        /// Count echoed.
        count: u16,
    },
}

fn with_crc(mut b: Vec<u8>) -> Vec<u8> {
    let crc = crc16(&b);
    b.extend_from_slice(&crc.to_le_bytes());
    b
}

fn check_crc(frame: &[u8]) -> Result<(), ModbusError> {
    let n = frame.len();
    let got = u16::from_le_bytes([frame[n - 2], frame[n - 1]]);
    let computed = crc16(&frame[..n - 2]);
    if got == computed {
        Ok(())
    } else {
        Err(ModbusError::Crc { got, computed })
    }
}

/// Read `count` holding registers from `base` (function 0x03).
pub fn read_request(base: u16, count: u16) -> Vec<u8> {
    let [bh, bl] = base.to_be_bytes();
    let [ch, cl] = count.to_be_bytes();
    with_crc(vec![SLAVE, 0x03, bh, bl, ch, cl])
}

/// The reply to [`read_request`] for `count` registers at the start of `b`.
pub fn decode_read_reply(b: &[u8], count: u16) -> Result<Vec<u16>, ModbusError> {
    if b.len() >= 5 && b[0] == SLAVE && b[1] == 0x83 {
        check_crc(&b[..5])?;
        return Err(ModbusError::Exception {
            function: 0x03,
            code: b[2],
        });
    }
    let want = 5 + 2 * usize::from(count);
    if b.len() < 2 {
        return Err(ModbusError::Incomplete { got: b.len(), want });
    }
    if b[0] != SLAVE || b[1] != 0x03 {
        return Err(ModbusError::Unexpected {
            slave: b[0],
            function: b[1],
        });
    }
    if b.len() >= 3 && usize::from(b[2]) != 2 * usize::from(count) {
        return Err(ModbusError::ByteCount {
            got: b[2],
            want: 2 * usize::from(count),
        });
    }
    if b.len() < want {
        return Err(ModbusError::Incomplete { got: b.len(), want });
    }
    check_crc(&b[..want])?;
    Ok(b[3..3 + 2 * usize::from(count)]
        .chunks(2)
        .map(|c| u16::from_be_bytes([c[0], c[1]]))
        .collect())
}

/// Check the echo the sensor sends for the stream start (function 0x10): slave,
/// function, register 410, one register, CRC.
pub fn check_start_echo(b: &[u8]) -> Result<(), ModbusError> {
    if b.len() < 8 {
        return Err(ModbusError::Incomplete {
            got: b.len(),
            want: 8,
        });
    }
    if b[0] != SLAVE || b[1] != 0x10 {
        return Err(ModbusError::Unexpected {
            slave: b[0],
            function: b[1],
        });
    }
    check_crc(&b[..8])?;
    let register = u16::from_be_bytes([b[2], b[3]]);
    let count = u16::from_be_bytes([b[4], b[5]]);
    if (register, count) != (STREAM_REGISTER, 1) {
        return Err(ModbusError::WrongEcho { register, count });
    }
    Ok(())
}

/// The firmware version as Robotiq writes it: three letters, three numbers
/// (`FTS-3.0.5`).
pub fn firmware_string(r: &[u16]) -> Option<String> {
    let b: Vec<u8> = r.iter().take(3).flat_map(|w| w.to_be_bytes()).collect();
    if b.len() < 6 || !b[..3].iter().all(u8::is_ascii_alphanumeric) {
        return None;
    }
    Some(format!(
        "{}{}{}-{}.{}.{}",
        char::from(b[0]),
        char::from(b[1]),
        char::from(b[2]),
        b[3],
        b[4],
        b[5]
    ))
}

/// The serial number as Robotiq writes it: three letters and a number
/// (`FTS-0042`), or `None` when unset.
pub fn serial_string(r: &[u16]) -> Option<String> {
    let b: Vec<u8> = r.iter().take(4).flat_map(|w| w.to_be_bytes()).collect();
    if b.len() < 8 {
        return None;
    }
    let n = u32::from_be_bytes([b[6], b[7], b[4], b[5]]);
    (n != 0 && b[..3].iter().all(u8::is_ascii_alphanumeric)).then(|| {
        format!(
            "{}{}{}-{n:04}",
            char::from(b[0]),
            char::from(b[1]),
            char::from(b[2])
        )
    })
}

/// A request the emulated sensor understands.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Request {
    /// Function 0x03.
    Read {
        /// First register.
        base: u16,
        /// Registers.
        count: u16,
    },
    /// Function 0x10 at register 410 with 0x0200: start the stream.
    StartStream,
}

/// The first request in `b` and the bytes it took; `None` while incomplete. Bytes that
/// start no request are skipped (counted in the second value).
pub fn next_request(b: &[u8]) -> (Option<Request>, usize) {
    let mut at = 0;
    while at < b.len() {
        let r = &b[at..];
        if r[0] != SLAVE {
            at += 1;
            continue;
        }
        if r.len() < 2 {
            return (None, at);
        }
        let len = match r[1] {
            0x03 => 8,
            0x10 => 11,
            _ => {
                at += 1;
                continue;
            }
        };
        if r.len() < len {
            return (None, at);
        }
        if check_crc(&r[..len]).is_err() {
            at += 1;
            continue;
        }
        let base = u16::from_be_bytes([r[2], r[3]]);
        let count = u16::from_be_bytes([r[4], r[5]]);
        let req = match r[1] {
            0x03 => Request::Read { base, count },
            _ if base == STREAM_REGISTER
                && count == 1
                && u16::from_be_bytes([r[7], r[8]]) == STREAM_VALUE =>
            {
                Request::StartStream
            }
            _ => {
                at += len;
                continue;
            }
        };
        return (Some(req), at + len);
    }
    (None, at)
}

/// The reply to a read of `regs` (function 0x03).
pub fn read_reply(regs: &[u16]) -> Vec<u8> {
    let mut b = vec![SLAVE, 0x03, (2 * regs.len()) as u8];
    for r in regs {
        b.extend_from_slice(&r.to_be_bytes());
    }
    with_crc(b)
}

/// The echo of the stream start (function 0x10).
pub fn start_echo() -> Vec<u8> {
    let [rh, rl] = STREAM_REGISTER.to_be_bytes();
    with_crc(vec![SLAVE, 0x10, rh, rl, 0x00, 0x01])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ft300::stream::start_stream_command;

    #[test]
    fn identity_and_start_round_trip_and_bad_bytes_are_named() {
        let fw = [u16::from_be_bytes(*b"FT"), u16::from_be_bytes([b'S', 3]), 5];
        let reply = read_reply(&fw);
        let regs = decode_read_reply(&reply, 3).unwrap();
        assert_eq!(firmware_string(&regs).as_deref(), Some("FTS-3.0.5"));
        let sn = [
            u16::from_be_bytes(*b"FT"),
            u16::from_be_bytes([b'S', 0]),
            42,
            0,
        ];
        assert_eq!(serial_string(&sn).as_deref(), Some("FTS-0042"));
        assert_eq!(serial_string(&[0; 4]), None);
        assert_eq!(
            decode_read_reply(&reply[..4], 3),
            Err(ModbusError::Incomplete { got: 4, want: 11 })
        );
        let mut bad = reply.clone();
        bad[4] ^= 1;
        assert!(matches!(
            decode_read_reply(&bad, 3),
            Err(ModbusError::Crc { .. })
        ));
        // The emulated sensor reads the driver's requests.
        let mut bytes = vec![0xFF, 0x00];
        bytes.extend(read_request(REGISTER_FIRMWARE, 3));
        bytes.extend(start_stream_command());
        let (r, used) = next_request(&bytes);
        assert_eq!(
            r,
            Some(Request::Read {
                base: 500,
                count: 3
            })
        );
        assert_eq!(next_request(&bytes[used..]).0, Some(Request::StartStream));
        assert_eq!(check_start_echo(&start_echo()), Ok(()));
        assert!(check_start_echo(&reply).is_err());
    }
}
