//! Hardware abstraction: the small device traits every backend implements.
//!
//! `spinetwin-sim` and `spinetwin-hw` implement these; the control loop in
//! [`crate::scan_loop`] is written once against them.

mod arm;
mod clock;
mod error;
mod force;
mod frames;
mod spatial;

pub use arm::{Arm, ArmState, JointState, SpeedCommand};
pub use clock::{Clock, ManualClock};
pub use error::{DeviceError, DeviceKind};
pub use force::{ForceTorqueSensor, WrenchSample};
pub use frames::{FrameError, FrameSource, FrameTruth, ImagingSettings, UltrasoundFrame};
pub use spatial::{Twist, Wrench};
