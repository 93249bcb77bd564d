//! Frames as the published system reads its Sonoptek probe: the scanning software on
//! the same computer serves a WebSocket (ws://localhost:4100). The client sends one
//! JSON configuration command; after a couple of text replies, each binary message is
//! one frame: a 129-byte header, then 640x480 8-bit pixels, row-major. The header's
//! layout is not published; it is kept (the newest one is in the reader's stats) and
//! not interpreted.

/// The scanning software's port.
pub const PORT: u16 = 4100;
/// Header bytes before the pixels.
pub const HEADER_LEN: usize = 129;

/// The configuration command: `us_module` 1 UVF, 2 PALM, 3 Terason; posture module 1
/// (UVF) with the published system's settings file.
pub fn config_command(us_module: u8) -> String {
    serde_json::json!({
        "Command": "Us_Config",
        "US_module": us_module,
        "Posture_module": 1,
        "US_module_config": "",
        "Posture_module_config": ".\\test.uvf",
    })
    .to_string()
}

/// Why a binary message is not a frame.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum SonoptekError {
    /// Not header + width x height bytes.
    #[error("Sonoptek message of {len} bytes, a {width}x{height} frame is {expected}")]
    Length {
        /// Bytes received.
        len: usize,
        /// Bytes of a frame.
        expected: usize,
        /// Frame width.
        width: u32,
        /// Frame height.
        height: u32,
    },
}

/// Split a binary message into header and pixels.
pub fn decode_frame(
    msg: &[u8],
    (width, height): (u32, u32),
) -> Result<(&[u8], &[u8]), SonoptekError> {
    let expected = HEADER_LEN + width as usize * height as usize;
    if msg.len() != expected {
        return Err(SonoptekError::Length {
            len: msg.len(),
            expected,
            width,
            height,
        });
    }
    Ok(msg.split_at(HEADER_LEN))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn the_command_is_the_published_one_and_frames_have_one_size() {
        let c: serde_json::Value = serde_json::from_str(&config_command(2)).unwrap();
        assert_eq!(c["Command"], "Us_Config");
        assert_eq!(c["US_module"], 2);
        assert_eq!(c["Posture_module_config"], ".\\test.uvf");
        let msg = vec![7u8; 307_329];
        let (h, p) = decode_frame(&msg, (640, 480)).unwrap();
        assert_eq!((h.len(), p.len()), (129, 307_200));
        assert!(decode_frame(&msg[1..], (640, 480)).is_err());
        assert!(decode_frame(&msg, (320, 240)).is_err());
    }
}
