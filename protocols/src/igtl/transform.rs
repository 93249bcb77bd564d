//! The OpenIGTLink TRANSFORM body: a rigid transform as twelve big-endian `float32`,
//! the rotation's columns then the translation (mm), 48 bytes.

/// TRANSFORM body length (bytes).
pub const TRANSFORM_LEN: usize = 48;

/// A transform as three rows of `[r1, r2, r3, translation_mm]` (the top of a 4x4
/// homogeneous matrix, translation in mm).
pub type Matrix3x4Mm = [[f64; 4]; 3];

/// Why a TRANSFORM body cannot be read.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("TRANSFORM body of {len} bytes, {TRANSFORM_LEN} expected")]
pub struct TransformError {
    /// Bytes there.
    pub len: usize,
}

/// Encode a TRANSFORM body.
pub fn encode(m: &Matrix3x4Mm) -> Vec<u8> {
    let mut b = Vec::with_capacity(TRANSFORM_LEN);
    for c in 0..4 {
        for row in m {
            b.extend_from_slice(&(row[c] as f32).to_be_bytes());
        }
    }
    b
}

/// Decode a TRANSFORM body.
pub fn decode(b: &[u8]) -> Result<Matrix3x4Mm, TransformError> {
    if b.len() != TRANSFORM_LEN {
        return Err(TransformError { len: b.len() });
    }
    let mut m = [[0.0; 4]; 3];
    for (k, chunk) in b.chunks_exact(4).enumerate() {
        let v = f32::from_be_bytes([chunk[0], chunk[1], chunk[2], chunk[3]]);
        m[k % 3][k / 3] = f64::from(v);
    }
    Ok(m)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn a_transform_round_trips_column_by_column() {
        let m = [
            [0.0, -1.0, 0.0, 100.5],
            [1.0, 0.0, 0.0, -20.25],
            [0.0, 0.0, 1.0, 300.0],
        ];
        let b = encode(&m);
        assert_eq!(b.len(), TRANSFORM_LEN);
        // R21 (the second float) is the first column's y: 1.
        assert_eq!(f32::from_be_bytes(b[4..8].try_into().unwrap()), 1.0);
        assert_eq!(decode(&b).unwrap(), m);
        assert_eq!(decode(&b[..47]), Err(TransformError { len: 47 }));
    }
}
