use crate::anatomy::{SpineRegion, VertebraLevel};
use std::collections::VecDeque;

/// Frames whose median depth is compared: a misread lasting up to two frames is not a tip.
const DEPTH_WINDOW: usize = 5;
/// Typical spacings without a cue after which the prior counts a level (chosen on the
/// training cohort from 1.15-2.0).
const PRIOR_FACTOR: f64 = 1.25;
/// Confident frames in a row of one region for that region's first level to be set
/// (chosen on the training cohort, seed 1601, from 3-25).
const ANCHOR_FRAMES: u32 = 12;

/// Counts vertebrae as the probe climbs, starting at S1, from three cues and two anchors:
///
/// - **Passages.** Confident detections (a spinous process in the image) after a gap: a
///   passage starts after `frames_in` confident frames in a row and ends after
///   `frames_out` unconfident ones. The lumbar processes are apart; this is their cue.
/// - **Depth drops** ([`LevelCounter::with_depth_drop`]). The thoracic processes overlap
///   without gaps, but each slopes down toward its tip: climbing along one, its surface
///   deepens, and the next one's tip appears shallower at once. A drop of the detected
///   depth (median of five frames) by `drop` below the deepest since the last count is
///   the next level's tip.
/// - **The length prior** ([`LevelCounter::with_prior`]). Where neither cue came for 1.25
///   typical spacings of the current level, one level is counted there (the scan report
///   says how many levels were counted this way; the factor was chosen on the training
///   cohort, seed 1601).
///
/// A cue counts as the next level up only when the probe has climbed at least
/// `min_spacing`, and half the typical spacing where the prior is given, since the last
/// counted one.
///
/// **Region anchors** ([`LevelCounter::observe_frame`]). A count that went wrong once
/// would stay wrong to the top; where the region head says the process in the image is
/// lumbar (or thoracic) for 12 confident frames in a row for the first time, the level
/// is set to L5 (or T12), the region's first, whatever was counted before.
///
/// The scan starts over the sacrum, so the first passage is S1's only when it comes
/// within that same gate of where the counter started; one that comes later is L5's (the
/// sacrum under the start gave no passage: on the training cohort the learned network
/// missed it on 9 of 30 scans, whose first passage came 22-46 mm up, seed 1601).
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
    started_at: Option<f64>,
    last_count_at: f64,
    drop: Option<f64>,
    depths: VecDeque<f64>,
    deepest: f64,
    spacing: Option<Vec<f64>>,
    by_prior: u32,
    /// The region of the current run of confident frames and its length.
    region_run: Option<(SpineRegion, u32)>,
    anchored_lumbar: bool,
    anchored_thoracic: bool,
    by_anchor: u32,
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
            started_at: None,
            last_count_at: f64::NEG_INFINITY,
            drop: None,
            depths: VecDeque::new(),
            deepest: f64::NEG_INFINITY,
            spacing: None,
            by_prior: 0,
            region_run: None,
            anchored_lumbar: false,
            anchored_thoracic: false,
            by_anchor: 0,
        }
    }

    /// Also count a drop of the detected depth by `drop` (m) as the next level's tip.
    pub fn with_depth_drop(mut self, drop: f64) -> Self {
        self.drop = (drop > 0.0).then_some(drop);
        self
    }

    /// The typical climb from each level to the next (m, S1 first): gates the cues at
    /// half of it, and counts a level where no cue came for 1.25 of it.
    pub fn with_prior(mut self, spacing: Vec<f64>) -> Self {
        self.spacing = Some(spacing);
        self
    }

    /// The level the probe is at.
    pub fn level(&self) -> VertebraLevel {
        self.level
    }

    /// Levels counted by the length prior, without a cue.
    pub fn counted_by_prior(&self) -> u32 {
        self.by_prior
    }

    /// Times a region anchor changed the counted level (0, 1 or 2).
    pub fn set_by_anchor(&self) -> u32 {
        self.by_anchor
    }

    /// The region anchor: the first run of [`ANCHOR_FRAMES`] confident frames of the
    /// lumbar (thoracic) region sets L5 (T12).
    fn anchor(&mut self, confident: bool, region: Option<SpineRegion>, at: f64) -> bool {
        let region = region.filter(|_| confident);
        self.region_run = match (region, self.region_run) {
            (Some(r), Some((q, n))) if r == q => Some((r, n + 1)),
            (Some(r), _) => Some((r, 1)),
            (None, _) => None,
        };
        let Some((r, n)) = self.region_run else {
            return false;
        };
        if n < ANCHOR_FRAMES {
            return false;
        }
        let (done, first) = match r {
            SpineRegion::Sacrum => return false,
            SpineRegion::Lumbar => (&mut self.anchored_lumbar, VertebraLevel::S1.above()),
            SpineRegion::Thoracic => (&mut self.anchored_thoracic, Some(VertebraLevel::T12)),
        };
        if *done {
            return false;
        }
        *done = true;
        let Some(first) = first else { return false };
        self.seen_first = true;
        if self.level == first {
            return false;
        }
        self.level = first;
        self.last_count_at = at;
        self.by_anchor += 1;
        self.depths.clear();
        self.deepest = f64::NEG_INFINITY;
        true
    }

    fn typical_spacing(&self) -> Option<f64> {
        self.spacing
            .as_ref()
            .and_then(|s| s.get(self.level.index()).copied())
            .filter(|s| *s > 0.0)
    }

    fn gate(&self) -> f64 {
        self.typical_spacing()
            .map_or(self.min_spacing, |s| self.min_spacing.max(0.5 * s))
    }

    /// Count the next level at `at` (m climbed), if there is one.
    fn count(&mut self, at: f64) -> Option<VertebraLevel> {
        self.last_count_at = at;
        self.level = self.level.above()?;
        Some(self.level)
    }

    /// One frame: the detection confidence and the climbed distance (m; the controller
    /// gives the arc along the vertebral bodies, [`crate::tracking::SpineArc`], where the
    /// typical spacings lie). Returns the new level when this frame counted one.
    pub fn observe(&mut self, confidence: f64, climbed: f64) -> Option<VertebraLevel> {
        self.observe_depth(confidence, None, climbed)
    }

    /// One frame with the detected depth of the tip (m below the probe face), where
    /// there is a detection.
    pub fn observe_depth(
        &mut self,
        confidence: f64,
        depth: Option<f64>,
        climbed: f64,
    ) -> Option<VertebraLevel> {
        self.observe_frame(confidence, depth, None, climbed)
    }

    /// One frame with the detected depth and the region head's most probable region
    /// (`None` for a gap or without a region head).
    pub fn observe_frame(
        &mut self,
        confidence: f64,
        depth: Option<f64>,
        region: Option<SpineRegion>,
        climbed: f64,
    ) -> Option<VertebraLevel> {
        let started_at = *self.started_at.get_or_insert(climbed);
        if self.seen_first
            && let Some(s) = self.typical_spacing()
            && climbed - self.last_count_at >= PRIOR_FACTOR * s
        {
            self.by_prior += 1;
            self.depths.clear();
            self.deepest = f64::NEG_INFINITY;
            return self.count(climbed);
        }
        let confident = confidence > self.threshold;
        if self.anchor(confident, region, climbed) {
            return Some(self.level);
        }
        if let (true, Some(d), Some(drop)) = (confident && self.inside, depth, self.drop) {
            self.depths.push_back(d);
            if self.depths.len() > DEPTH_WINDOW {
                self.depths.pop_front();
            }
            if self.depths.len() == DEPTH_WINDOW {
                let mut v: Vec<f64> = self.depths.iter().copied().collect();
                v.sort_by(f64::total_cmp);
                let median = v[DEPTH_WINDOW / 2];
                if self.deepest - median >= drop && climbed - self.last_count_at >= self.gate() {
                    self.deepest = median;
                    return self.count(climbed);
                }
                self.deepest = self.deepest.max(median);
            }
        }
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
        self.depths.clear();
        self.deepest = f64::NEG_INFINITY;
        if !confident {
            return None;
        }
        if !self.seen_first {
            self.seen_first = true;
            self.last_count_at = climbed;
            // Within the gate of the start: the level the scan started on. Beyond it:
            // the start's level gave no passage, and this is the next one's.
            if climbed - started_at < self.gate() {
                return None;
            }
            return self.count(climbed);
        }
        if climbed - self.last_count_at < self.gate() {
            return None;
        }
        self.count(climbed)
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
    fn counts_overlapping_processes_by_their_depth_drops() {
        // No gaps: each process deepens from 5 to 20 mm over 25 mm of climb, then the
        // next tip appears at 5 mm. Passages alone count nothing here.
        let depth = |y: f64| 0.005 + 0.015 * ((y / 0.025).fract());
        let mut plain = LevelCounter::new(VertebraLevel::S1, 0.5, 0.010);
        let mut drops = LevelCounter::new(VertebraLevel::S1, 0.5, 0.010).with_depth_drop(0.006);
        // A gap first, so that the passage starts.
        for k in 0..4 {
            plain.observe_depth(0.1, None, k as f64 * 0.001);
            drops.observe_depth(0.1, None, k as f64 * 0.001);
        }
        for k in 0..200 {
            let y = 0.004 + k as f64 * 0.0005;
            plain.observe_depth(0.9, Some(depth(y)), y);
            drops.observe_depth(0.9, Some(depth(y)), y);
        }
        assert_eq!(plain.level(), VertebraLevel::S1);
        // 100 mm climbed over four tips after the first.
        assert_eq!(drops.level().index(), 4, "{:?}", drops.level());
        assert_eq!(drops.counted_by_prior(), 0);
    }

    #[test]
    fn the_prior_counts_where_no_cue_comes() {
        let mut c = LevelCounter::new(VertebraLevel::S1, 0.5, 0.010).with_prior(vec![0.03; 18]);
        c.observe(0.9, 0.0);
        c.observe(0.9, 0.0005);
        // One long passage of 115 mm: a level is counted 37.5 mm past the last (at
        // 37.5, 75 and 112.5 mm).
        for k in 0..230 {
            c.observe(0.9, 0.001 + k as f64 * 0.0005);
        }
        assert_eq!(c.level().index(), 3, "{:?}", c.level());
        assert_eq!(c.counted_by_prior(), 3);
    }

    #[test]
    fn a_first_passage_far_above_the_start_is_the_next_level() {
        let spacing = vec![0.035; 18];
        // Unconfident for 30 mm from the start (S1 gave no passage), then a passage:
        // more than half a spacing up, it is L5's.
        let mut late = LevelCounter::new(VertebraLevel::S1, 0.5, 0.010).with_prior(spacing.clone());
        let mut counted = Vec::new();
        for k in 0..=80 {
            let y = k as f64 * 0.0005;
            counted.extend(late.observe(if y < 0.030 { 0.1 } else { 0.9 }, y));
        }
        assert_eq!(counted, [VertebraLevel::S1.above().unwrap()]);
        // A passage 5 mm up is S1's own: nothing counted.
        let mut early = LevelCounter::new(VertebraLevel::S1, 0.5, 0.010).with_prior(spacing);
        for k in 0..=80 {
            let y = k as f64 * 0.0005;
            assert_eq!(early.observe(if y < 0.005 { 0.1 } else { 0.9 }, y), None);
        }
        assert_eq!(early.level(), VertebraLevel::S1);
    }

    #[test]
    fn the_first_long_run_of_a_region_sets_its_first_level() {
        use SpineRegion::{Lumbar, Sacrum, Thoracic};
        let mut c = LevelCounter::new(VertebraLevel::S1, 0.5, 0.010);
        let mut y = 0.0;
        let mut feed = |c: &mut LevelCounter, frames: &[(f64, Option<SpineRegion>)]| {
            let mut set = None;
            for &(conf, region) in frames {
                y += 0.0005;
                set = set.or(c.observe_frame(conf, None, region, y));
            }
            set
        };
        let run = |n: usize, conf: f64, r: Option<SpineRegion>| vec![(conf, r); n];
        // S1's passage at the start, a gap, then L5's (lumbar): the passage counts L5 and
        // the lumbar anchor agrees.
        feed(&mut c, &run(20, 0.9, Some(Sacrum)));
        feed(&mut c, &run(40, 0.1, None));
        feed(&mut c, &run(20, 0.9, Some(Lumbar)));
        assert_eq!(c.level(), VertebraLevel::S1.above().unwrap());
        assert_eq!(c.set_by_anchor(), 0);
        // A gap, then the first thoracic process: its passage counts one level (L4),
        // eleven thoracic frames and one unconfident frame do not anchor...
        feed(&mut c, &run(40, 0.1, None));
        let mut frames = run(11, 0.9, Some(Thoracic));
        frames.push((0.1, None));
        feed(&mut c, &frames);
        let l4 = c.level();
        assert_eq!(l4.index(), 2);
        // ...twelve in a row set T12, whatever was counted.
        assert_eq!(
            feed(&mut c, &run(12, 0.9, Some(Thoracic))),
            Some(VertebraLevel::T12)
        );
        assert_eq!(c.set_by_anchor(), 1);
        // Only the first run anchors: the next passage counts T11 and a long thoracic run
        // after it leaves T11.
        feed(&mut c, &run(40, 0.1, None));
        feed(&mut c, &run(30, 0.9, Some(Thoracic)));
        assert_eq!(c.level(), "T11".parse().unwrap());
        assert_eq!(c.set_by_anchor(), 1);
    }

    #[test]
    fn stops_at_t1() {
        let mut c = LevelCounter::new(VertebraLevel::S1, 0.5, 0.001);
        run(&mut c, 40, 3, 3, 0.001);
        assert_eq!(c.level(), VertebraLevel::T1);
    }
}
