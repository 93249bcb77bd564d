//! `scan --out DIR`: the reconstruction outputs of a scan (volume, coronal images, path).

use anyhow::{Context, Result, bail};
use spinetwin_core::config::Scenario;
use spinetwin_core::reconstruction::{
    Compounding, CoronalPlane, LaminaParams, VolumeRecorder, coronal_projection, lamina_cover,
    lamina_curves, lamina_pairs, smooth_path,
};
use spinetwin_core::report::{LaminaMeasured, match_curves};
use spinetwin_core::scan_loop::{FrameRecord, ScanObserver};
use spinetwin_sim::scan::SimScanResult;
use std::io::Write;
use std::path::Path;
use std::time::Instant;

/// The volume the scan fills: its extent comes from the sweep (it grows as frames arrive
/// and is cropped to them at the end).
pub fn recorder(s: &Scenario, voxel: f64) -> VolumeRecorder {
    VolumeRecorder::new(
        voxel,
        spinetwin_core::probe::ProbeGeometry::from(&s.probe),
        crate::localizer_arg::wall,
    )
}

/// Smoothing of the path drawn on the coronal image (m).
const PATH_SIGMA: f64 = 0.017;

/// Maps heights along the scan's fitted coronal plane (where the curves are measured) to
/// the init frame's (where the volume lies), through the path points, which are in both.
struct PlaneToInit(Vec<(f64, f64)>);

impl PlaneToInit {
    fn of(path: &[spinetwin_core::reconstruction::PathPoint]) -> Self {
        let base: Vec<[f64; 3]> = path.iter().map(|p| p.base).collect();
        let lateral: Vec<[f64; 3]> = path.iter().map(|p| p.lateral_base).collect();
        let pairs = CoronalPlane::fit(&base, &lateral).map_or(Vec::new(), |plane| {
            path.iter()
                .map(|p| (plane.project(p.base).1, p.init[1]))
                .collect()
        });
        Self(pairs)
    }

    /// The init-frame height of the path point nearest to plane height `y`.
    fn init_y(&self, y: f64) -> f64 {
        self.0
            .iter()
            .min_by(|a, b| (a.0 - y).abs().total_cmp(&(b.0 - y).abs()))
            .map_or(y, |p| p.1)
    }
}

/// Smallest swing of the lamina tilts that counts as a curve (deg): larger than the
/// path's because each vertebra's tilt is read on its own, without smoothing.
const LAMINA_MIN_CURVE_DEG: f64 = 6.0;
/// A lamina tilt this far from both neighbours, the same way, is a misread (deg).
const LAMINA_SPIKE_DEG: f64 = 12.0;
/// Longest stretch of a curve without a visible lamina pair for its angle to count (m):
/// about two vertebrae.
const LAMINA_MAX_GAP_M: f64 = 0.045;

/// Writes `path.csv` as frames arrive.
pub struct PathCsv {
    out: std::io::BufWriter<std::fs::File>,
    index: usize,
    /// The first write error, reported at the end.
    pub error: Option<std::io::Error>,
}

impl PathCsv {
    /// Create `path.csv` in `dir`.
    pub fn create(dir: &Path) -> Result<Self> {
        let path = dir.join("path.csv");
        let mut out = std::io::BufWriter::new(
            std::fs::File::create(&path).with_context(|| format!("creating {}", path.display()))?,
        );
        writeln!(
            out,
            "frame,time_s,x_px_estimate,x_px_truth,confidence,region,x_m,y_m,z_m,qx,qy,qz,qw"
        )?;
        Ok(Self {
            out,
            index: 0,
            error: None,
        })
    }

    /// Flush, returning the first error.
    pub fn finish(mut self) -> Result<()> {
        if let Some(e) = self.error.take() {
            return Err(e).context("writing path.csv");
        }
        self.out.flush().context("writing path.csv")
    }
}

impl ScanObserver for PathCsv {
    fn on_frame(&mut self, f: &FrameRecord<'_>) {
        let truth = f
            .truth
            .and_then(|t| t.sp_px)
            .map_or(String::new(), |p| format!("{:.2}", p.0));
        let region = f
            .truth
            .and_then(|t| t.region)
            .map_or(String::new(), |r| format!("{r:?}").to_lowercase());
        let p = f.arm.base_from_tcp.translation.vector;
        let q = f.arm.base_from_tcp.rotation.coords;
        let r = writeln!(
            self.out,
            "{},{:.4},{:.2},{},{:.3},{},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
            self.index,
            f.frame.t,
            f.track.estimate_px,
            truth,
            f.detection.map_or(0.0, |d| d.confidence),
            region,
            p.x,
            p.y,
            p.z,
            q.x,
            q.y,
            q.z,
            q.w
        );
        if let Err(e) = r
            && self.error.is_none()
        {
            self.error = Some(e);
        }
        self.index += 1;
    }
}

/// Fill holes, write `volume.nrrd`, `coronal.png` and `coronal_measured.png`; print the
/// insertion rate and the time from the last frame to the coronal image. Returns the
/// annotated coronal image.
pub fn write(
    dir: &Path,
    rec: VolumeRecorder,
    result: &mut SimScanResult,
) -> Result<image::RgbImage> {
    let t0 = Instant::now();
    let insert_seconds = rec.insert_seconds;
    let Some(mut volume) = rec.finish() else {
        bail!(
            "no frame reached the volume: the scan never climbed, so there is nothing to reconstruct"
        );
    };
    let filled = volume.fill_holes(4);
    let vol = &volume;
    let nrrd = dir.join("volume.nrrd");
    let mut f = std::io::BufWriter::new(
        std::fs::File::create(&nrrd).with_context(|| format!("creating {}", nrrd.display()))?,
    );
    vol.write_nrrd(&mut f, Compounding::Mean)?;
    f.flush()?;
    // The slab follows the spinous processes' depth along the spine.
    let depth_pts: Vec<(f64, f64)> = result.path.iter().map(|p| (p.init[2], p.init[1])).collect();
    let depth = smooth_path(&depth_pts, 0.001, 0.01);
    let depth_at = |y: f64| {
        depth
            .iter()
            .min_by(|a, b| (a.0 - y).abs().total_cmp(&(b.0 - y).abs()))
            .map(|p| p.1)
    };
    let coronal = coronal_projection(vol, depth_at, 0.002, 0.022);
    let gray = image::GrayImage::from_raw(
        coronal.width as u32,
        coronal.height as u32,
        coronal.pixels.clone(),
    )
    .context("coronal image size")?;
    gray.save(dir.join("coronal.png"))
        .context("writing coronal.png")?;
    // The measured path and the most tilted points of each curve, drawn over a copy.
    let mut rgb = image::DynamicImage::ImageLuma8(gray).to_rgb8();
    let xy: Vec<(f64, f64)> = result.path.iter().map(|p| (p.init[0], p.init[1])).collect();
    let smooth = smooth_path(&xy, 0.001, PATH_SIGMA);
    for (y, x) in &smooth {
        if let Some((u, v)) = coronal.pixel_of(vol, *x, *y) {
            for du in 0..2 {
                rgb.put_pixel(
                    (u + du).min(coronal.width - 1) as u32,
                    v as u32,
                    image::Rgb([255, 40, 40]),
                );
            }
        }
    }
    // The lamina lines, drawn in yellow, and the angle they give.
    let x_at = |y: f64| {
        smooth
            .iter()
            .min_by(|a, b| (a.0 - y).abs().total_cmp(&(b.0 - y).abs()))
            .filter(|p| (p.0 - y).abs() < 0.002)
            .map(|p| p.1)
    };
    let pairs = lamina_pairs(&coronal, vol, x_at, &LaminaParams::default());
    for p in &pairs {
        for k in 0..=40 {
            let f = f64::from(k) / 40.0;
            let (x, y) = (
                p.left[0] + f * (p.right[0] - p.left[0]),
                p.left[1] + f * (p.right[1] - p.left[1]),
            );
            if let Some((u, v)) = coronal.pixel_of(vol, x, y) {
                rgb.put_pixel(u as u32, v as u32, image::Rgb([250, 220, 30]));
            }
        }
    }
    let curves = lamina_curves(&pairs, LAMINA_MIN_CURVE_DEG, LAMINA_SPIKE_DEG);
    if let Some(m) = result.report.measured.as_mut() {
        // Where truth is known its curves, else the curves found on the path, are where
        // an angle is wanted; an angle is given only where the laminae cover the curve.
        let to_init = PlaneToInit::of(&result.path);
        let ranges: Vec<[f64; 2]> = if m.truth_curve_y_m.is_empty() {
            m.curves
                .iter()
                .map(|c| {
                    [
                        to_init.init_y(c.curve.y_lower),
                        to_init.init_y(c.curve.y_upper),
                    ]
                })
                .collect()
        } else {
            m.truth_curve_y_m
                .iter()
                .map(|r| [to_init.init_y(r[0]), to_init.init_y(r[1])])
                .collect()
        };
        let angle_deg: Vec<Option<f64>> = match_curves(&curves, &ranges)
            .into_iter()
            .zip(&ranges)
            .map(|(a, r)| a.filter(|_| lamina_cover(&pairs, r[0], r[1], LAMINA_MAX_GAP_M)))
            .collect();
        let error_vs_cobb_deg = result.report.truth.as_ref().map(|t| {
            angle_deg
                .iter()
                .zip(&t.cobb_deg)
                .map(|(a, c)| a.map(|a| a - c))
                .collect()
        });
        m.lamina = Some(LaminaMeasured {
            pairs: pairs.len(),
            curves,
            angle_deg,
            error_vs_cobb_deg,
        });
    }
    if let Some(m) = &result.report.measured {
        let to_init = PlaneToInit::of(&result.path);
        for c in &m.curves {
            for y in [
                to_init.init_y(c.curve.y_lower),
                to_init.init_y(c.curve.y_upper),
            ] {
                if let Some((_, v)) = coronal.pixel_of(vol, 0.0, y) {
                    for u in 0..coronal.width {
                        rgb.put_pixel(u as u32, v as u32, image::Rgb([40, 220, 40]));
                    }
                }
            }
        }
    }
    rgb.save(dir.join("coronal_measured.png"))
        .context("writing coronal_measured.png")?;
    let insertion = vol.frames as f64 / insert_seconds.max(1e-9);
    outln!(
        "  reconstruction: {} frames inserted at {:.0} frames/s, {} holes filled; last frame to coronal image {:.2} s",
        vol.frames,
        insertion,
        filled,
        t0.elapsed().as_secs_f64()
    );
    Ok(rgb)
}
