//! The OpenIGTLink message header (58 bytes, big-endian): version, type name, device
//! name, timestamp, body size, CRC-64 (ECMA-182) of the body. [`Deframer`] cuts a TCP
//! stream into checked messages.

/// Header length (bytes).
pub const HEADER_LEN: usize = 58;

/// The largest body accepted (bytes): a 4096 x 4096 16-bit image and then some.
pub const MAX_BODY: u64 = 64 << 20;

/// CRC-64 as OpenIGTLink computes it (ECMA-182 polynomial, initial 0, not reflected).
pub fn crc64(bytes: &[u8]) -> u64 {
    const POLY: u64 = 0x42F0_E1EB_A9EA_3693;
    let mut crc = 0u64;
    for &b in bytes {
        crc ^= u64::from(b) << 56;
        for _ in 0..8 {
            crc = if crc & (1 << 63) != 0 {
                (crc << 1) ^ POLY
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// Seconds as an OpenIGTLink timestamp: whole seconds in the upper 32 bits, the
/// fraction of a second in the lower 32 (negative and non-finite times give 0, "unset").
pub fn timestamp(seconds: f64) -> u64 {
    if !(seconds.is_finite() && seconds >= 0.0) || seconds >= 4_294_967_296.0 {
        return 0;
    }
    let whole = seconds.floor();
    let frac = ((seconds - whole) * 4_294_967_296.0).min(4_294_967_295.0);
    ((whole as u64) << 32) | frac as u64
}

/// A message header.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Header {
    /// Header version: 1, or 2 with an extended header and metadata in the body.
    pub version: u16,
    /// Message type (`IMAGE`, `STATUS`, ...).
    pub type_name: String,
    /// Device name.
    pub device: String,
    /// Timestamp: seconds in the upper 32 bits, fraction of a second in the lower.
    pub timestamp: u64,
    /// Body length (bytes).
    pub body_size: u64,
    /// CRC-64 of the body.
    pub crc: u64,
}

/// Why bytes are not an OpenIGTLink message.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum HeaderError {
    /// A body over [`MAX_BODY`]: the stream cannot be followed past it.
    #[error("OpenIGTLink body of {size} bytes is over the {max}-byte limit")]
    TooLarge {
        /// Declared size.
        size: u64,
        /// The limit.
        max: u64,
    },
    /// The body's CRC does not match the header's (the message is skipped).
    #[error("OpenIGTLink `{type_name}` message from `{device}` fails its CRC")]
    Crc {
        /// Message type.
        type_name: String,
        /// Device name.
        device: String,
    },
    /// A header version this side does not read.
    #[error("OpenIGTLink header version {version} (1 and 2 are read)")]
    Version {
        /// The version.
        version: u16,
    },
}

fn name(b: &[u8]) -> String {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

fn put_name(out: &mut Vec<u8>, s: &str, len: usize) {
    let b = s.as_bytes();
    let n = b.len().min(len);
    out.extend_from_slice(&b[..n]);
    out.resize(out.len() + len - n, 0);
}

fn be_u64(b: &[u8]) -> u64 {
    let mut a = [0; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_be_bytes(a)
}

impl Header {
    /// Read a header from its 58 bytes.
    pub fn decode(b: &[u8; HEADER_LEN]) -> Self {
        Self {
            version: u16::from_be_bytes([b[0], b[1]]),
            type_name: name(&b[2..14]),
            device: name(&b[14..34]),
            timestamp: be_u64(&b[34..42]),
            body_size: be_u64(&b[42..50]),
            crc: be_u64(&b[50..58]),
        }
    }

    /// A whole message: the header for `body` (size and CRC filled in), then the body.
    pub fn message(
        version: u16,
        type_name: &str,
        device: &str,
        timestamp: u64,
        body: &[u8],
    ) -> Vec<u8> {
        let mut out = Vec::with_capacity(HEADER_LEN + body.len());
        out.extend_from_slice(&version.to_be_bytes());
        put_name(&mut out, type_name, 12);
        put_name(&mut out, device, 20);
        out.extend_from_slice(&timestamp.to_be_bytes());
        out.extend_from_slice(&(body.len() as u64).to_be_bytes());
        out.extend_from_slice(&crc64(body).to_be_bytes());
        out.extend_from_slice(body);
        out
    }
}

/// A checked message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Message {
    /// Its header.
    pub header: Header,
    /// Its body.
    pub body: Vec<u8>,
}

/// Cuts a byte stream into messages, checking each body's CRC.
#[derive(Debug, Default)]
pub struct Deframer {
    buf: Vec<u8>,
}

impl Deframer {
    /// An empty deframer.
    pub fn new() -> Self {
        Self::default()
    }

    /// Append received bytes.
    pub fn push(&mut self, bytes: &[u8]) {
        self.buf.extend_from_slice(bytes);
    }

    /// The next message: `Ok(None)` when more bytes are needed; a CRC failure or an
    /// unknown version skips that message (the next call goes on after it); a body over
    /// the limit is an error after which the stream cannot be followed.
    pub fn next_message(&mut self) -> Result<Option<Message>, HeaderError> {
        let Some(h) = self.buf.first_chunk::<HEADER_LEN>() else {
            return Ok(None);
        };
        let header = Header::decode(h);
        if header.body_size > MAX_BODY {
            return Err(HeaderError::TooLarge {
                size: header.body_size,
                max: MAX_BODY,
            });
        }
        let total = HEADER_LEN + header.body_size as usize;
        if self.buf.len() < total {
            return Ok(None);
        }
        let body = self.buf[HEADER_LEN..total].to_vec();
        self.buf.drain(..total);
        if !(1..=2).contains(&header.version) {
            return Err(HeaderError::Version {
                version: header.version,
            });
        }
        if crc64(&body) != header.crc {
            return Err(HeaderError::Crc {
                type_name: header.type_name,
                device: header.device,
            });
        }
        Ok(Some(Message { header, body }))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn seconds_become_32_32_fixed_point_and_bad_times_unset() {
        assert_eq!(timestamp(1.5), (1 << 32) | (1 << 31));
        assert_eq!(timestamp(0.0), 0);
        assert_eq!(timestamp(-1.0), 0);
        assert_eq!(timestamp(f64::NAN), 0);
        let ts = timestamp(1_765_000_000.25);
        assert_eq!(ts >> 32, 1_765_000_000);
        assert_eq!(ts & 0xffff_ffff, 1 << 30);
    }

    #[test]
    fn the_crc_is_crc64_ecma182() {
        assert_eq!(crc64(b"123456789"), 0x6C40_DF5F_0B49_7347);
    }

    #[test]
    fn messages_split_anywhere_come_out_checked() {
        let a = Header::message(1, "IMAGE", "Probe", 7 << 32, &[1, 2, 3, 4]);
        let mut bad = Header::message(1, "STATUS", "Probe", 0, &[9; 10]);
        let n = bad.len();
        bad[n - 1] ^= 1;
        let mut stream = a.clone();
        stream.extend_from_slice(&bad);
        stream.extend_from_slice(&a);
        for split in 0..stream.len() {
            let mut d = Deframer::new();
            let mut got = Vec::new();
            let mut errors = Vec::new();
            for part in [&stream[..split], &stream[split..]] {
                d.push(part);
                loop {
                    match d.next_message() {
                        Ok(Some(m)) => got.push(m),
                        Ok(None) => break,
                        Err(e) => errors.push(e),
                    }
                }
            }
            assert_eq!(got.len(), 2, "split {split}");
            assert_eq!(got[0].header.type_name, "IMAGE");
            assert_eq!(got[0].header.device, "Probe");
            assert_eq!(got[0].header.timestamp, 7 << 32);
            assert_eq!(got[0].body, [1, 2, 3, 4]);
            assert!(matches!(errors.as_slice(), [HeaderError::Crc { .. }]));
        }
    }

    #[test]
    fn a_huge_body_is_refused_before_it_is_buffered() {
        let mut m = Header::message(1, "IMAGE", "x", 0, &[]);
        m[42..50].copy_from_slice(&(MAX_BODY + 1).to_be_bytes());
        let mut d = Deframer::new();
        d.push(&m);
        assert!(matches!(
            d.next_message(),
            Err(HeaderError::TooLarge { .. })
        ));
    }
}
