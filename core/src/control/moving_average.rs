use std::collections::VecDeque;

/// Moving average over the last `window` samples of a fixed-size vector.
#[derive(Clone, Debug)]
pub struct MovingAverage<const N: usize> {
    window: usize,
    samples: VecDeque<[f64; N]>,
}

impl<const N: usize> MovingAverage<N> {
    /// An empty average over `window` samples (at least 1).
    pub fn new(window: usize) -> Self {
        let window = window.max(1);
        Self {
            window,
            samples: VecDeque::with_capacity(window),
        }
    }

    /// Add a sample.
    pub fn push(&mut self, sample: [f64; N]) {
        if self.samples.len() == self.window {
            self.samples.pop_front();
        }
        self.samples.push_back(sample);
    }

    /// The mean of the stored samples, if any.
    pub fn mean(&self) -> Option<[f64; N]> {
        let n = self.samples.len();
        (n > 0).then(|| {
            let mut m = [0.0; N];
            for s in &self.samples {
                for (a, b) in m.iter_mut().zip(s) {
                    *a += b;
                }
            }
            m.map(|v| v / n as f64)
        })
    }

    /// Drop every sample.
    pub fn clear(&mut self) {
        self.samples.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn averages_over_the_window() {
        let mut m = MovingAverage::<1>::new(3);
        assert_eq!(m.mean(), None);
        for v in [3.0, 6.0, 9.0, 12.0] {
            m.push([v]);
        }
        assert_eq!(m.mean(), Some([9.0]));
        let mut one = MovingAverage::<2>::new(0);
        one.push([1.0, 2.0]);
        one.push([5.0, 6.0]);
        assert_eq!(one.mean(), Some([5.0, 6.0]));
    }
}
