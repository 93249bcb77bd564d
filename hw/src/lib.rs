//! # spinetwin-hw
//!
//! The hardware backend: the UR5 over RTDE, the Robotiq FT300 and live ultrasound
//! frames, each implementing the device traits of `spinetwin_core::hal`.
//!
//! The bytes on the wire are `spinetwin-protocols`' codecs, which the twin's emulators
//! share. Here are the drivers: the UR arm over RTDE with its control program ([`ur`]),
//! the FT300 over its serial stream or the URCap socket ([`ft300`]), frames over
//! OpenIGTLink or the Sonoptek WebSocket ([`frames`]). A rig file ([`rig`]) says where
//! they are; [`preflight`] connects them and runs the preflight checklist. Not
//! implemented: V4L2 capture (a rig file naming it is refused at connection).

pub mod clock;
pub mod frames;
pub mod ft300;
pub mod mounting_check;
pub mod net;
pub mod preflight;
pub mod rig;
pub mod ur;
