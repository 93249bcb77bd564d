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
    /// The recorder of the device stream (a rig that requires its recording).
    Recorder,
}

impl fmt::Display for DeviceKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Arm => "arm",
            Self::ForceSensor => "force/torque sensor",
            Self::Ultrasound => "ultrasound",
            Self::Clock => "clock",
            Self::Recorder => "recorder",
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
    /// An I/O call on the link to the device failed (the link is gone or going).
    #[error("{device} disconnected: {what}")]
    Link {
        /// The device.
        device: DeviceKind,
        /// What was being done.
        what: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The device answered with something the protocol does not allow.
    #[error("{device} protocol error: {detail}")]
    Protocol {
        /// The device.
        device: DeviceKind,
        /// What was wrong.
        detail: String,
    },
    /// Bytes to or from the device could not be encoded or decoded.
    #[error("{device} protocol error: {what}")]
    Codec {
        /// The device.
        device: DeviceKind,
        /// What was being encoded or decoded.
        what: String,
        /// The codec's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The link failed on the device's reader thread; every later call reports the same
    /// failure (hence shared).
    #[error("{device} link lost")]
    Lost {
        /// The device.
        device: DeviceKind,
        /// Why, as the reader thread saw it.
        #[source]
        source: std::sync::Arc<dyn std::error::Error + Send + Sync>,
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
            | Self::Link { device, .. }
            | Self::Protocol { device, .. }
            | Self::Codec { device, .. }
            | Self::Lost { device, .. }
            | Self::Fault { device, .. }
            | Self::Rejected { device, .. } => *device,
        }
    }
}

/// An error and its sources as one line ("a: b: c"), for a report or a log that keeps
/// strings (an abort reason): nothing of the chain is lost.
pub fn error_chain(e: &(dyn std::error::Error + 'static)) -> String {
    let mut s = e.to_string();
    let mut next = e.source();
    while let Some(cause) = next {
        s.push_str(": ");
        s.push_str(&cause.to_string());
        next = cause.source();
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_link_error_keeps_its_source_and_the_chain_names_both() {
        let e = DeviceError::Link {
            device: DeviceKind::Arm,
            what: "RTDE write".into(),
            source: std::io::Error::new(std::io::ErrorKind::BrokenPipe, "broken pipe"),
        };
        assert_eq!(e.to_string(), "arm disconnected: RTDE write");
        assert!(std::error::Error::source(&e).is_some());
        assert_eq!(error_chain(&e), "arm disconnected: RTDE write: broken pipe");
        assert_eq!(e.device(), DeviceKind::Arm);
    }
}
