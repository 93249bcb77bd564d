//! The lamina line on the coronal image: at each vertebra the left and right laminae show
//! as a bright pair beside the spinous process's shadow; the line through the pair tilts
//! with the vertebra, and the most tilted lines above and below each apex give an angle
//! closer to Cobb's than the spinous-process angle (rotation does not shorten it).

use super::coronal::Coronal;
use super::path::{MeasuredCurve, curves_of_angles};
use super::volume::Volume;
use serde::Serialize;

/// Where the laminae are looked for and what counts as one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LaminaParams {
    /// Closest lateral distance from the midline (m).
    pub inner_m: f64,
    /// Farthest lateral distance from the midline (m).
    pub outer_m: f64,
    /// Threshold as a fraction of the way from the band's median to its 98th percentile,
    /// over the rows within `window_m`.
    pub threshold: f64,
    /// Half-height of the rows the threshold is taken over (m).
    pub window_m: f64,
    /// Smallest bright blob that counts as a lamina (m²).
    pub min_area_m2: f64,
    /// Tallest blob that counts as one lamina (m); taller ones merge levels.
    pub max_height_m: f64,
    /// Largest cranial offset between the two laminae of a pair (m).
    pub max_pair_dy_m: f64,
}

impl Default for LaminaParams {
    fn default() -> Self {
        Self {
            inner_m: 0.0015,
            outer_m: 0.016,
            threshold: 0.35,
            window_m: 0.015,
            min_area_m2: 25e-6,
            max_height_m: 0.02,
            max_pair_dy_m: 0.009,
        }
    }
}

/// One vertebra's lamina pair.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LaminaPair {
    /// Left lamina centroid (m, init frame x, y), the image's left.
    pub left: [f64; 2],
    /// Right lamina centroid (m).
    pub right: [f64; 2],
    /// Tilt of the line from left to right (deg, positive when the right end is higher).
    pub tilt_deg: f64,
}

impl LaminaPair {
    /// Height of the pair's middle along the spine (m, init y).
    pub fn y(&self) -> f64 {
        0.5 * (self.left[1] + self.right[1])
    }
}

/// A bright connected blob: centroid (px), area (px), rows spanned.
#[derive(Clone, Copy, Debug)]
struct Blob {
    u: f64,
    v: f64,
    area: usize,
    rows: usize,
}

/// 4-connected blobs of `mask` (row-major, `w` wide).
fn blobs(mask: &[bool], w: usize) -> Vec<Blob> {
    let mut seen = vec![false; mask.len()];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..mask.len() {
        if !mask[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let (mut su, mut sv, mut n) = (0usize, 0usize, 0usize);
        let (mut vmin, mut vmax) = (usize::MAX, 0);
        while let Some(p) = stack.pop() {
            let (u, v) = (p % w, p / w);
            su += u;
            sv += v;
            n += 1;
            vmin = vmin.min(v);
            vmax = vmax.max(v);
            let mut push = |q: usize| {
                if mask[q] && !seen[q] {
                    seen[q] = true;
                    stack.push(q);
                }
            };
            if u > 0 {
                push(p - 1);
            }
            if u + 1 < w {
                push(p + 1);
            }
            if v > 0 {
                push(p - w);
            }
            if p + w < mask.len() {
                push(p + w);
            }
        }
        out.push(Blob {
            u: su as f64 / n as f64,
            v: sv as f64 / n as f64,
            area: n,
            rows: vmax - vmin + 1,
        });
    }
    out
}

/// Find the lamina pairs on `coronal` (projected from `volume`), beside the midline
/// `x_at(y)` (m, init frame; the smoothed spinous-process path). Caudal first.
pub fn lamina_pairs(
    coronal: &Coronal,
    volume: &Volume,
    x_at: impl Fn(f64) -> Option<f64>,
    p: &LaminaParams,
) -> Vec<LaminaPair> {
    let (w, h) = (coronal.width, coronal.height);
    let s = volume.spacing;
    let x_of = |u: f64| volume.origin[0] + u * s;
    let y_of = |v: f64| volume.origin[1] + (h as f64 - 1.0 - v) * s;
    // Signed lateral offset of every pixel from the midline (m), where the midline is known.
    let mids: Vec<Option<f64>> = (0..h).map(|v| x_at(y_of(v as f64))).collect();
    let in_band = |u: usize, v: usize| {
        mids[v].and_then(|m| {
            let d = x_of(u as f64) - m;
            (d.abs() >= p.inner_m && d.abs() <= p.outer_m).then_some(d)
        })
    };
    // A threshold per row from the band's histogram over the rows within `window_m`
    // (the echo's brightness changes with depth and tissue along the spine).
    let mut rows_hist = vec![[0u32; 256]; h];
    for (v, hist) in rows_hist.iter_mut().enumerate() {
        for u in 0..w {
            let px = coronal.pixels[v * w + u];
            if px > 0 && in_band(u, v).is_some() {
                hist[usize::from(px)] += 1;
            }
        }
    }
    let half = (p.window_m / s).round().max(1.0) as usize;
    let mut hist = [0u32; 256];
    for row in rows_hist.iter().take(half.min(h)) {
        hist.iter_mut().zip(row).for_each(|(a, b)| *a += b);
    }
    let quantile = |hist: &[u32; 256], n: u32, f: f64| -> f64 {
        let target = (f64::from(n) * f).ceil() as u32;
        let mut acc = 0;
        for (i, c) in hist.iter().enumerate() {
            acc += c;
            if acc >= target.max(1) {
                return i as f64;
            }
        }
        255.0
    };
    let mut threshold = vec![f64::INFINITY; h];
    for (v, t) in threshold.iter_mut().enumerate() {
        if v + half < h {
            hist.iter_mut()
                .zip(&rows_hist[v + half])
                .for_each(|(a, b)| *a += b);
        }
        if v > half {
            hist.iter_mut()
                .zip(&rows_hist[v - half - 1])
                .for_each(|(a, b)| *a -= b);
        }
        let n: u32 = hist.iter().sum();
        if n >= 100 {
            let (q50, q98) = (quantile(&hist, n, 0.5), quantile(&hist, n, 0.98));
            *t = q50 + p.threshold * (q98 - q50);
        }
    }
    let side_mask = |left: bool| -> Vec<bool> {
        (0..w * h)
            .map(|i| {
                let (u, v) = (i % w, i / w);
                f64::from(coronal.pixels[i]) > threshold[v]
                    && in_band(u, v).is_some_and(|d| (d < 0.0) == left)
            })
            .collect()
    };
    let keep =
        |b: &Blob| b.area as f64 * s * s >= p.min_area_m2 && b.rows as f64 * s <= p.max_height_m;
    let lefts: Vec<Blob> = blobs(&side_mask(true), w)
        .into_iter()
        .filter(keep)
        .collect();
    let rights: Vec<Blob> = blobs(&side_mask(false), w)
        .into_iter()
        .filter(keep)
        .collect();
    let nearest = |b: &Blob, others: &[Blob]| -> Option<usize> {
        others
            .iter()
            .enumerate()
            .min_by(|x, y| (x.1.v - b.v).abs().total_cmp(&(y.1.v - b.v).abs()))
            .map(|(i, _)| i)
    };
    let mut pairs: Vec<LaminaPair> = lefts
        .iter()
        .filter_map(|l| {
            let ri = nearest(l, &rights)?;
            let r = &rights[ri];
            // Mutual nearest neighbours only.
            let back = nearest(r, &lefts)?;
            if !std::ptr::eq(&lefts[back], l) || (r.v - l.v).abs() * s > p.max_pair_dy_m {
                return None;
            }
            let (lx, ly, rx, ry) = (x_of(l.u), y_of(l.v), x_of(r.u), y_of(r.v));
            Some(LaminaPair {
                left: [lx, ly],
                right: [rx, ry],
                tilt_deg: (ry - ly).atan2(rx - lx).to_degrees(),
            })
        })
        .collect();
    pairs.sort_by(|a, b| a.y().total_cmp(&b.y()));
    pairs
}

/// Curves measured on the lamina lines: a vertebra perpendicular to the spine's tangent at
/// angle `a` tilts by `-a`, so the negated tilts go through the same extremum search as
/// the path's tangent angle. A pair whose tilt jumps more than `spike_deg` from both
/// neighbours the same way is taken as a misread and dropped first.
pub fn lamina_curves(pairs: &[LaminaPair], min_deg: f64, spike_deg: f64) -> Vec<MeasuredCurve> {
    let t: Vec<(f64, f64)> = pairs.iter().map(|p| (p.y(), -p.tilt_deg)).collect();
    let kept: Vec<(f64, f64)> = (0..t.len())
        .filter(|&i| {
            if i == 0 || i + 1 == t.len() {
                return true;
            }
            let (a, b) = (t[i].1 - t[i - 1].1, t[i].1 - t[i + 1].1);
            !(a.abs() > spike_deg && b.abs() > spike_deg && a.signum() == b.signum())
        })
        .map(|i| t[i])
        .collect();
    if kept.len() < 3 {
        return Vec::new();
    }
    curves_of_angles(&kept, min_deg)
}

/// Whether lamina pairs cover `[lo, hi]` (m, init y) closely enough for an angle there:
/// no stretch longer than `max_gap_m` (ends included) without a pair, and at least three
/// pairs in it.
pub fn lamina_cover(pairs: &[LaminaPair], lo: f64, hi: f64, max_gap_m: f64) -> bool {
    let ys: Vec<f64> = pairs
        .iter()
        .map(LaminaPair::y)
        .filter(|y| *y >= lo - max_gap_m && *y <= hi + max_gap_m)
        .collect();
    let mut last = lo;
    for &y in &ys {
        if y - last > max_gap_m {
            return false;
        }
        last = last.max(y);
    }
    ys.len() >= 3 && hi - last <= max_gap_m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A coronal image of tilted lamina pairs beside a straight midline at x = 0.
    fn synthetic(tilts_deg: &[f64]) -> (Coronal, Volume) {
        let s = 0.0005;
        let vol = Volume::new(
            [-0.05, 0.0, 0.0],
            [0.05, 0.03 * tilts_deg.len() as f64, 0.01],
            s,
        );
        let (w, h) = (vol.dims[0], vol.dims[1]);
        let mut pixels = vec![90u8; w * h];
        for (n, t) in tilts_deg.iter().enumerate() {
            let yc = 0.015 + 0.03 * n as f64;
            let tan = t.to_radians().tan();
            for side in [-1.0, 1.0] {
                let xc = side * 0.009;
                let yc = yc + xc * tan;
                for v in 0..h {
                    for u in 0..w {
                        let (x, y) = (
                            vol.origin[0] + u as f64 * s,
                            vol.origin[1] + (h - 1 - v) as f64 * s,
                        );
                        if (x - xc).abs() < 0.005 && (y - yc).abs() < 0.004 {
                            pixels[v * w + u] = 175;
                        }
                    }
                }
            }
        }
        (
            Coronal {
                width: w,
                height: h,
                pixels,
            },
            vol,
        )
    }

    #[test]
    fn lamina_pairs_give_the_vertebral_tilt() {
        let tilts = [16.0, 12.0, 6.0, 0.0, -8.0, -14.0, -11.0];
        let (c, v) = synthetic(&tilts);
        let pairs = lamina_pairs(&c, &v, |_| Some(0.0), &LaminaParams::default());
        assert_eq!(pairs.len(), tilts.len(), "{pairs:?}");
        for (p, t) in pairs.iter().zip(tilts) {
            assert!((p.tilt_deg - t).abs() < 2.0, "{} vs {t}", p.tilt_deg);
        }
        let curves = lamina_curves(&pairs, 5.0, 12.0);
        assert_eq!(curves.len(), 1, "{curves:?}");
        assert!((curves[0].angle_deg - 30.0).abs() < 1.5, "{curves:?}");
        // An isolated misread does not make a curve of its own.
        let mut spiked = pairs.clone();
        spiked[3].tilt_deg = 25.0;
        assert_eq!(lamina_curves(&spiked, 5.0, 12.0), curves);
        // Pairs every 30 mm cover their span; a missing stretch does not.
        assert!(lamina_cover(&pairs, 0.02, 0.19, 0.045));
        let gappy: Vec<LaminaPair> = pairs
            .iter()
            .copied()
            .filter(|p| p.y() < 0.05 || p.y() > 0.15)
            .collect();
        assert!(!lamina_cover(&gappy, 0.02, 0.19, 0.045));
        assert!(
            !lamina_cover(&pairs, 0.02, 0.40, 0.045),
            "runs past the last pair"
        );
    }

    #[test]
    fn no_laminae_no_pairs() {
        let (mut c, v) = synthetic(&[0.0]);
        c.pixels.iter_mut().for_each(|p| *p = 90);
        assert!(lamina_pairs(&c, &v, |_| Some(0.0), &LaminaParams::default()).is_empty());
        assert!(lamina_curves(&[], 5.0, 12.0).is_empty());
    }
}
