//! # spinetwin-hw
//!
//! The hardware backend: the UR5 over RTDE, the Robotiq FT300 and live ultrasound
//! frames, each implementing the device traits of `spinetwin_core::hal`.
//!
//! Not implemented yet: this crate holds only the skeleton, so the workspace has its
//! final shape. Nothing here can move a robot. [`Rig::connect`] reports what is missing
//! instead of pretending to connect.

/// Why the hardware backend cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum HwError {
    /// The driver is not written yet.
    #[error("hardware driver for the {device} is not implemented yet")]
    NotImplemented {
        /// Which device.
        device: &'static str,
    },
}

/// The real rig: arm, force/torque sensor and probe.
#[derive(Debug)]
pub struct Rig {
    _private: (),
}

impl Rig {
    /// Connect to the rig. Always fails until the drivers land.
    pub fn connect() -> Result<Rig, HwError> {
        Err(HwError::NotImplemented {
            device: "UR5 (RTDE)",
        })
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn connecting_fails_honestly() {
        assert!(super::Rig::connect().is_err());
    }
}
