//! # spinetwin-hw
//!
//! The hardware backend: the UR5 over RTDE, the Robotiq FT300 and live ultrasound
//! frames, each implementing the device traits of `spinetwin_core::hal`.
//!
//! The byte-level protocols, shared by the drivers and the twin's emulators and tested
//! against any input: RTDE ([`rtde`]), the FT300's Modbus stream and URCap text
//! ([`ft300`]), OpenIGTLink IMAGE ([`igtl`]). The drivers: the UR arm over RTDE with
//! its control program ([`ur`]), the FT300 ([`ft300::driver`]), frames over OpenIGTLink
//! ([`igtl::client`]) or the Sonoptek WebSocket ([`sonoptek`]). A rig file ([`rig`])
//! says where they are; [`backend`] connects them and runs the preflight checklist. Not
//! implemented: V4L2 capture (a rig file naming it is refused at connection).

pub mod backend;
pub mod clock;
pub mod frames;
pub mod ft300;
pub mod igtl;
pub mod net;
pub mod rig;
pub mod rtde;
pub mod sonoptek;
pub mod ur;
