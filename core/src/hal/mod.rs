//! Hardware abstraction: the small device traits every backend implements.
//!
//! `spinetwin-sim` and `spinetwin-hw` implement these; the control loop in
//! [`crate::scan_loop`] is written once against them. Beside the traits: dummy devices
//! for tests ([`DummyArm`], [`DummyForceSensor`], [`DummyFrames`]), the one check at the
//! command boundary ([`LimitedArm`], itself an [`Arm`]), the operator's stop
//! ([`StopRequest`]) and the sensor mounting ([`Mounting`]).

mod arm;
mod clock;
mod dummy;
mod error;
mod force;
mod frames;
mod limited;
mod mounting;
mod spatial;
mod stop;

pub use arm::{Arm, ArmState, JointState, SpeedCommand};
pub use clock::{Clock, MockClock, MockClockHandle};
pub use dummy::{DummyArm, DummyForceSensor, DummyFrames};
pub use error::{DeviceError, DeviceKind, error_chain};
pub use force::{ForceTorqueSensor, WrenchSample};
pub use frames::{FrameError, FrameSource, ImagingSettings, UltrasoundFrame};
pub use limited::{ArmLimits, LimitedArm, REFUSAL_STOP_DECEL, WorkspaceBox};
pub use mounting::Mounting;
pub use spatial::{Twist, Wrench};
pub use stop::{StopFlag, StopRequest};
