//! RTDE framing: every package is a big-endian `u16` size (the 3-byte header included),
//! a `u8` type, then the payload. [`Deframer`] cuts a byte stream into packages.

/// Why bytes could not be framed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// A header declared a size below the header's own 3 bytes.
    #[error("RTDE package declares {size} bytes, less than its 3-byte header")]
    TooShort {
        /// The declared size.
        size: u16,
    },
}

/// One RTDE package.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Package {
    /// The type byte (`b'U'`, `b'V'`, ...).
    pub kind: u8,
    /// The payload after the header.
    pub payload: Vec<u8>,
}

/// The largest payload a package can carry.
pub const MAX_PAYLOAD: usize = u16::MAX as usize - 3;

/// Encode a package. `None` when the payload is over [`MAX_PAYLOAD`].
pub fn encode(kind: u8, payload: &[u8]) -> Option<Vec<u8>> {
    if payload.len() > MAX_PAYLOAD {
        return None;
    }
    let size = (payload.len() + 3) as u16;
    let mut out = Vec::with_capacity(payload.len() + 3);
    out.extend_from_slice(&size.to_be_bytes());
    out.push(kind);
    out.extend_from_slice(payload);
    Some(out)
}

/// Cuts a byte stream into packages.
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

    /// Bytes held that do not yet make a package.
    pub fn pending(&self) -> usize {
        self.buf.len()
    }

    /// The next whole package, `Ok(None)` when more bytes are needed. A bad header is an
    /// error and the stream cannot be trusted after it (RTDE has no resynchronisation
    /// marker): the caller drops the connection.
    pub fn next_package(&mut self) -> Result<Option<Package>, FrameError> {
        let [a, b, kind, ..] = self.buf[..] else {
            return Ok(None);
        };
        let size = u16::from_be_bytes([a, b]);
        if size < 3 {
            return Err(FrameError::TooShort { size });
        }
        let size = usize::from(size);
        if self.buf.len() < size {
            return Ok(None);
        }
        let payload = self.buf[3..size].to_vec();
        self.buf.drain(..size);
        Ok(Some(Package { kind, payload }))
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn packages_split_anywhere_come_out_whole_and_in_order() {
        let mut stream = encode(b'V', &[0, 2]).unwrap();
        stream.extend(encode(b'S', &[]).unwrap());
        stream.extend(encode(b'U', &[1; 300]).unwrap());
        for cut in 0..stream.len() {
            let mut d = Deframer::new();
            let mut got = Vec::new();
            d.push(&stream[..cut]);
            while let Some(p) = d.next_package().unwrap() {
                got.push(p);
            }
            d.push(&stream[cut..]);
            while let Some(p) = d.next_package().unwrap() {
                got.push(p);
            }
            let kinds: Vec<u8> = got.iter().map(|p| p.kind).collect();
            assert_eq!(kinds, b"VSU", "cut at {cut}");
            assert_eq!(got[2].payload.len(), 300);
            assert_eq!(d.pending(), 0);
        }
    }

    #[test]
    fn a_size_below_the_header_is_an_error_and_an_oversized_payload_is_refused() {
        let mut d = Deframer::new();
        d.push(&[0, 2, b'U']);
        assert_eq!(d.next_package(), Err(FrameError::TooShort { size: 2 }));
        assert!(encode(b'U', &vec![0; MAX_PAYLOAD + 1]).is_none());
        assert_eq!(encode(b'U', &vec![0; MAX_PAYLOAD]).unwrap().len(), 65535);
    }
}
