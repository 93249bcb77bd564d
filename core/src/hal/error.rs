use std::fmt;

/// Which device an error or a fault came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DeviceKind {
    /// The robot arm.
    Arm,
    /// The force/torque sensor.
    ForceSensor,
    /// The ultrasound frame source.
    Ultrasound,
    /// The clock.
    Clock,
}

impl fmt::Display for DeviceKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Arm => "arm",
            Self::ForceSensor => "force/torque sensor",
            Self::Ultrasound => "ultrasound",
            Self::Clock => "clock",
        })
    }
}

/// A failure reported by a device backend.
#[derive(Debug, thiserror::Error)]
pub enum DeviceError {
    /// The link to the device is gone.
    #[error("{device} disconnected: {detail}")]
    Disconnected {
        /// The device.
        device: DeviceKind,
        /// What the backend knows.
        detail: String,
    },
    /// The device answered with something the protocol does not allow.
    #[error("{device} protocol error: {detail}")]
    Protocol {
        /// The device.
        device: DeviceKind,
        /// What was wrong.
        detail: String,
    },
    /// The device reports a fault state (protective stop, e-stop, sensor fault ...).
    #[error("{device} fault: {detail}")]
    Fault {
        /// The device.
        device: DeviceKind,
        /// The reported fault.
        detail: String,
    },
    /// The command was refused (out of range, not finite, device not ready).
    #[error("{device} rejected command: {detail}")]
    Rejected {
        /// The device.
        device: DeviceKind,
        /// Why.
        detail: String,
    },
}

impl DeviceError {
    /// The device the error came from.
    pub fn device(&self) -> DeviceKind {
        match self {
            Self::Disconnected { device, .. }
            | Self::Protocol { device, .. }
            | Self::Fault { device, .. }
            | Self::Rejected { device, .. } => *device,
        }
    }
}
