//! Robotiq FT300: the Modbus RTU stream over its USB serial adapter (19200 8N1, slave 9)
//! and the URCap's text socket on the controller. Decoders and encoders, shared by the
//! driver and the emulator.

pub mod modbus;
pub mod stream;
pub mod urcap;
