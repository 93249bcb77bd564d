use super::DeviceError;
use std::sync::Arc;

/// Imaging settings that came with a frame.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ImagingSettings {
    /// Imaging depth (mm) spanned by the image rows.
    pub depth_mm: f64,
    /// Overall gain (dB).
    pub gain_db: f64,
    /// Centre frequency (MHz).
    pub frequency_mhz: f64,
}

impl Default for ImagingSettings {
    fn default() -> Self {
        Self {
            depth_mm: 60.0,
            gain_db: 0.0,
            frequency_mhz: 7.5,
        }
    }
}

/// A B-mode frame: 8-bit grey, row-major, `width` x `height`.
#[derive(Clone, Debug, PartialEq)]
pub struct UltrasoundFrame {
    /// Acquisition time on the injected clock (s): the sender's stamp where it sets a
    /// plausible one, else the arrival time less the rig's configured latency.
    pub t: f64,
    /// Arrival time on the injected clock (s), where the backend knows it apart from
    /// `t` (a live source); kept so both are recorded.
    pub arrived_t: Option<f64>,
    width: u32,
    height: u32,
    pixels: Arc<Vec<u8>>,
    /// Settings the frame was acquired with.
    pub settings: ImagingSettings,
}

/// A frame whose buffer does not match its size.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameError {
    /// The pixel buffer length is not width x height.
    #[error("frame buffer has {len} bytes, expected {width} x {height} = {expected}")]
    SizeMismatch {
        /// Declared width.
        width: u32,
        /// Declared height.
        height: u32,
        /// Bytes expected.
        expected: usize,
        /// Bytes given.
        len: usize,
    },
    /// A zero dimension.
    #[error("frame has an empty dimension ({width} x {height})")]
    Empty {
        /// Declared width.
        width: u32,
        /// Declared height.
        height: u32,
    },
}

impl UltrasoundFrame {
    /// A frame, checked: the buffer must hold exactly `width * height` bytes.
    pub fn new(
        t: f64,
        width: u32,
        height: u32,
        pixels: Vec<u8>,
        settings: ImagingSettings,
    ) -> Result<Self, FrameError> {
        if width == 0 || height == 0 {
            return Err(FrameError::Empty { width, height });
        }
        let expected = width as usize * height as usize;
        if pixels.len() != expected {
            return Err(FrameError::SizeMismatch {
                width,
                height,
                expected,
                len: pixels.len(),
            });
        }
        Ok(Self {
            t,
            arrived_t: None,
            width,
            height,
            pixels: Arc::new(pixels),
            settings,
        })
    }

    /// The same frame, with its arrival time.
    pub fn with_arrival(mut self, arrived_t: f64) -> Self {
        self.arrived_t = Some(arrived_t);
        self
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Row-major 8-bit pixels.
    pub fn pixels(&self) -> &[u8] {
        &self.pixels
    }

    /// The pixel buffer, shared (no copy): for observers that keep a frame past the call
    /// that showed it to them.
    pub fn shared_pixels(&self) -> Arc<Vec<u8>> {
        Arc::clone(&self.pixels)
    }

    /// Pixel at column `u`, row `v`, if inside.
    pub fn get(&self, u: u32, v: u32) -> Option<u8> {
        (u < self.width && v < self.height)
            .then(|| self.pixels[v as usize * self.width as usize + u as usize])
    }
}

/// A source of B-mode frames.
pub trait FrameSource {
    /// Append every frame that arrived since the last call, oldest first.
    fn poll(&mut self, out: &mut Vec<UltrasoundFrame>) -> Result<(), DeviceError>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rejects_wrong_sizes() {
        let s = ImagingSettings::default();
        assert!(UltrasoundFrame::new(0.0, 640, 480, vec![0; 640 * 480], s).is_ok());
        assert_eq!(
            UltrasoundFrame::new(0.0, 640, 480, vec![0; 640 * 479], s),
            Err(FrameError::SizeMismatch {
                width: 640,
                height: 480,
                expected: 307_200,
                len: 306_560
            })
        );
        assert!(matches!(
            UltrasoundFrame::new(0.0, 0, 480, vec![], s),
            Err(FrameError::Empty { .. })
        ));
        let f = UltrasoundFrame::new(0.0, 2, 2, vec![1, 2, 3, 4], s).unwrap();
        assert_eq!(f.get(1, 1), Some(4));
        assert_eq!(f.get(2, 0), None);
    }
}
