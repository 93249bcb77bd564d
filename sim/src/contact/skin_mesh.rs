//! The back's skin as a triangle mesh (the same surface, extent and 2 mm grid the
//! renderer casts its beams into), queried for the skin over each sample of the probe
//! face: the triangle whose footprint in the patient's x-y plane holds the sample
//! (walked to from last step's, or from parry3d's nearest triangle), the skin's height
//! there on that triangle, and the smooth (vertex-interpolated) normal.
//!
//! The skin point lies straight over the sample (the patient's z, the axis the tissue
//! columns stand on), so the height is the mesh's piecewise-linear surface: continuous
//! across every edge. Projecting the sample onto one triangle's plane instead is not: a
//! sample pressed 20-26 mm into the tissue lands on planes that differ by the angle
//! between neighbouring faces, and the penetration jumped by tens of micrometres at each
//! edge it crossed (newtons where the tissue is stiff).

use crate::anatomy::BackSurface;
use nalgebra::{Point3, Vector3};
use parry3d::math::Vector as PVec;
use parry3d::query::PointQueryWithLocation;
use parry3d::shape::TriMesh;

/// The skin under one point: where it is, its outward normal, and the triangle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SkinPoint {
    /// The skin point under the query (patient frame).
    pub point: Point3<f64>,
    /// The outward normal there, interpolated from the vertices' normals.
    pub normal: Vector3<f64>,
    /// The triangle it lies on.
    pub triangle: u32,
}

/// The skin mesh and its vertex normals, in the patient frame.
pub struct SkinMesh {
    mesh: TriMesh,
    vertices: Vec<Point3<f64>>,
    triangles: Vec<[u32; 3]>,
    normals: Vec<Vector3<f64>>,
    /// Per triangle, the triangle across the edge opposite each vertex (none at the
    /// mesh's border).
    neighbours: Vec<[Option<u32>; 3]>,
}

/// Steps of the walk from one triangle toward the one under a point, at most (the probe
/// moves a fraction of a 2 mm cell per step; parry3d's start is near).
const MAX_WALK: usize = 256;

impl std::fmt::Debug for SkinMesh {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SkinMesh")
            .field("vertices", &self.vertices.len())
            .field("triangles", &self.triangles.len())
            .finish()
    }
}

/// Barycentric coordinates of `p` in the footprint of `(a, b, c)` on the x-y plane.
fn barycentric_xy(p: &Point3<f64>, a: &Point3<f64>, b: &Point3<f64>, c: &Point3<f64>) -> [f64; 3] {
    let (v0, v1, v2) = ((b - a).xy(), (c - a).xy(), (p - a).xy());
    let denom = v0.x * v1.y - v1.x * v0.y;
    if denom.abs() < 1e-30 {
        return [1.0, 0.0, 0.0];
    }
    let v = (v2.x * v1.y - v1.x * v2.y) / denom;
    let w = (v0.x * v2.y - v2.x * v0.y) / denom;
    [1.0 - v - w, v, w]
}

/// Per triangle, the triangle across the edge opposite each of its vertices.
fn neighbours_of(triangles: &[[u32; 3]]) -> Vec<[Option<u32>; 3]> {
    let mut by_edge = std::collections::HashMap::<(u32, u32), Vec<(u32, usize)>>::new();
    for (t, tri) in triangles.iter().enumerate() {
        for k in 0..3 {
            let (a, b) = (tri[(k + 1) % 3], tri[(k + 2) % 3]);
            by_edge
                .entry((a.min(b), a.max(b)))
                .or_default()
                .push((t as u32, k));
        }
    }
    let mut out = vec![[None; 3]; triangles.len()];
    for sharing in by_edge.values() {
        if let [(t0, k0), (t1, k1)] = sharing[..] {
            out[t0 as usize][k0] = Some(t1);
            out[t1 as usize][k1] = Some(t0);
        }
    }
    out
}

impl SkinMesh {
    /// The mesh of `back`'s skin; `None` if it is degenerate.
    pub fn new(back: &BackSurface) -> Option<Self> {
        let surface = back.surface_mesh();
        let vertices = surface.vertices.clone();
        let triangles = surface.triangles.clone();
        let mut normals = vec![Vector3::zeros(); vertices.len()];
        for t in &triangles {
            let [a, b, c] = t.map(|i| vertices[i as usize]);
            // Area-weighted, turned outward (posterior, +z).
            let mut n = (b - a).cross(&(c - a));
            if n.z < 0.0 {
                n = -n;
            }
            for &i in t {
                normals[i as usize] += n;
            }
        }
        for n in &mut normals {
            *n = n.try_normalize(1e-18).unwrap_or_else(Vector3::z);
        }
        let points: Vec<PVec> = vertices
            .iter()
            .map(|p| PVec::new(p.x as f32, p.y as f32, p.z as f32))
            .collect();
        let mesh = TriMesh::new(points, triangles.clone()).ok()?;
        let neighbours = neighbours_of(&triangles);
        Some(Self {
            mesh,
            vertices,
            triangles,
            normals,
            neighbours,
        })
    }

    /// The skin over `q` on `triangle`: its height there (on the triangle's plane, over
    /// its footprint; clamped to the triangle where `q` lies outside it) and the smooth
    /// normal; and `q`'s barycentric coordinates in the footprint (all >= 0 over it).
    fn on_triangle(&self, q: &Point3<f64>, triangle: u32) -> Option<(SkinPoint, [f64; 3])> {
        let t = self.triangles.get(triangle as usize)?;
        let [a, b, c] = t.map(|i| self.vertices[i as usize]);
        let w = barycentric_xy(q, &a, &b, &c);
        let wc = w.map(|x| x.max(0.0));
        let sum: f64 = wc.iter().sum();
        let wc = wc.map(|x| x / sum.max(1e-30));
        let z = a.z * wc[0] + b.z * wc[1] + c.z * wc[2];
        let normal = (self.normals[t[0] as usize] * wc[0]
            + self.normals[t[1] as usize] * wc[1]
            + self.normals[t[2] as usize] * wc[2])
            .try_normalize(1e-18)
            .unwrap_or_else(Vector3::z);
        Some((
            SkinPoint {
                point: Point3::new(q.x, q.y, z),
                normal,
                triangle,
            },
            w,
        ))
    }

    /// The skin straight over `q` (patient frame): found by walking from `cached`, the
    /// triangle found last time, or else from parry3d's nearest triangle, across the edge
    /// `q` lies beyond, to the triangle whose footprint holds it. Off the mesh, the
    /// border triangle's nearest point.
    pub fn under(&self, q: &Point3<f64>, cached: Option<u32>) -> Option<SkinPoint> {
        let mut triangle = match cached {
            Some(t) if (t as usize) < self.triangles.len() => t,
            _ => {
                let (_, (t, _)) = self.mesh.project_local_point_and_get_location(
                    PVec::new(q.x as f32, q.y as f32, q.z as f32),
                    false,
                );
                t
            }
        };
        let mut last = None;
        for _ in 0..MAX_WALK {
            let (p, w) = self.on_triangle(q, triangle)?;
            // Across the edge opposite the most negative coordinate.
            let (k, wk) = w
                .iter()
                .copied()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |m, (i, x)| if x < m.1 { (i, x) } else { m },
                );
            if wk >= -1e-12 {
                return Some(p);
            }
            last = Some(p);
            match self.neighbours[triangle as usize][k] {
                Some(next) => triangle = next,
                None => return Some(p),
            }
        }
        last
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::anatomy::Anatomy;
    use spinetwin_core::config::Patient;

    #[test]
    fn the_mesh_follows_the_skin_and_its_normals_are_smooth() {
        let a = Anatomy::generate(&Patient::default());
        let m = SkinMesh::new(&a.back).unwrap();
        let tip = a.vertebrae[6].sp_tip;
        let mut cached = None;
        let mut last: Option<Vector3<f64>> = None;
        for k in 0..400 {
            // Across the back, 5 mm above the skin, in 0.2 mm steps.
            let x = tip.x - 0.04 + k as f64 * 0.0002;
            let q = Point3::new(x, tip.y, a.back.skin_z(x, tip.y) + 0.005);
            let s = m.under(&q, cached).unwrap();
            cached = Some(s.triangle);
            // On the 2 mm grid the mesh lies within 0.1 mm of the analytic skin.
            let z = a.back.skin_z(s.point.x, s.point.y);
            assert!((s.point.z - z).abs() < 1e-4, "{x}: {} vs {z}", s.point.z);
            assert!(s.normal.z > 0.5);
            if let Some(n) = last {
                // No jump between neighbouring queries (a faceted normal jumps at edges).
                assert!(n.angle(&s.normal) < 0.02, "normal jumps at {x}");
            }
            last = Some(s.normal);
        }
    }

    /// A sample pressed 25 mm into the tissue and sliding over the back (diagonally, so it
    /// crosses every kind of edge) sees its penetration along the normal change smoothly:
    /// between 20 um steps by at most what the skin's slope allows, never a jump at an
    /// edge (projecting onto one triangle's plane jumped there).
    #[test]
    fn the_penetration_of_a_deeply_pressed_sample_is_continuous_across_edges() {
        let a = Anatomy::generate(&Patient::default());
        let m = SkinMesh::new(&a.back).unwrap();
        let tip = a.vertebrae[6].sp_tip;
        let mut cached = None;
        let mut last: Option<f64> = None;
        let (mut worst, mut crossed) = (0.0f64, 0usize);
        let step = 20e-6;
        for k in 0..3000 {
            let x = tip.x - 0.03 + k as f64 * step;
            let y = tip.y - 0.01 + k as f64 * step * 0.37;
            let q = Point3::new(x, y, a.back.skin_z(x, y) - 0.025);
            let s = m.under(&q, cached).unwrap();
            crossed += usize::from(cached.is_some_and(|c| c != s.triangle));
            cached = Some(s.triangle);
            let depth = (s.point - q).dot(&s.normal);
            assert!((0.020..0.030).contains(&depth), "{depth} at {x}, {y}");
            if let Some(d) = last {
                worst = worst.max((depth - d).abs());
            }
            last = Some(depth);
        }
        assert!(crossed > 30, "crossed {crossed} edges");
        // The skin rises at most about 1:1 here; 20 um of travel moves it by less than
        // that, and the normal's turn over 20 um changes the 25 mm column by far less.
        assert!(
            worst < 2.5e-6,
            "penetration jumped by {worst} m between steps"
        );
    }
}
