use crate::anatomy::SpineRegion;
use serde::{Deserialize, Serialize};

/// Force PID along the probe axis (the paper's eq. 3, derivative on measurement).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ForceGains {
    /// Proportional gain ((m/s)/N).
    pub kp: f64,
    /// Integral gain ((m/s)/(N s)).
    pub ki: f64,
    /// Derivative gain ((m/s)/(N/s)), on the measured force only.
    pub kd: f64,
    /// Output clip v_lim (mm/s).
    pub v_lim_mm_s: f64,
    /// Moving average over this many force samples (1 = none).
    pub moving_average: usize,
    /// Soft limit F_max (N): above it the loop only retreats. It must stay below the
    /// scenario's `limits.f_crit_n`, which aborts the scan (a limit, not a gain).
    pub f_max_n: f64,
}

impl Default for ForceGains {
    fn default() -> Self {
        Self {
            kp: 3e-4,
            ki: 3e-5,
            kd: 3e-5,
            v_lim_mm_s: 2.0,
            moving_average: 15,
            f_max_n: 30.0,
        }
    }
}

/// Lateral image servo (the paper's eq. 2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LateralGains {
    /// Gain K_im (1/s) while the offset is under `switch_px`.
    pub gain_near: f64,
    /// Gain K_im (1/s) beyond `switch_px`.
    pub gain_far: f64,
    /// Offset (px) at which the gains switch.
    pub switch_px: f64,
    /// Exponential smoothing alpha (1 = none).
    pub alpha: f64,
    /// Output clip (mm/s).
    pub v_max_mm_s: f64,
}

impl Default for LateralGains {
    fn default() -> Self {
        Self {
            gain_near: 0.2,
            gain_far: 0.5,
            switch_px: 100.0,
            alpha: 0.5,
            v_max_mm_s: 10.0,
        }
    }
}

/// A moment-driven rotation `r = -K m` about one TCP axis.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MomentGains {
    /// Whether the law is active.
    pub enabled: bool,
    /// Gain K ((rad/s)/(N m)); for pitch the region schedule supplies it instead.
    pub gain: f64,
    /// The moment is clipped to +/- this before the law (N m); the authors clip to 0.8.
    pub moment_clip_nm: f64,
    /// Output clip (deg/s).
    pub max_deg_s: f64,
    /// The moment is taken about the point this far in front of the probe face along the
    /// probe axis, inside the tissue (mm). There the edge-pressure moment and the lever of
    /// the tangential force agree, and `r = -K m` turns the probe toward the skin normal.
    /// The default mirrors the published system, which read its moments at the FT300,
    /// 296 mm behind the face, where the tangential force's lever dominates.
    pub moment_arm_mm: f64,
}

impl Default for MomentGains {
    fn default() -> Self {
        Self {
            enabled: true,
            gain: 0.07,
            moment_clip_nm: 0.8,
            max_deg_s: 5.0,
            moment_arm_mm: 296.25,
        }
    }
}

/// Rotation about the probe axis aligning the image plane across the spinous-process
/// path (not in the paper; off by default).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct YawGains {
    /// Whether the law is active.
    pub enabled: bool,
    /// Gain ((rad/s)/rad of heading error).
    pub gain: f64,
    /// Output clip (deg/s).
    pub max_deg_s: f64,
    /// Climb distance over which the path heading is fitted (mm).
    pub window_mm: f64,
}

impl Default for YawGains {
    fn default() -> Self {
        Self {
            enabled: false,
            gain: 0.3,
            max_deg_s: 3.0,
            window_mm: 30.0,
        }
    }
}

/// The paper's 1-D Kalman filter on the lateral spinous-process position.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KalmanGains {
    /// Process noise Q (px^2 per frame).
    pub q: f64,
    /// Measurement noise R (px^2).
    pub r: f64,
    /// Detections at or below this confidence are not used.
    pub threshold: f64,
    /// Shift the prediction by the probe's own lateral motion between frames
    /// (not in the paper; off by default).
    pub motion_compensation: bool,
    /// Reject detections further than this many standard deviations of the innovation
    /// from the prediction (outlier gating; not in the paper; 0 = off, the default).
    pub gate_sigma: f64,
}

impl Default for KalmanGains {
    fn default() -> Self {
        Self {
            q: 0.5,
            r: 500.0,
            threshold: 0.5,
            motion_compensation: false,
            gate_sigma: 0.0,
        }
    }
}

/// Force setpoint and pitch gain for one region.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegionSetting {
    /// Force setpoint (N).
    pub force_n: f64,
    /// Pitch gain K_pitch ((rad/s)/(N m)).
    pub pitch_gain: f64,
}

impl Default for RegionSetting {
    fn default() -> Self {
        Self {
            force_n: 15.0,
            pitch_gain: 0.07,
        }
    }
}

/// Region schedule: settings per region, switched with hysteresis and ramped.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RegionGains {
    /// Sacrum settings.
    pub sacrum: RegionSetting,
    /// Lumbar settings.
    pub lumbar: RegionSetting,
    /// Thoracic settings.
    pub thoracic: RegionSetting,
    /// A region must have at least this class probability ...
    pub min_probability: f64,
    /// ... on this many consecutive frames before the schedule switches to it.
    pub min_frames: u32,
    /// Force setpoint ramp rate (N/s).
    pub force_ramp_n_per_s: f64,
    /// Pitch gain ramp rate (per s).
    pub pitch_gain_ramp_per_s: f64,
}

impl Default for RegionGains {
    fn default() -> Self {
        Self {
            sacrum: RegionSetting::default(),
            lumbar: RegionSetting::default(),
            thoracic: RegionSetting::default(),
            min_probability: 0.6,
            min_frames: 5,
            force_ramp_n_per_s: 2.0,
            pitch_gain_ramp_per_s: 0.05,
        }
    }
}

impl RegionGains {
    /// The settings for `region`.
    pub fn setting(&self, region: SpineRegion) -> RegionSetting {
        match region {
            SpineRegion::Sacrum => self.sacrum,
            SpineRegion::Lumbar => self.lumbar,
            SpineRegion::Thoracic => self.thoracic,
        }
    }
}

/// All controller gains.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Gains {
    /// Force PID.
    pub force: ForceGains,
    /// Lateral servo.
    pub lateral: LateralGains,
    /// Pitch (r_x from m_x); its gain comes from `region`.
    pub pitch: MomentGains,
    /// Roll about the along-spine axis (r_y from m_y), balancing the probe edges.
    pub roll: MomentGains,
    /// Probe-axis rotation following the path.
    pub yaw: YawGains,
    /// Kalman filter.
    pub kalman: KalmanGains,
    /// Region schedule.
    pub region: RegionGains,
}
