//! The spinous-process tips on a scanned path: the path is cut where the detected depth
//! drops at once (the next overlapping process's tip coming into the image) or where no
//! detection came for a stretch (an intervertebral gap), and each piece's shallowest
//! detection is its process's tip. The SPA is defined on the tips; measured on them, it
//! compares with the true tips by the same definition.

/// The spread of single detections across the path (m): from the differences of
/// neighbouring detections (half their mean square), which a smooth path hardly moves.
pub fn detection_spread(points: &[Detected]) -> f64 {
    let d: Vec<f64> = points
        .windows(2)
        .filter(|w| (w[1].y - w[0].y).abs() < 0.002)
        .map(|w| (w[1].x - w[0].x).powi(2))
        .collect();
    if d.is_empty() {
        return 0.0;
    }
    (0.5 * d.iter().sum::<f64>() / d.len() as f64).sqrt()
}

/// Where the path is cut into processes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TipParams {
    /// A drop of the (median-filtered) depth this large between neighbouring detections
    /// starts a new process (m).
    pub depth_drop_m: f64,
    /// A stretch this long without a detection starts a new process (m).
    pub gap_m: f64,
    /// Fewest detections a piece needs to give a tip.
    pub min_points: usize,
    /// Half-height of the detections around the shallowest one that place the tip (m).
    pub window_m: f64,
}

impl Default for TipParams {
    fn default() -> Self {
        Self {
            depth_drop_m: 0.006,
            gap_m: 0.003,
            min_points: 3,
            window_m: 0.0025,
        }
    }
}

/// One detection: lateral `x`, cranial `y` (m, in the coronal plane) and the tip's depth
/// below the probe face (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detected {
    /// Lateral position (m).
    pub x: f64,
    /// Height along the spine (m).
    pub y: f64,
    /// Depth below the probe face (m).
    pub depth: f64,
}

/// One tip found on the path.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tip {
    /// Lateral position (m).
    pub x: f64,
    /// Height along the spine (m).
    pub y: f64,
    /// Detections it was placed from.
    pub detections: usize,
}

/// The tips of the processes along `points` (in climbing order), caudal first.
pub fn vertebra_tips(points: &[Detected], p: &TipParams) -> Vec<Tip> {
    let n = points.len();
    if n == 0 {
        return Vec::new();
    }
    // Depth through a running median of five: a misread of up to two frames is no cut.
    let depth: Vec<f64> = (0..n)
        .map(|i| {
            let lo = i.saturating_sub(2);
            let hi = (i + 3).min(n);
            let mut w: Vec<f64> = points[lo..hi].iter().map(|q| q.depth).collect();
            w.sort_by(f64::total_cmp);
            w[w.len() / 2]
        })
        .collect();
    let mut tips = Vec::new();
    let mut start = 0;
    for i in 1..=n {
        let cut = i == n
            || points[i].y - points[i - 1].y > p.gap_m
            || depth[i - 1] - depth[i] >= p.depth_drop_m;
        if !cut {
            continue;
        }
        let piece = &points[start..i];
        if piece.len() >= p.min_points
            && let Some(k) = (start..i).min_by(|&a, &b| depth[a].total_cmp(&depth[b]))
        {
            // The detections of this piece within `window_m` of the shallowest point: the
            // median lateral position (robust to misreads) at their mean height.
            let yk = points[k].y;
            let mut near: Vec<&Detected> = piece
                .iter()
                .filter(|q| (q.y - yk).abs() <= p.window_m)
                .collect();
            near.sort_by(|a, b| a.x.total_cmp(&b.x));
            let x = near[near.len() / 2].x;
            let y = near.iter().map(|q| q.y).sum::<f64>() / near.len() as f64;
            tips.push(Tip {
                x,
                y,
                detections: near.len(),
            });
        }
        start = i;
    }
    tips
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlapping_and_separate_processes_give_one_tip_each() {
        // Three overlapping processes (the depth deepens 5 -> 20 mm over 25 mm, then the
        // next tip), then a 10 mm gap and one flat process; the tips drift sideways.
        let mut pts = Vec::new();
        for k in 0..150 {
            let y = k as f64 * 0.0005;
            let depth = 0.005 + 0.015 * (y / 0.025).fract();
            pts.push(Detected {
                x: 0.1 * y,
                y,
                depth,
            });
        }
        for k in 0..40 {
            let y = 0.085 + k as f64 * 0.0005;
            pts.push(Detected {
                x: 0.1 * y,
                y,
                depth: 0.012 + 0.002 * ((y - 0.095) / 0.01).powi(2),
            });
        }
        let tips = vertebra_tips(&pts, &TipParams::default());
        assert_eq!(tips.len(), 4, "{tips:?}");
        for (k, want) in [0.0, 0.025, 0.05].iter().enumerate() {
            assert!((tips[k].y - want).abs() < 0.002, "{tips:?}");
        }
        assert!((tips[3].y - 0.095).abs() < 0.002, "{tips:?}");
        assert!((tips[3].x - 0.0095).abs() < 3e-4, "{tips:?}");
        assert!(vertebra_tips(&[], &TipParams::default()).is_empty());
    }
}
