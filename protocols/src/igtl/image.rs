//! The OpenIGTLink IMAGE body: a 72-byte image header (version, components, scalar type,
//! endianness, coordinates, size, the 3x4 orientation/spacing/origin matrix, the
//! sub-volume) and the pixels. Only what a B-mode stream needs is accepted: one 8-bit
//! component, one slice, the whole image.

/// Image header length (bytes).
pub const IMAGE_HEADER_LEN: usize = 72;
/// Scalar type code for `uint8`.
pub const SCALAR_UINT8: u8 = 3;
/// Coordinate-system code: RAS (Slicer's, taken as it is).
pub const COORD_RAS: u8 = 1;
/// Coordinate-system code: LPS.
pub const COORD_LPS: u8 = 2;

/// An affine map from pixel indices to reference coordinates (mm), as three rows of
/// `[i, j, k, translation]`: `ref = M (i, j, k, 1)`, pixel centres at integer indices.
/// Columns `i`, `j` and `k` are the axes' directions times their spacing.
pub type RefFromIjkMm = [[f64; 4]; 3];

/// A decoded 2-D 8-bit image.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width (px, the `i` axis).
    pub width: u32,
    /// Height (px, the `j` axis).
    pub height: u32,
    /// Pixel spacing along i and j (mm), from the matrix's column norms.
    pub spacing_mm: [f32; 2],
    /// Coordinate-system code ([`COORD_RAS`] or [`COORD_LPS`]).
    pub coordinates: u8,
    /// Where the pixels lie: the header's matrix, its centre moved to pixel (0, 0).
    pub ref_from_ijk_mm: RefFromIjkMm,
    /// Row-major pixels.
    pub pixels: Vec<u8>,
}

/// Why an IMAGE body is not a B-mode frame.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// Shorter than its header or its pixels.
    #[error("IMAGE body of {len} bytes, {expected} needed")]
    Short {
        /// Bytes there.
        len: usize,
        /// Bytes needed.
        expected: usize,
    },
    /// Not one 8-bit component.
    #[error("IMAGE of {components} components of scalar type {scalar}: one uint8 (3) is read")]
    Format {
        /// Components per pixel.
        components: u8,
        /// Scalar type code.
        scalar: u8,
    },
    /// A volume, or a sub-volume that is not the whole image.
    #[error("IMAGE size {size:?}, sub-volume {offset:?} + {sub:?}: one whole slice is read")]
    Shape {
        /// Declared size.
        size: [u16; 3],
        /// Sub-volume offset.
        offset: [u16; 3],
        /// Sub-volume size.
        sub: [u16; 3],
    },
    /// A version-2 body whose extended header or metadata do not fit.
    #[error("OpenIGTLink v2 extended header does not fit the body: {detail}")]
    Extended {
        /// What is wrong.
        detail: &'static str,
    },
}

fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_be_bytes([b[i], b[i + 1]])
}

fn f32_at(b: &[u8], i: usize) -> f32 {
    f32::from_be_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]])
}

/// The content of a version-2 body: past the extended header, before the metadata.
pub fn v2_content(body: &[u8]) -> Result<&[u8], ImageError> {
    if body.len() < 12 {
        return Err(ImageError::Extended {
            detail: "shorter than the 12-byte extended header",
        });
    }
    let ext = usize::from(u16_at(body, 0));
    let meta_header = usize::from(u16_at(body, 2));
    let meta = u32::from_be_bytes([body[4], body[5], body[6], body[7]]) as usize;
    if ext < 12 {
        return Err(ImageError::Extended {
            detail: "extended header size under 12",
        });
    }
    let end = body
        .len()
        .checked_sub(meta_header)
        .and_then(|e| e.checked_sub(meta))
        .filter(|&e| e >= ext)
        .ok_or(ImageError::Extended {
            detail: "metadata larger than the body",
        })?;
    Ok(&body[ext..end])
}

/// Read an IMAGE body's content (the whole body in version 1, [`v2_content`] in 2).
pub fn decode(b: &[u8]) -> Result<Image, ImageError> {
    if b.len() < IMAGE_HEADER_LEN {
        return Err(ImageError::Short {
            len: b.len(),
            expected: IMAGE_HEADER_LEN,
        });
    }
    let (components, scalar) = (b[2], b[3]);
    if components != 1 || scalar != SCALAR_UINT8 {
        return Err(ImageError::Format { components, scalar });
    }
    let size = [u16_at(b, 6), u16_at(b, 8), u16_at(b, 10)];
    let offset = [u16_at(b, 60), u16_at(b, 62), u16_at(b, 64)];
    let sub = [u16_at(b, 66), u16_at(b, 68), u16_at(b, 70)];
    if size[2] != 1 || size[0] == 0 || size[1] == 0 || offset != [0; 3] || sub != size {
        return Err(ImageError::Shape { size, offset, sub });
    }
    let n = usize::from(size[0]) * usize::from(size[1]);
    let expected = IMAGE_HEADER_LEN + n;
    if b.len() != expected {
        return Err(ImageError::Short {
            len: b.len(),
            expected,
        });
    }
    let norm = |i: usize| {
        let v = [
            f32_at(b, 12 + 4 * i),
            f32_at(b, 16 + 4 * i),
            f32_at(b, 20 + 4 * i),
        ];
        (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
    };
    // The header gives the axes and the position of the image's centre, at pixel index
    // ((size - 1) / 2) along each axis.
    let mut m = [[0.0f64; 4]; 3];
    for (c, col) in [0usize, 3, 6, 9].into_iter().enumerate() {
        for (r, row) in m.iter_mut().enumerate() {
            row[c] = f64::from(f32_at(b, 12 + 4 * (col + r)));
        }
    }
    let half = [size[0], size[1], size[2]].map(|s| (f64::from(s) - 1.0) / 2.0);
    for row in m.iter_mut() {
        row[3] -= row[0] * half[0] + row[1] * half[1] + row[2] * half[2];
    }
    Ok(Image {
        width: u32::from(size[0]),
        height: u32::from(size[1]),
        spacing_mm: [norm(0), norm(3)],
        coordinates: b[5],
        ref_from_ijk_mm: m,
        pixels: b[IMAGE_HEADER_LEN..].to_vec(),
    })
}

/// Encode an 8-bit image as an IMAGE body (version 1 content; for the emulator): i
/// along x, j along y, identity orientation scaled by the spacing, origin at zero.
pub fn encode(width: u16, height: u16, spacing_mm: [f32; 2], pixels: &[u8]) -> Vec<u8> {
    let m = [
        [f64::from(spacing_mm[0]), 0.0, 0.0, 0.0],
        [0.0, f64::from(spacing_mm[1]), 0.0, 0.0],
        [0.0, 0.0, 1.0, 0.0],
    ];
    encode_placed(width, height, &m, COORD_LPS, pixels)
}

/// Encode an 8-bit image placed in a reference frame (version 1 content): the header's
/// matrix holds the axes of `ref_from_ijk_mm` and the position of the image's centre,
/// as the OpenIGTLink IMAGE message defines it.
pub fn encode_placed(
    width: u16,
    height: u16,
    ref_from_ijk_mm: &RefFromIjkMm,
    coordinates: u8,
    pixels: &[u8],
) -> Vec<u8> {
    let mut b = Vec::with_capacity(IMAGE_HEADER_LEN + pixels.len());
    b.extend_from_slice(&1u16.to_be_bytes());
    b.extend_from_slice(&[1, SCALAR_UINT8, 1, coordinates]); // 1 component, uint8, big endian
    for s in [width, height, 1] {
        b.extend_from_slice(&s.to_be_bytes());
    }
    let m = ref_from_ijk_mm;
    let half = [
        (f64::from(width) - 1.0) / 2.0,
        (f64::from(height) - 1.0) / 2.0,
        0.0,
    ];
    for c in 0..3 {
        for row in m {
            b.extend_from_slice(&(row[c] as f32).to_be_bytes());
        }
    }
    for row in m {
        let centre = row[0] * half[0] + row[1] * half[1] + row[2] * half[2] + row[3];
        b.extend_from_slice(&(centre as f32).to_be_bytes());
    }
    for v in [0u16, 0, 0, width, height, 1] {
        b.extend_from_slice(&v.to_be_bytes());
    }
    b.extend_from_slice(pixels);
    b
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn an_image_round_trips_and_bad_shapes_are_named() {
        let px: Vec<u8> = (0..640 * 480).map(|i| (i % 256) as u8).collect();
        let b = encode(640, 480, [0.125, 0.125], &px);
        assert_eq!(b.len(), IMAGE_HEADER_LEN + px.len());
        let img = decode(&b).unwrap();
        assert_eq!((img.width, img.height), (640, 480));
        assert_eq!(img.spacing_mm, [0.125, 0.125]);
        assert_eq!(img.pixels, px);
        assert_eq!(img.coordinates, COORD_LPS);
        assert_eq!(img.ref_from_ijk_mm[0], [0.125, 0.0, 0.0, 0.0]);
        assert!(matches!(
            decode(&b[..b.len() - 1]),
            Err(ImageError::Short { .. })
        ));
        let mut rgb = b.clone();
        rgb[2] = 3;
        assert!(matches!(decode(&rgb), Err(ImageError::Format { .. })));
        let mut vol = b.clone();
        vol[10..12].copy_from_slice(&2u16.to_be_bytes());
        assert!(matches!(decode(&vol), Err(ImageError::Shape { .. })));
    }

    #[test]
    fn a_placed_image_keeps_its_pose_and_the_header_holds_its_centre() {
        // Tilted axes (spacing 0.2 and 0.1 mm), pixel (0, 0) at (10, 20, 30) mm.
        let m = [
            [0.0, 0.0, -1.0, 10.0],
            [0.2, 0.0, 0.0, 20.0],
            [0.0, 0.1, 0.0, 30.0],
        ];
        let b = encode_placed(5, 3, &m, COORD_RAS, &[7; 15]);
        // The header's position is the centre: pixel (2, 1).
        let centre: Vec<f32> = (0..3)
            .map(|r| f32::from_be_bytes(b[48 + 4 * r..52 + 4 * r].try_into().unwrap()))
            .collect();
        assert_eq!(centre, vec![10.0, 20.4, 30.1]);
        let img = decode(&b).unwrap();
        assert_eq!(img.coordinates, COORD_RAS);
        assert_eq!(img.spacing_mm, [0.2, 0.1]);
        for (got, want) in img.ref_from_ijk_mm.iter().zip(&m) {
            for (g, w) in got.iter().zip(want) {
                assert!((g - w).abs() < 1e-5, "{got:?} vs {want:?}");
            }
        }
    }

    #[test]
    fn a_v2_body_gives_its_content_without_the_metadata() {
        let content = encode(2, 2, [1.0, 1.0], &[1, 2, 3, 4]);
        let mut body = Vec::new();
        body.extend_from_slice(&12u16.to_be_bytes());
        body.extend_from_slice(&4u16.to_be_bytes());
        body.extend_from_slice(&3u32.to_be_bytes());
        body.extend_from_slice(&7u32.to_be_bytes());
        body.extend_from_slice(&content);
        body.extend_from_slice(&[0, 0, 0, 0, 9, 9, 9]);
        assert_eq!(v2_content(&body).unwrap(), &content[..]);
        assert!(v2_content(&body[..10]).is_err());
        let mut lying = body.clone();
        lying[4..8].copy_from_slice(&u32::MAX.to_be_bytes());
        assert!(v2_content(&lying).is_err());
    }
}
