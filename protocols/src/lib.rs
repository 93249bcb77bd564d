//! # spinetwin-protocols
//!
//! The rig's byte-level protocols, and nothing that opens a socket or a port: RTDE
//! ([`rtde`]), the UR control program and the status it reports ([`ur`]), the FT300's
//! Modbus stream and URCap text ([`ft300`]), OpenIGTLink IMAGE ([`igtl`]) and Sonoptek
//! WebSocket frames ([`sonoptek`]).
//!
//! The hardware drivers (`spinetwin-hw`) and the twin's protocol emulators
//! (`spinetwin-emulate`) both build on these codecs, so a driver and its emulator
//! cannot disagree on a byte; every decoder is property-tested against random and
//! mutated input (`tests/decoders.rs`).

pub mod ft300;
pub mod igtl;
pub mod rtde;
pub mod sonoptek;
pub mod ur;
