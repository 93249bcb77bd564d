//! The spinous-process tips on a scanned path: the path is cut where the detected depth
//! drops at once (the next overlapping process's tip coming into the image) or where no
//! detection came for a stretch (an intervertebral gap); each piece's tip is at its
//! shallowest detection's height, placed sideways by a robust line through the piece. The SPA is defined on the tips; measured on them, it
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
}

impl Default for TipParams {
    fn default() -> Self {
        Self {
            depth_drop_m: 0.006,
            gap_m: 0.003,
            min_points: 3,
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

/// A least-squares line `x(y)` through `pts`, refitted without the points farther than
/// three robust SDs (at least 1 mm) from the first fit, read at `y`; with the number of
/// points kept. `None` for fewer than three points.
fn robust_line_at(pts: &[Detected], y: f64) -> Option<(f64, usize)> {
    let fit = |kept: &[&Detected]| -> Option<(f64, f64)> {
        let n = kept.len() as f64;
        if kept.len() < 3 {
            return None;
        }
        let my = kept.iter().map(|p| p.y).sum::<f64>() / n;
        let mx = kept.iter().map(|p| p.x).sum::<f64>() / n;
        let syy: f64 = kept.iter().map(|p| (p.y - my).powi(2)).sum();
        let sxy: f64 = kept.iter().map(|p| (p.y - my) * (p.x - mx)).sum();
        let slope = if syy > 1e-12 { sxy / syy } else { 0.0 };
        Some((mx - slope * my, slope))
    };
    let all: Vec<&Detected> = pts.iter().collect();
    let (a, b) = fit(&all)?;
    let mut r: Vec<f64> = all.iter().map(|p| (p.x - a - b * p.y).abs()).collect();
    r.sort_by(f64::total_cmp);
    let mad = r[r.len() / 2];
    let cut = (3.0 * 1.4826 * mad).max(0.001);
    let kept: Vec<&Detected> = all
        .into_iter()
        .filter(|p| (p.x - a - b * p.y).abs() <= cut)
        .collect();
    let (a, b) = fit(&kept)?;
    Some((a + b * y, kept.len()))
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
            // The tip's lateral position: a line through the piece's detections (the
            // process's ridge), misreads dropped, read at the shallowest point's height.
            let yk = points[k].y;
            let Some((x, n)) = robust_line_at(piece, yk) else {
                start = i;
                continue;
            };
            let y = yk;
            tips.push(Tip {
                x,
                y,
                detections: n,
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
