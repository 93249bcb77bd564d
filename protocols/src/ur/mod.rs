//! The UR controller's side of the protocols: the control program the driver sends to
//! the script interface and its register layout ([`program`]), the status the
//! controller streams ([`status`]), the packages of the interface the script is sent on
//! ([`secondary`]), the dashboard server's commands and replies ([`dashboard`]), and the
//! controller generation ([`Generation`]).

pub mod dashboard;
pub mod program;
pub mod secondary;
pub mod status;

/// Which controller generation, and so which RTDE rate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Generation {
    /// CB3: 125 Hz.
    Cb3,
    /// e-Series: 500 Hz.
    ESeries,
}

impl Generation {
    /// The RTDE output rate (Hz).
    pub fn frequency(self) -> f64 {
        match self {
            Self::Cb3 => 125.0,
            Self::ESeries => 500.0,
        }
    }

    /// The control period `speedl` is given as its step time (s): one RTDE period.
    pub fn step_time_s(self) -> f64 {
        1.0 / self.frequency()
    }

    /// From the controller's major version (5 and up: e-Series).
    pub fn from_major(major: u32) -> Self {
        if major >= 5 { Self::ESeries } else { Self::Cb3 }
    }
}
