//! The controller's primary/secondary client interface (ports 30001-30002, where the
//! script interface listens): every package is a big-endian `u32` length (header
//! included) and a `u8` type. A client that sends a program must read at least
//! [`MIN_READ_BYTES`] of these packages before it closes the socket, or the controller
//! may discard the program (UR's script manual).

/// Bytes a script client must read before it closes the socket.
pub const MIN_READ_BYTES: usize = 79;

/// Package type: robot state message (its sub-packages follow).
pub const ROBOT_STATE: u8 = 16;
/// Package type: robot message (version, text, errors).
pub const ROBOT_MESSAGE: u8 = 20;
/// Package type: program state message.
pub const PROGRAM_STATE_MESSAGE: u8 = 25;

/// Sub-package type of a robot state message: robot mode data.
pub const ROBOT_MODE_DATA: u8 = 0;
/// Sub-package type of a robot state message: cartesian info.
pub const CARTESIAN_INFO: u8 = 4;

/// The largest package length accepted when decoding (bytes).
const MAX_PACKAGE: u32 = 1 << 16;

/// A package's header: its length (header included) and type.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PackageHeader {
    /// Length, header included (bytes).
    pub length: u32,
    /// Type.
    pub kind: u8,
}

/// Why bytes are not a package header.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SecondaryError {
    /// Fewer than five bytes.
    #[error("{got} bytes, a package header has 5")]
    Short {
        /// Bytes given.
        got: usize,
    },
    /// A length shorter than the header or implausibly long.
    #[error("package length {length} (allowed 5 to {MAX_PACKAGE})")]
    Length {
        /// The length field.
        length: u32,
    },
    /// A type the controller does not send.
    #[error("package type {kind} (the controller sends 16, 20, 25 and others below 30)")]
    Kind {
        /// The type field.
        kind: u8,
    },
}

impl PackageHeader {
    /// Decode the header at the start of `b`.
    pub fn decode(b: &[u8]) -> Result<Self, SecondaryError> {
        let h = b.get(..5).ok_or(SecondaryError::Short { got: b.len() })?;
        let length = u32::from_be_bytes([h[0], h[1], h[2], h[3]]);
        if !(5..=MAX_PACKAGE).contains(&length) {
            return Err(SecondaryError::Length { length });
        }
        let kind = h[4];
        if kind >= 30 {
            return Err(SecondaryError::Kind { kind });
        }
        Ok(Self { length, kind })
    }
}

/// What a robot state package says (the part the emulator fills in).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct RobotState {
    /// Controller time (microseconds).
    pub timestamp_us: u64,
    /// Whether a program runs.
    pub program_running: bool,
    /// The robot mode.
    pub robot_mode: u8,
    /// TCP pose: x, y, z (m), rotation vector (rad).
    pub tcp_pose: [f64; 6],
    /// TCP offset from the flange.
    pub tcp_offset: [f64; 6],
}

fn sub_package(kind: u8, body: &[u8], out: &mut Vec<u8>) {
    let len = (5 + body.len()) as u32;
    out.extend_from_slice(&len.to_be_bytes());
    out.push(kind);
    out.extend_from_slice(body);
}

/// A robot state message (type 16) with robot mode data and cartesian info, in the
/// e-Series layout: 153 bytes, more than [`MIN_READ_BYTES`].
pub fn robot_state_message(s: &RobotState) -> Vec<u8> {
    let mut mode = Vec::with_capacity(42);
    mode.extend_from_slice(&s.timestamp_us.to_be_bytes());
    // Real robot connected, enabled, powered; not e-stopped nor protective-stopped.
    mode.extend_from_slice(&[1, 1, 1, 0, 0]);
    mode.push(u8::from(s.program_running));
    mode.push(0); // not paused
    mode.push(s.robot_mode);
    mode.push(0); // control mode: position
    for f in [1.0f64, 1.0, 1.0] {
        mode.extend_from_slice(&f.to_be_bytes());
    }
    mode.push(0); // reserved
    let mut cart = Vec::with_capacity(96);
    for v in s.tcp_pose.iter().chain(&s.tcp_offset) {
        cart.extend_from_slice(&v.to_be_bytes());
    }
    let mut body = Vec::new();
    sub_package(ROBOT_MODE_DATA, &mode, &mut body);
    sub_package(CARTESIAN_INFO, &cart, &mut body);
    let mut out = Vec::with_capacity(5 + body.len());
    sub_package(ROBOT_STATE, &body, &mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_robot_state_message_is_long_enough_and_its_header_decodes() {
        let m = robot_state_message(&RobotState::default());
        assert_eq!(m.len(), 153);
        assert!(m.len() >= MIN_READ_BYTES);
        let h = PackageHeader::decode(&m).unwrap();
        assert_eq!((h.length as usize, h.kind), (m.len(), ROBOT_STATE));
        // The first sub-package: robot mode data, 47 bytes.
        assert_eq!(PackageHeader::decode(&m[5..]).unwrap().length, 47);
        assert_eq!(
            PackageHeader::decode(&m[..3]),
            Err(SecondaryError::Short { got: 3 })
        );
        assert_eq!(
            PackageHeader::decode(&[0, 0, 0, 2, 16]),
            Err(SecondaryError::Length { length: 2 })
        );
        assert_eq!(
            PackageHeader::decode(&[0, 0, 0, 9, 200]),
            Err(SecondaryError::Kind { kind: 200 })
        );
    }
}
