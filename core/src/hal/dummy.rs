//! Dummy devices beside the traits, for tests and examples: they hold what they are
//! given and record what they are told, with no physics.

use super::{
    Arm, ArmState, DeviceError, ForceTorqueSensor, FrameSource, JointState, SpeedCommand, Twist,
    UltrasoundFrame, WrenchSample,
};
use nalgebra::Isometry3;

/// An arm that stays where it is and records every command and stop.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DummyArm {
    /// The state `state()` reports (time 0, at the base origin, at rest by default).
    pub pose: Isometry3<f64>,
    /// Speed commands received, in order.
    pub commands: Vec<SpeedCommand>,
    /// Stop decelerations received, in order (m/s^2).
    pub stops: Vec<f64>,
}

impl Arm for DummyArm {
    fn state(&mut self) -> Result<ArmState, DeviceError> {
        Ok(ArmState {
            t: 0.0,
            base_from_tcp: self.pose,
            tcp_twist_base: Twist::zero(),
            joints: JointState::default(),
        })
    }
    fn speed_tcp(&mut self, command: &SpeedCommand) -> Result<(), DeviceError> {
        self.commands.push(*command);
        Ok(())
    }
    fn stop(&mut self, decel: f64) -> Result<(), DeviceError> {
        self.stops.push(decel);
        Ok(())
    }
}

/// A force/torque sensor that hands out the samples queued in it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DummyForceSensor {
    /// Samples the next `poll` returns.
    pub queued: Vec<WrenchSample>,
    /// How often the bias was zeroed.
    pub zeroed: usize,
}

impl ForceTorqueSensor for DummyForceSensor {
    fn poll(&mut self, out: &mut Vec<WrenchSample>) -> Result<(), DeviceError> {
        out.append(&mut self.queued);
        Ok(())
    }
    fn zero_bias(&mut self) -> Result<(), DeviceError> {
        self.zeroed += 1;
        Ok(())
    }
}

/// A frame source that hands out the frames queued in it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DummyFrames {
    /// Frames the next `poll` returns.
    pub queued: Vec<UltrasoundFrame>,
}

impl FrameSource for DummyFrames {
    fn poll(&mut self, out: &mut Vec<UltrasoundFrame>) -> Result<(), DeviceError> {
        out.append(&mut self.queued);
        Ok(())
    }
}
