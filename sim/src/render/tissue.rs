//! Acoustic properties of the tissues (literature values; see the project's facts).

/// A tissue the beam passes through.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tissue {
    /// Coupling gel between the face and the skin.
    Gel,
    /// Skin.
    Skin,
    /// Subcutaneous fat.
    Fat,
    /// Muscle.
    Muscle,
    /// Cortical bone.
    Bone,
}

impl Tissue {
    /// Acoustic impedance (MRayl).
    pub fn impedance(self) -> f64 {
        match self {
            Self::Gel => 1.49,
            Self::Skin => 1.99,
            Self::Fat => 1.38,
            Self::Muscle => 1.70,
            Self::Bone => 7.8,
        }
    }

    /// Speed of sound (m/s).
    pub fn speed_of_sound(self) -> f64 {
        match self {
            Self::Gel => 1480.0,
            Self::Skin => 1730.0,
            Self::Fat => 1450.0,
            Self::Muscle => 1580.0,
            Self::Bone => 3500.0,
        }
    }

    /// Attenuation (dB/cm/MHz).
    pub fn attenuation_db_cm_mhz(self) -> f64 {
        match self {
            Self::Gel => 0.002,
            Self::Skin => 0.6,
            Self::Fat => 0.63,
            Self::Muscle => 0.9,
            Self::Bone => 10.0,
        }
    }

    /// Relative backscatter (speckle) amplitude.
    pub fn backscatter(self) -> f64 {
        match self {
            Self::Gel => 0.0,
            Self::Skin => 0.55,
            Self::Fat => 0.18,
            Self::Muscle => 0.32,
            Self::Bone => 0.25,
        }
    }
}

/// Intensity reflection coefficient at normal incidence, `((Z2 - Z1) / (Z2 + Z1))^2`.
pub fn reflection(a: Tissue, b: Tissue) -> f64 {
    let (z1, z2) = (a.impedance(), b.impedance());
    ((z2 - z1) / (z2 + z1)).powi(2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reflection_coefficients_match_the_literature() {
        assert!((reflection(Tissue::Skin, Tissue::Fat) - 0.033).abs() < 0.002);
        assert!((reflection(Tissue::Fat, Tissue::Muscle) - 0.011).abs() < 0.001);
        assert!((reflection(Tissue::Muscle, Tissue::Bone) - 0.41).abs() < 0.01);
    }
}
