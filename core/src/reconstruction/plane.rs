//! The coronal plane of a scan, fitted to its spinous-process path: spanned by the
//! path's principal direction (cranial) and the probe's mean lateral axis. A plane of
//! least depth variance would not do: the sagittal curves (kyphosis, lordosis) bend the
//! path out of the coronal plane by more than a mild scoliosis bends it within.

use nalgebra::{Matrix3, Point3, Vector3};

/// A coronal plane: origin, lateral and cranial unit axes (robot base frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoronalPlane {
    /// A point of the plane: the path's centroid (m).
    pub origin: Point3<f64>,
    /// The lateral axis, the probe's mean lateral direction made normal to `cranial`.
    pub lateral: Vector3<f64>,
    /// The cranial axis: the path's principal direction, pointing the way it climbed.
    pub cranial: Vector3<f64>,
}

impl CoronalPlane {
    /// Fit to `base` points (in climbing order) and the probe's lateral axis at each.
    /// `None` for fewer than three points or a degenerate path.
    pub fn fit(base: &[[f64; 3]], lateral: &[[f64; 3]]) -> Option<Self> {
        if base.len() < 3 || lateral.is_empty() {
            return None;
        }
        let pts: Vec<Vector3<f64>> = base.iter().map(|p| Vector3::from(*p)).collect();
        let c = pts.iter().sum::<Vector3<f64>>() / pts.len() as f64;
        let cov = pts
            .iter()
            .map(|p| (p - c) * (p - c).transpose())
            .sum::<Matrix3<f64>>();
        let eig = cov.symmetric_eigen();
        let k = eig.eigenvalues.imax();
        let mut cranial: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
        let (first, last) = (pts.first()?, pts.last()?);
        if cranial.dot(&(last - first)) < 0.0 {
            cranial = -cranial;
        }
        let l = lateral
            .iter()
            .map(|a| Vector3::from(*a))
            .sum::<Vector3<f64>>();
        let l = l - cranial * l.dot(&cranial);
        let norm = l.norm();
        (norm > 1e-9 && cranial.norm() > 0.5).then(|| Self {
            origin: Point3::from(c),
            lateral: l / norm,
            cranial,
        })
    }

    /// A base-frame point in the plane's coordinates: (lateral, cranial) (m).
    pub fn project(&self, base: [f64; 3]) -> (f64, f64) {
        let d = Point3::from(base) - self.origin;
        (d.dot(&self.lateral), d.dot(&self.cranial))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_kyphotic_path_keeps_the_probes_lateral_axis() {
        // The path climbs along base +z and bows 40 mm out of the back (base +x) while
        // it drifts 5 mm to the side (base +y): the plane must be y-z, not x-z.
        let base: Vec<[f64; 3]> = (0..100)
            .map(|k| {
                let t = k as f64 / 99.0;
                [0.04 * (std::f64::consts::PI * t).sin(), 0.005 * t, 0.45 * t]
            })
            .collect();
        let lateral = vec![[0.0, 1.0, 0.05]; 100];
        let plane = CoronalPlane::fit(&base, &lateral).unwrap();
        assert!(plane.lateral.y > 0.99, "{plane:?}");
        assert!(plane.cranial.z > 0.99, "{plane:?}");
        // The 40 mm bow out of the back does not leak into the lateral coordinate.
        let x: Vec<f64> = base.iter().map(|b| plane.project(*b).0).collect();
        let bow = x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(bow < 1e-3, "lateral coordinate moves {bow} m");
        let (_, y0) = plane.project(base[0]);
        let (_, y1) = plane.project(base[99]);
        assert!(y1 - y0 > 0.44, "{y0} {y1}");
        assert!(CoronalPlane::fit(&base[..2], &lateral).is_none());
    }
}
