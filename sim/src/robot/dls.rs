//! Damped least squares with singularity-dependent damping.

use nalgebra::{Matrix6, Vector6};

/// Below this smallest singular value the damping turns on.
pub const SIGMA_THRESHOLD: f64 = 0.04;
/// Damping at an exact singularity.
pub const MAX_DAMPING: f64 = 0.04;

/// The joint velocities and how they were obtained.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DlsOutput {
    /// Joint velocities (rad/s).
    pub qd: [f64; 6],
    /// Smallest singular value of the Jacobian.
    pub sigma_min: f64,
    /// Whether damping was active (near a singularity).
    pub damped: bool,
}

/// `qd = J^T (J J^T + lambda^2 I)^-1 v`, with `lambda^2 = MAX^2 (1 - (sigma/threshold)^2)`
/// below the threshold and zero above it: exact away from singularities, bounded and
/// slowed near them. Non-finite input gives zero velocities.
pub fn damped_least_squares(j: &Matrix6<f64>, v: &Vector6<f64>) -> DlsOutput {
    let zero = DlsOutput {
        qd: [0.0; 6],
        sigma_min: 0.0,
        damped: true,
    };
    if !(j.iter().all(|x| x.is_finite()) && v.iter().all(|x| x.is_finite())) {
        return zero;
    }
    let sigma_min = j.singular_values().min();
    let ratio = (sigma_min / SIGMA_THRESHOLD).min(1.0);
    let lambda2 = MAX_DAMPING * MAX_DAMPING * (1.0 - ratio * ratio);
    let jjt = j * j.transpose() + Matrix6::identity() * lambda2;
    let Some(y) = jjt.lu().solve(v) else {
        return DlsOutput { sigma_min, ..zero };
    };
    let qd = j.transpose() * y;
    if !qd.iter().all(|x| x.is_finite()) {
        return DlsOutput { sigma_min, ..zero };
    }
    DlsOutput {
        qd: [qd[0], qd[1], qd[2], qd[3], qd[4], qd[5]],
        sigma_min,
        damped: lambda2 > 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_when_well_conditioned() {
        let j = Matrix6::from_diagonal(&Vector6::new(1.0, 2.0, 0.5, 1.0, 1.0, 3.0));
        let v = Vector6::new(0.1, 0.2, 0.3, -0.1, 0.0, 0.3);
        let out = damped_least_squares(&j, &v);
        assert!(!out.damped);
        let back = j * Vector6::from_row_slice(&out.qd);
        assert!((back - v).norm() < 1e-12);
    }

    #[test]
    fn bounded_and_reported_at_a_singularity() {
        let mut j = Matrix6::identity();
        j[(5, 5)] = 0.0; // one direction lost
        let v = Vector6::new(0.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let out = damped_least_squares(&j, &v);
        assert!(out.damped && out.sigma_min == 0.0);
        assert!(
            out.qd.iter().all(|q| q.abs() < 1e-9),
            "no motion toward the lost direction: {:?}",
            out.qd
        );
        // Nearly singular: a large but finite velocity instead of blowing up.
        j[(5, 5)] = 1e-4;
        let out = damped_least_squares(&j, &v);
        assert!(
            out.damped && out.qd[5].abs() < 1.0 / (2.0 * MAX_DAMPING) + 1e-9,
            "{:?}",
            out.qd
        );
        let nan = damped_least_squares(&j, &Vector6::repeat(f64::NAN));
        assert_eq!(nan.qd, [0.0; 6]);
    }
}
