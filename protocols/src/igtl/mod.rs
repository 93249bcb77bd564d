//! OpenIGTLink (as PLUS Server streams from clinical and research probes and frame
//! grabbers; default TCP port 18944): the message header ([`header`]) and IMAGE bodies
//! ([`image`]), shared by the frame driver and the emulator.

pub mod header;
pub mod image;

/// The default OpenIGTLink server port.
pub const PORT: u16 = 18944;
