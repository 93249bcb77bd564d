//! The spine's 3-D centreline: coronal curves, kyphosis and lordosis as tangent-angle
//! profiles along the arc length, integrated into positions.
//!
//! Patient frame: origin at the S1 body centre, +x to the patient's right, +y cranial,
//! +z posterior (out of the back, toward the probe). The tangent is
//! `(tan theta, 1, tan phi)` normalised, so its coronal projection leans exactly `theta`
//! from the cranial axis (toward +x) and its sagittal projection exactly `phi` (toward +z).

use spinetwin_core::config::{Patient, Side};
use std::f64::consts::PI;

/// A smooth unit step from `lower` to `upper` whose slope (the curvature) is a
/// sin^2 / cos^2 bump peaking at `apex`; returns (step, normalised bump in [0, 1]).
fn bump_step(s: f64, lower: f64, apex: f64, upper: f64) -> (f64, f64) {
    let (l1, l2) = (apex - lower, upper - apex);
    let area = (l1 + l2) / 2.0;
    if s <= lower {
        (0.0, 0.0)
    } else if s <= apex {
        let u = s - lower;
        let integral = u / 2.0 - l1 / (2.0 * PI) * (PI * u / l1).sin();
        (integral / area, (PI * u / (2.0 * l1)).sin().powi(2))
    } else if s < upper {
        let u = s - apex;
        let integral = l1 / 2.0 + u / 2.0 + l2 / (2.0 * PI) * (PI * u / l2).sin();
        (integral / area, (PI * u / (2.0 * l2)).cos().powi(2))
    } else {
        (1.0, 0.0)
    }
}

/// One angle change spread over a span of arc length.
#[derive(Clone, Copy, Debug)]
struct Bend {
    lower: f64,
    apex: f64,
    upper: f64,
    /// Total change of the tangent angle from lower to upper (rad).
    delta: f64,
    /// Axial rotation at the apex (rad), about +y.
    rotation: f64,
}

/// Tangent-angle profiles and the integrated centreline.
#[derive(Clone, Debug)]
pub struct Centreline {
    coronal: Vec<Bend>,
    sagittal: Vec<Bend>,
    theta0: f64,
    phi0: f64,
    s_min: f64,
    ds: f64,
    points: Vec<[f64; 3]>,
}

/// Sampling step of the integrated centreline (m).
const DS: f64 = 2.5e-4;

impl Centreline {
    /// Build the centreline through vertebra centres at arc lengths `s_levels` (S1 first),
    /// covering `[s_min, s_max]`; balanced so that T1 lies above S1 in both planes.
    pub fn new(patient: &Patient, s_levels: &[f64], s_min: f64, s_max: f64) -> Self {
        let s = |l: spinetwin_core::anatomy::VertebraLevel| s_levels[l.index()];
        let coronal = patient
            .curve
            .iter()
            .map(|c| {
                let sign = match c.convex {
                    Side::Right => 1.0,
                    Side::Left => -1.0,
                };
                Bend {
                    lower: s(c.lower),
                    apex: s(c.apex),
                    upper: s(c.upper),
                    // Convex right: leaning right below the apex, left above it.
                    delta: -sign * c.cobb_deg.to_radians(),
                    // Bodies turn toward the convexity: negative about +y for a right curve.
                    rotation: -sign * patient.apical_rotation_per_cobb * c.cobb_deg.to_radians(),
                }
            })
            .collect();
        let level = |name: &str| name.parse().map(s).unwrap_or(0.0);
        let (l1, t12, t4, t8, l3) = (
            level("L1"),
            level("T12"),
            level("T4"),
            level("T8"),
            level("L3"),
        );
        let sagittal = vec![
            // Lordosis L1-S1: the lumbar spine bows anteriorly, phi grows going up.
            Bend {
                lower: s_levels[0],
                apex: l3,
                upper: l1,
                delta: patient.lordosis_deg.to_radians(),
                rotation: 0.0,
            },
            // Kyphosis T12-T4 bows posteriorly, phi falls going up.
            Bend {
                lower: t12,
                apex: t8,
                upper: t4,
                delta: -patient.kyphosis_deg.to_radians(),
                rotation: 0.0,
            },
        ];
        let mut c = Self {
            coronal,
            sagittal,
            theta0: 0.0,
            phi0: 0.0,
            s_min,
            ds: DS,
            points: Vec::new(),
        };
        let s_top = *s_levels.last().unwrap_or(&0.0);
        let s_bottom = s_levels[0];
        for _ in 0..6 {
            c.integrate(s_max);
            let (a, b) = (c.position(s_bottom), c.position(s_top));
            let rise = b[1] - a[1];
            c.theta0 -= ((b[0] - a[0]) / rise).atan();
            c.phi0 -= ((b[2] - a[2]) / rise).atan();
        }
        c.integrate(s_max);
        c
    }

    /// Coronal tangent angle (rad) at arc length `s`.
    pub fn theta(&self, s: f64) -> f64 {
        self.theta0
            + self
                .coronal
                .iter()
                .map(|b| b.delta * bump_step(s, b.lower, b.apex, b.upper).0)
                .sum::<f64>()
    }

    /// Sagittal tangent angle (rad) at `s`.
    pub fn phi(&self, s: f64) -> f64 {
        self.phi0
            + self
                .sagittal
                .iter()
                .map(|b| b.delta * bump_step(s, b.lower, b.apex, b.upper).0)
                .sum::<f64>()
    }

    /// Axial rotation (rad, about the tangent, right-handed about +y) at `s`.
    pub fn axial_rotation(&self, s: f64) -> f64 {
        self.coronal
            .iter()
            .map(|b| b.rotation * bump_step(s, b.lower, b.apex, b.upper).1)
            .sum()
    }

    /// Unit tangent at `s`.
    pub fn tangent(&self, s: f64) -> [f64; 3] {
        let (x, z) = (self.theta(s).tan(), self.phi(s).tan());
        let n = (x * x + 1.0 + z * z).sqrt();
        [x / n, 1.0 / n, z / n]
    }

    fn integrate(&mut self, s_max: f64) {
        let n = ((s_max - self.s_min) / self.ds).ceil() as usize + 1;
        self.points.clear();
        self.points.reserve(n);
        let mut p = [0.0; 3];
        self.points.push(p);
        for i in 1..n {
            // Midpoint rule.
            let s = self.s_min + (i as f64 - 0.5) * self.ds;
            let t = self.tangent(s);
            for k in 0..3 {
                p[k] += t[k] * self.ds;
            }
            self.points.push(p);
        }
        // Re-origin at s = 0 (the S1 centre).
        let o = self.position_raw(0.0);
        for q in &mut self.points {
            for k in 0..3 {
                q[k] -= o[k];
            }
        }
    }

    fn position_raw(&self, s: f64) -> [f64; 3] {
        let f = ((s - self.s_min) / self.ds).clamp(0.0, (self.points.len() - 1) as f64);
        let i = (f.floor() as usize).min(self.points.len().saturating_sub(2));
        let w = f - i as f64;
        let (a, b) = (
            self.points[i],
            self.points[(i + 1).min(self.points.len() - 1)],
        );
        [
            a[0] + w * (b[0] - a[0]),
            a[1] + w * (b[1] - a[1]),
            a[2] + w * (b[2] - a[2]),
        ]
    }

    /// Position (m, patient frame) at arc length `s`.
    pub fn position(&self, s: f64) -> [f64; 3] {
        self.position_raw(s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bump_step_is_smooth_and_peaks_at_the_apex() {
        let (l, a, u) = (0.0, 0.3, 1.0);
        assert_eq!(bump_step(-1.0, l, a, u), (0.0, 0.0));
        assert_eq!(bump_step(2.0, l, a, u), (1.0, 0.0));
        let (mid, peak) = bump_step(a, l, a, u);
        assert!((peak - 1.0).abs() < 1e-12);
        assert!(
            (mid - 0.3).abs() < 1e-12,
            "area below the apex is l1/2 of (l1+l2)/2"
        );
        let mut prev = 0.0;
        for i in 0..=1000 {
            let (v, _) = bump_step(i as f64 / 1000.0, l, a, u);
            assert!(
                v >= prev - 1e-12 && v - prev < 0.01,
                "monotone and continuous"
            );
            prev = v;
        }
    }
}
