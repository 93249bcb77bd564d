//! Names of the spinal levels and regions shared by configuration, perception and metrics.
//!
//! The geometry itself lives in `spinetwin-sim`; the core only needs the names.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A scanned vertebral level, from the sacrum (S1) up to T1, in scan order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct VertebraLevel {
    /// 0 = S1, 1 = L5, ..., 5 = L1, 6 = T12, ..., 17 = T1.
    index: u8,
}

/// Number of levels from S1 to T1 inclusive.
pub const LEVEL_COUNT: usize = 18;

/// The allowed level names, in scan order (for error messages).
pub const LEVEL_NAMES_HELP: &str = "S1, L5, L4, L3, L2, L1, T12, T11, ..., T2, T1";

impl VertebraLevel {
    /// The first sacral vertebra, where every scan starts.
    pub const S1: Self = Self { index: 0 };
    /// The first lumbar vertebra.
    pub const L1: Self = Self { index: 5 };
    /// The twelfth thoracic vertebra.
    pub const T12: Self = Self { index: 6 };
    /// The first thoracic vertebra, the default top of a scan.
    pub const T1: Self = Self { index: 17 };

    /// The level at position `index` in scan order (0 = S1), if there is one.
    pub fn from_index(index: usize) -> Option<Self> {
        (index < LEVEL_COUNT).then_some(Self { index: index as u8 })
    }

    /// Position in scan order: 0 = S1 ... 17 = T1.
    pub fn index(self) -> usize {
        usize::from(self.index)
    }

    /// All levels from S1 to T1.
    pub fn all() -> impl Iterator<Item = Self> {
        (0..LEVEL_COUNT as u8).map(|index| Self { index })
    }

    /// The next level up (toward the head), if any.
    pub fn above(self) -> Option<Self> {
        Self::from_index(self.index() + 1)
    }

    /// The region the level belongs to.
    pub fn region(self) -> SpineRegion {
        match self.index {
            0 => SpineRegion::Sacrum,
            1..=5 => SpineRegion::Lumbar,
            _ => SpineRegion::Thoracic,
        }
    }
}

impl fmt::Display for VertebraLevel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.index {
            0 => write!(f, "S1"),
            i @ 1..=5 => write!(f, "L{}", 6 - i),
            i => write!(f, "T{}", 18 - i),
        }
    }
}

/// A level name that is not one of S1, L5..L1, T12..T1.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown vertebra level `{name}`; allowed: {LEVEL_NAMES_HELP}")]
pub struct UnknownLevel {
    /// The rejected name.
    pub name: String,
}

impl FromStr for VertebraLevel {
    type Err = UnknownLevel;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let err = || UnknownLevel { name: s.to_owned() };
        let t = s.trim().to_ascii_uppercase();
        let (kind, num) = t.split_at(t.len().min(1));
        let n: u8 = num.parse().map_err(|_| err())?;
        let index = match (kind, n) {
            ("S", 1) => 0,
            ("L", 1..=5) => 6 - n,
            ("T", 1..=12) => 18 - n,
            _ => return Err(err()),
        };
        Ok(Self { index })
    }
}

impl TryFrom<String> for VertebraLevel {
    type Error = UnknownLevel;
    fn try_from(s: String) -> Result<Self, Self::Error> {
        s.parse()
    }
}

impl From<VertebraLevel> for String {
    fn from(l: VertebraLevel) -> Self {
        l.to_string()
    }
}

/// Anatomical region of the spine, for region-specific scan settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SpineRegion {
    /// The sacrum (S1), where the scan starts.
    Sacrum,
    /// L5 to L1.
    Lumbar,
    /// T12 to T1.
    Thoracic,
}

impl SpineRegion {
    /// All regions, caudal to cranial.
    pub const ALL: [SpineRegion; 3] = [Self::Sacrum, Self::Lumbar, Self::Thoracic];
}

impl fmt::Display for SpineRegion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Sacrum => "sacrum",
            Self::Lumbar => "lumbar",
            Self::Thoracic => "thoracic",
        })
    }
}

/// The classes of the paper's region head, in its order: what a transverse frame shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RegionClass {
    /// Between two spinous processes: no spinous process in the image.
    Gap,
    /// A lumbar spinous process.
    Lumbar,
    /// The sacrum.
    Sacrum,
    /// A thoracic spinous process.
    Thoracic,
}

impl RegionClass {
    /// All classes in the network's output order.
    pub const ALL: [RegionClass; 4] = [Self::Gap, Self::Lumbar, Self::Sacrum, Self::Thoracic];

    /// The spine region this class indicates, if it indicates one.
    pub fn region(self) -> Option<SpineRegion> {
        match self {
            Self::Gap => None,
            Self::Lumbar => Some(SpineRegion::Lumbar),
            Self::Sacrum => Some(SpineRegion::Sacrum),
            Self::Thoracic => Some(SpineRegion::Thoracic),
        }
    }
}

/// Reference standing height (m) the typical dimensions below describe.
pub const REFERENCE_HEIGHT_M: f64 = 1.70;

/// Typical vertebral body heights (mm) of a 1.70 m adult, S1 first (index as
/// [`VertebraLevel::index`]), from published morphometry (lumbar ~28 mm, thoracic 16-23 mm).
pub const BODY_HEIGHT_MM: [f64; 18] = [
    30.0, 27.0, 27.5, 27.5, 27.0, 26.0, 23.5, 22.5, 21.5, 20.5, 20.0, 19.5, 19.0, 18.5, 18.0, 17.5,
    17.0, 16.0,
];

/// Typical disc thickness (mm) between each level and the next one up, S1 first.
pub const DISC_ABOVE_MM: [f64; 18] = [
    10.0, 11.0, 11.0, 10.0, 9.0, 7.0, 6.0, 5.5, 5.0, 5.0, 5.0, 4.5, 4.5, 4.5, 4.0, 4.0, 4.0, 4.0,
];

/// The typical arc length (m) along the spine from the S1 body centre to `level`'s body
/// centre for a patient of `height_m`: the anatomical prior for where a level lies.
pub fn typical_arc_from_s1(level: VertebraLevel, height_m: f64) -> f64 {
    let k = height_m / REFERENCE_HEIGHT_M * 1e-3;
    (1..=level.index())
        .map(|i| (BODY_HEIGHT_MM[i - 1] / 2.0 + DISC_ABOVE_MM[i - 1] + BODY_HEIGHT_MM[i] / 2.0) * k)
        .sum()
}

/// The level whose typical position (see [`typical_arc_from_s1`]) is nearest to `arc`
/// metres up the spine from S1, for a patient of `height_m`.
pub fn typical_level_at(arc: f64, height_m: f64) -> VertebraLevel {
    VertebraLevel::all()
        .min_by(|a, b| {
            let da = (typical_arc_from_s1(*a, height_m) - arc).abs();
            let db = (typical_arc_from_s1(*b, height_m) - arc).abs();
            da.total_cmp(&db)
        })
        .unwrap_or(VertebraLevel::S1)
}

/// The typical climb from each level to the next (m, S1 first; the last repeats the one
/// below it), for a patient of `height_m`.
pub fn typical_spacings(height_m: f64) -> Vec<f64> {
    let arc: Vec<f64> = VertebraLevel::all()
        .map(|l| typical_arc_from_s1(l, height_m))
        .collect();
    let mut s: Vec<f64> = arc.windows(2).map(|w| w[1] - w[0]).collect();
    if let Some(&last) = s.last() {
        s.push(last);
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_in_scan_order() {
        let names: Vec<String> = VertebraLevel::all().map(|l| l.to_string()).collect();
        assert_eq!(names[0], "S1");
        assert_eq!(names[1], "L5");
        assert_eq!(names[5], "L1");
        assert_eq!(names[6], "T12");
        assert_eq!(names[17], "T1");
        for (i, n) in names.iter().enumerate() {
            let l: VertebraLevel = n.parse().unwrap();
            assert_eq!(l.index(), i);
        }
    }

    #[test]
    fn rejects_unknown_levels() {
        for bad in ["T13", "L6", "S2", "C7", "", "T", "X1", "T0"] {
            let e = bad.parse::<VertebraLevel>().unwrap_err();
            assert!(e.to_string().contains("allowed"), "{e}");
        }
        assert_eq!("t5".parse::<VertebraLevel>().unwrap().to_string(), "T5");
    }

    #[test]
    fn typical_arc_lengths() {
        assert_eq!(typical_arc_from_s1(VertebraLevel::S1, 1.7), 0.0);
        let t1 = typical_arc_from_s1(VertebraLevel::T1, 1.7);
        assert!((0.45..0.55).contains(&t1), "S1-T1 {t1} m at 1.70 m");
        assert!((typical_arc_from_s1(VertebraLevel::T1, 1.5) / t1 - 1.5 / 1.7).abs() < 1e-12);
        for l in VertebraLevel::all() {
            assert_eq!(
                typical_level_at(typical_arc_from_s1(l, 1.6) + 0.002, 1.6),
                l
            );
        }
    }

    #[test]
    fn regions() {
        assert_eq!(VertebraLevel::S1.region(), SpineRegion::Sacrum);
        assert_eq!(VertebraLevel::L1.region(), SpineRegion::Lumbar);
        assert_eq!(VertebraLevel::T12.region(), SpineRegion::Thoracic);
        assert_eq!(VertebraLevel::T1.above(), None);
    }
}
