//! # spinetwin-hw
//!
//! The hardware backend: the UR5 over RTDE, the Robotiq FT300 and live ultrasound
//! frames, each implementing the device traits of `spinetwin_core::hal`.
//!
//! What is here: the byte-level protocols, shared by the drivers and the emulators and
//! tested against any input — RTDE ([`rtde`]), the FT300's Modbus stream and URCap text
//! ([`ft300`]), OpenIGTLink IMAGE ([`igtl`]). The device drivers are not written yet:
//! nothing here can move a robot, and [`Rig::connect`] reports what is missing instead
//! of pretending to connect.

pub mod clock;
pub mod frames;
pub mod ft300;
pub mod igtl;
pub mod rtde;
pub mod ur;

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
