//! Curvature angles of a coronal path, for the spinous-process angle (SPA).
//!
//! A path is a list of points `(x, y)` in the coronal plane (lateral, cranial), ordered
//! caudal to cranial. Its tangent angle at each point is measured from the cranial axis,
//! positive toward +x; the angle of a curve is the largest minus the smallest tangent
//! angle over the points that belong to it (the most tilted points above and below
//! the apex).

/// Tangent angle (deg) at every point, by central differences (one-sided at the ends).
/// Returns an empty vector for fewer than two points.
pub fn tangent_angles_deg(path: &[(f64, f64)]) -> Vec<f64> {
    let n = path.len();
    if n < 2 {
        return Vec::new();
    }
    (0..n)
        .map(|i| {
            let (a, b) = (path[i.saturating_sub(1)], path[(i + 1).min(n - 1)]);
            (b.0 - a.0).atan2(b.1 - a.1).to_degrees()
        })
        .collect()
}

/// The angle (deg) of a curve spanning `angles[range]`: max minus min tangent angle.
/// `None` when the range is empty or out of bounds.
pub fn curve_angle_deg(angles: &[f64], range: std::ops::RangeInclusive<usize>) -> Option<f64> {
    let slice = angles.get(range)?;
    let max = slice.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let min = slice.iter().copied().fold(f64::INFINITY, f64::min);
    (max >= min).then_some(max - min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_and_bent_paths() {
        let straight: Vec<(f64, f64)> = (0..10).map(|i| (0.0, i as f64)).collect();
        assert!(
            tangent_angles_deg(&straight)
                .iter()
                .all(|a| a.abs() < 1e-12)
        );
        // A circular arc turning through 40 degrees.
        let arc: Vec<(f64, f64)> = (0..=40)
            .map(|i| {
                let a = (i as f64 - 20.0).to_radians();
                (100.0 * (1.0 - a.cos()), 100.0 * a.sin())
            })
            .collect();
        let angles = tangent_angles_deg(&arc);
        let total = curve_angle_deg(&angles, 0..=40).unwrap();
        assert!((total - 39.0).abs() < 1.1, "{total}");
        assert_eq!(curve_angle_deg(&angles, 50..=60), None);
        assert!(tangent_angles_deg(&[(0.0, 0.0)]).is_empty());
    }
}
