use std::collections::VecDeque;

/// Heading of the spinous-process path in the init frame, by a least-squares line
/// `x = a + b y` through the recent path points (lateral `x` against climb `y`, m) that
/// span at most `window` metres of climb. The heading is `atan(b)`, positive toward +x.
#[derive(Clone, Debug)]
pub struct PathHeading {
    window: f64,
    points: VecDeque<(f64, f64)>,
}

impl PathHeading {
    /// An empty estimator over `window` metres.
    pub fn new(window: f64) -> Self {
        Self {
            window,
            points: VecDeque::new(),
        }
    }

    /// Add a path point (x, y) in metres.
    pub fn push(&mut self, x: f64, y: f64) {
        if !(x.is_finite() && y.is_finite()) {
            return;
        }
        self.points.push_back((x, y));
        while let (Some(first), Some(last)) = (self.points.front(), self.points.back()) {
            if last.1 - first.1 > self.window {
                self.points.pop_front();
            } else {
                break;
            }
        }
    }

    /// The heading (rad), once the points span at least half the window.
    pub fn heading(&self) -> Option<f64> {
        let n = self.points.len() as f64;
        let (first, last) = (self.points.front()?, self.points.back()?);
        if last.1 - first.1 < 0.5 * self.window || n < 3.0 {
            return None;
        }
        let (mx, my) = self
            .points
            .iter()
            .fold((0.0, 0.0), |a, p| (a.0 + p.0 / n, a.1 + p.1 / n));
        let (sxy, syy) = self.points.iter().fold((0.0, 0.0), |a, p| {
            (a.0 + (p.0 - mx) * (p.1 - my), a.1 + (p.1 - my).powi(2))
        });
        (syy > 0.0).then(|| (sxy / syy).atan())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fits_the_recent_slope() {
        let mut h = PathHeading::new(0.03);
        assert_eq!(h.heading(), None);
        for i in 0..100 {
            let y = i as f64 * 0.001;
            // Straight up for 50 mm, then 10 degrees toward +x.
            let x = if y < 0.05 {
                0.0
            } else {
                (y - 0.05) * 10f64.to_radians().tan()
            };
            h.push(x, y);
        }
        let psi = h.heading().unwrap();
        assert!(
            (psi - 10f64.to_radians()).abs() < 1e-9,
            "{}",
            psi.to_degrees()
        );
    }
}
