//! The OpenIGTLink STRING body: a character encoding (IANA MIBenum), a length, the
//! bytes.

/// MIBenum of US-ASCII.
pub const US_ASCII: u16 = 3;
/// MIBenum of UTF-8.
pub const UTF_8: u16 = 106;

/// Why a STRING body cannot be read.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum StringError {
    /// Shorter than its 4-byte header or its declared length.
    #[error("STRING body of {len} bytes, {expected} needed")]
    Short {
        /// Bytes there.
        len: usize,
        /// Bytes needed.
        expected: usize,
    },
    /// An encoding other than US-ASCII or UTF-8, or bytes that are not valid in it.
    #[error("STRING in encoding {encoding} that is not valid US-ASCII or UTF-8")]
    Encoding {
        /// The declared MIBenum.
        encoding: u16,
    },
}

/// Encode text (US-ASCII where it is, else UTF-8); text over 65 535 bytes is cut at a
/// character boundary.
pub fn encode(text: &str) -> Vec<u8> {
    let mut end = text.len().min(usize::from(u16::MAX));
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    let t = &text[..end];
    let encoding = if t.is_ascii() { US_ASCII } else { UTF_8 };
    let mut b = Vec::with_capacity(4 + t.len());
    b.extend_from_slice(&encoding.to_be_bytes());
    b.extend_from_slice(&(t.len() as u16).to_be_bytes());
    b.extend_from_slice(t.as_bytes());
    b
}

/// Decode a STRING body.
pub fn decode(b: &[u8]) -> Result<String, StringError> {
    if b.len() < 4 {
        return Err(StringError::Short {
            len: b.len(),
            expected: 4,
        });
    }
    let encoding = u16::from_be_bytes([b[0], b[1]]);
    let n = usize::from(u16::from_be_bytes([b[2], b[3]]));
    let bytes = b.get(4..4 + n).ok_or(StringError::Short {
        len: b.len(),
        expected: 4 + n,
    })?;
    let text = std::str::from_utf8(bytes).map_err(|_| StringError::Encoding { encoding })?;
    match encoding {
        US_ASCII if text.is_ascii() => Ok(text.to_owned()),
        UTF_8 => Ok(text.to_owned()),
        _ => Err(StringError::Encoding { encoding }),
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn strings_round_trip_in_the_narrowest_encoding() {
        let b = encode("scan L3 14.9 N");
        assert_eq!(u16::from_be_bytes([b[0], b[1]]), US_ASCII);
        assert_eq!(decode(&b).unwrap(), "scan L3 14.9 N");
        let b = encode("15 N ± 1");
        assert_eq!(u16::from_be_bytes([b[0], b[1]]), UTF_8);
        assert_eq!(decode(&b).unwrap(), "15 N ± 1");
        assert!(matches!(
            decode(&b[..b.len() - 1]),
            Err(StringError::Short { .. })
        ));
        let mut latin = b.clone();
        latin[1] = 4; // ISO-8859-1: not read
        assert!(matches!(
            decode(&latin),
            Err(StringError::Encoding { encoding: 4 })
        ));
    }
}
