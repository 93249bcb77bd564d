//! OpenIGTLink (as PLUS Server streams from clinical and research probes and frame
//! grabbers; default TCP port 18944): the message header ([`header`]), IMAGE bodies
//! ([`image`]), shared by the frame driver and the emulator, and the TRANSFORM
//! ([`transform`]) and STRING ([`string`]) bodies that `spinetwin scan --igtl-serve`
//! sends to 3D Slicer.

pub mod header;
pub mod image;
pub mod string;
pub mod transform;

/// The default OpenIGTLink server port.
pub const PORT: u16 = 18944;
