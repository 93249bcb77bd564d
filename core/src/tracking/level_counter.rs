use crate::anatomy::VertebraLevel;

/// Counts vertebrae as the probe climbs, from the alternation of confident detections
/// (a spinous process in the image) and gaps, starting at S1.
///
/// A passage starts after `frames_in` confident frames in a row and ends after
/// `frames_out` unconfident ones; a new passage counts as the next level up when the
/// probe has climbed at least `min_spacing` since the last counted one.
#[derive(Clone, Debug)]
pub struct LevelCounter {
    level: VertebraLevel,
    threshold: f64,
    min_spacing: f64,
    frames_in: u32,
    frames_out: u32,
    inside: bool,
    run: u32,
    seen_first: bool,
    last_count_at: f64,
}

impl LevelCounter {
    /// Start at `start` (S1 for a scan from the sacrum).
    pub fn new(start: VertebraLevel, threshold: f64, min_spacing: f64) -> Self {
        Self {
            level: start,
            threshold,
            min_spacing,
            frames_in: 2,
            frames_out: 2,
            inside: false,
            run: 0,
            seen_first: false,
            last_count_at: f64::NEG_INFINITY,
        }
    }

    /// The level the probe is at.
    pub fn level(&self) -> VertebraLevel {
        self.level
    }

    /// One frame: the detection confidence and the climbed distance (m). Returns the new
    /// level when this frame counted one.
    pub fn observe(&mut self, confidence: f64, climbed: f64) -> Option<VertebraLevel> {
        let confident = confidence > self.threshold;
        if confident == self.inside {
            self.run = 0;
            return None;
        }
        self.run += 1;
        let needed = if self.inside {
            self.frames_out
        } else {
            self.frames_in
        };
        if self.run < needed {
            return None;
        }
        self.run = 0;
        self.inside = confident;
        if !confident {
            return None;
        }
        if !self.seen_first {
            self.seen_first = true;
            self.last_count_at = climbed;
            return None;
        }
        if climbed - self.last_count_at < self.min_spacing {
            return None;
        }
        self.last_count_at = climbed;
        self.level = self.level.above()?;
        Some(self.level)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Alternating passages: `sp` confident frames, then `gap` unconfident ones, each
    /// frame climbing `step` metres.
    fn run(
        counter: &mut LevelCounter,
        passages: usize,
        sp: usize,
        gap: usize,
        step: f64,
    ) -> Vec<VertebraLevel> {
        let mut y = 0.0;
        let mut out = Vec::new();
        for _ in 0..passages {
            for c in std::iter::repeat_n(0.9, sp).chain(std::iter::repeat_n(0.1, gap)) {
                y += step;
                out.extend(counter.observe(c, y));
            }
        }
        out
    }

    #[test]
    fn counts_levels_from_the_sacrum() {
        let mut c = LevelCounter::new(VertebraLevel::S1, 0.5, 0.010);
        let counted = run(&mut c, 7, 20, 20, 0.0005);
        let names: Vec<String> = counted.iter().map(|l| l.to_string()).collect();
        assert_eq!(names, ["L5", "L4", "L3", "L2", "L1", "T12"]);
    }

    #[test]
    fn ignores_flicker_and_short_passages() {
        let mut c = LevelCounter::new(VertebraLevel::S1, 0.5, 0.010);
        // Single-frame flicker never enters or leaves a passage.
        for i in 0..100 {
            c.observe(if i % 2 == 0 { 0.9 } else { 0.1 }, i as f64 * 0.001);
        }
        assert_eq!(c.level(), VertebraLevel::S1);
        // Passages 4 mm apart are closer than the 10 mm spacing: only every third counts.
        let mut c = LevelCounter::new(VertebraLevel::S1, 0.5, 0.010);
        let counted = run(&mut c, 7, 4, 4, 0.0005);
        assert_eq!(counted.len(), 2, "{counted:?}");
    }

    #[test]
    fn stops_at_t1() {
        let mut c = LevelCounter::new(VertebraLevel::S1, 0.5, 0.001);
        run(&mut c, 40, 3, 3, 0.001);
        assert_eq!(c.level(), VertebraLevel::T1);
    }
}
