//! Universal Robots' Real-Time Data Exchange (RTDE), protocol version 2, TCP port 30004:
//! framing ([`wire`]), messages ([`message`]) and recipes ([`recipe`]). Used by the
//! driver and by the controller emulator alike.

pub mod message;
pub mod recipe;
pub mod wire;

/// The RTDE port on a UR controller.
pub const PORT: u16 = 30004;

/// The protocol version spoken here.
pub const PROTOCOL_VERSION: u16 = 2;
