//! The FT300 URCap's data socket on the controller (TCP port 63351): text tuples
//! `( fx , fy , fz , mx , my , mz )` in N and N m, one after another.

/// The URCap's port.
pub const PORT: u16 = 63351;

/// The longest text held while waiting for a closing parenthesis (bytes).
const MAX_PENDING: usize = 4096;

/// Why a tuple was thrown away.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum TupleError {
    /// Not six comma-separated numbers.
    #[error("FT300 URCap tuple `{text}` is not six numbers")]
    Malformed {
        /// The tuple's text (cut to 80 characters).
        text: String,
    },
    /// A value that is not finite.
    #[error("FT300 URCap tuple `{text}` holds a value that is not finite")]
    NotFinite {
        /// The tuple's text.
        text: String,
    },
    /// Bytes without a tuple for too long.
    #[error("{bytes} bytes from the FT300 URCap without a tuple")]
    Garbage {
        /// Bytes thrown away.
        bytes: usize,
    },
}

/// Cuts the URCap's text stream into wrenches.
#[derive(Debug, Default)]
pub struct TupleDecoder {
    buf: Vec<u8>,
}

/// One tuple's text parsed.
pub fn parse_tuple(text: &str) -> Result<[f64; 6], TupleError> {
    let cut = || text.chars().take(80).collect::<String>();
    let inner = text
        .trim()
        .strip_prefix('(')
        .and_then(|t| t.strip_suffix(')'))
        .ok_or_else(|| TupleError::Malformed { text: cut() })?;
    let vals: Vec<f64> = inner
        .split(',')
        .map(|v| v.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| TupleError::Malformed { text: cut() })?;
    let vals: [f64; 6] = vals
        .try_into()
        .map_err(|_| TupleError::Malformed { text: cut() })?;
    if vals.iter().any(|v| !v.is_finite()) {
        return Err(TupleError::NotFinite { text: cut() });
    }
    Ok(vals)
}

/// The text form of a wrench (for the emulator).
pub fn format_tuple(w: &[f64; 6]) -> String {
    format!(
        "( {:.2} , {:.2} , {:.2} , {:.3} , {:.3} , {:.3} )",
        w[0], w[1], w[2], w[3], w[4], w[5]
    )
}

impl TupleDecoder {
    /// A decoder with nothing buffered.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feed received bytes; each complete tuple gives a wrench or the reason it was
    /// thrown away, in order.
    pub fn push(&mut self, bytes: &[u8], out: &mut Vec<Result<[f64; 6], TupleError>>) {
        self.buf.extend_from_slice(bytes);
        while let Some(close) = self.buf.iter().position(|&b| b == b')') {
            let chunk: Vec<u8> = self.buf.drain(..=close).collect();
            // The tuple starts at the last '(' before its ')'.
            let start = chunk.iter().rposition(|&b| b == b'(').unwrap_or(0);
            let text = String::from_utf8_lossy(&chunk[start..]);
            out.push(parse_tuple(&text));
        }
        if self.buf.len() > MAX_PENDING {
            out.push(Err(TupleError::Garbage {
                bytes: self.buf.len(),
            }));
            self.buf.clear();
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn tuples_parse_across_splits_and_bad_ones_are_named() {
        let w = [1.25, -0.5, 14.75, 0.125, -0.75, 0.0];
        let mut text = format_tuple(&w);
        text.push_str("( 1 , 2 , x , 4 , 5 , 6 )");
        text.push_str(&format_tuple(&w));
        text.push_str("( 1 , 2 , 3 )( nan , 0 , 0 , 0 , 0 , 0 )");
        let b = text.as_bytes();
        for split in 0..b.len() {
            let mut d = TupleDecoder::new();
            let mut out = Vec::new();
            d.push(&b[..split], &mut out);
            d.push(&b[split..], &mut out);
            assert_eq!(out.len(), 5, "split {split}");
            assert_eq!(out[0], Ok(w));
            assert!(matches!(out[1], Err(TupleError::Malformed { .. })));
            assert_eq!(out[2], Ok(w));
            assert!(matches!(out[3], Err(TupleError::Malformed { .. })));
            assert!(matches!(out[4], Err(TupleError::NotFinite { .. })));
        }
    }

    #[test]
    fn a_stream_without_tuples_is_reported_not_hoarded() {
        let mut d = TupleDecoder::new();
        let mut out = Vec::new();
        d.push(&[b'x'; MAX_PENDING + 1], &mut out);
        assert!(matches!(out[0], Err(TupleError::Garbage { .. })));
    }
}
