use super::{DeviceError, Wrench};

/// One force/torque reading.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WrenchSample {
    /// When the sample was taken, on the injected clock (s).
    pub t: f64,
    /// The load the tool applies to the patient, at the TCP, in the TCP frame
    /// (pressing gives positive `force.z`). Backends transform from the sensor frame.
    pub wrench_tcp: Wrench,
}

/// A force/torque sensor (the FT300 on the real rig).
pub trait ForceTorqueSensor {
    /// Append every sample that arrived since the last call, oldest first.
    fn poll(&mut self, out: &mut Vec<WrenchSample>) -> Result<(), DeviceError>;
    /// Take the current reading as the zero (bias) of the sensor; call before contact.
    fn zero_bias(&mut self) -> Result<(), DeviceError>;
}
