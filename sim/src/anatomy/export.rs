//! Writing an anatomy to disk: OBJ meshes (metres, patient frame) and `truth.json`.

use super::Anatomy;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// Writing the anatomy failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// An I/O error on a file.
    #[error("cannot write {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The error.
        #[source]
        source: std::io::Error,
    },
    /// The truth could not be serialised.
    #[error("cannot serialise truth: {0}")]
    Json(#[from] serde_json::Error),
}

fn write_file(
    path: &Path,
    f: impl FnOnce(&mut BufWriter<File>) -> std::io::Result<()>,
) -> Result<(), ExportError> {
    let io = |source| ExportError::Io {
        path: path.to_owned(),
        source,
    };
    let mut w = BufWriter::new(File::create(path).map_err(io)?);
    f(&mut w).and_then(|_| w.flush()).map_err(io)
}

/// Skin mesh half-width (m) and margins below S1 / above T1 (m), and grid step (m).
const SKIN_HALF_WIDTH: f64 = 0.17;
const SKIN_MARGIN: (f64, f64) = (0.12, 0.06);
const SKIN_STEP: f64 = 0.002;

/// The skin surface over the scanned region for display: the extent of `skin.obj` on a
/// 4 mm grid (patient frame).
pub fn skin_display_mesh(anatomy: &Anatomy) -> crate::mesh::TriMesh {
    anatomy
        .back
        .skin_mesh(SKIN_HALF_WIDTH, SKIN_MARGIN, 2.0 * SKIN_STEP)
}

/// Write `spine.obj` (one object per vertebra), `skin.obj`, `fat_muscle.obj` and
/// `truth.json` into `dir` (created if missing). Returns the files written.
pub fn write_anatomy(
    dir: &Path,
    anatomy: &Anatomy,
    scenario: &str,
) -> Result<Vec<PathBuf>, ExportError> {
    std::fs::create_dir_all(dir).map_err(|source| ExportError::Io {
        path: dir.to_owned(),
        source,
    })?;
    let spine = dir.join("spine.obj");
    write_file(&spine, |w| {
        writeln!(w, "# spinetwin vertebrae, {}", super::PATIENT_FRAME)?;
        let mut base = 0;
        for v in &anatomy.vertebrae {
            v.mesh.write_obj(w, &v.level.to_string(), base)?;
            base += v.mesh.vertices.len();
        }
        Ok(())
    })?;
    let skin = dir.join("skin.obj");
    let skin_mesh = anatomy
        .back
        .skin_mesh(SKIN_HALF_WIDTH, SKIN_MARGIN, SKIN_STEP);
    write_file(&skin, |w| skin_mesh.write_obj(w, "skin", 0))?;
    let fat = dir.join("fat_muscle.obj");
    let fat_mesh = anatomy
        .back
        .fat_muscle_mesh(SKIN_HALF_WIDTH, SKIN_MARGIN, SKIN_STEP);
    write_file(&fat, |w| fat_mesh.write_obj(w, "fat_muscle_boundary", 0))?;
    let truth = dir.join("truth.json");
    let doc = serde_json::json!({ "scenario": scenario, "truth": &anatomy.truth });
    let text = serde_json::to_string_pretty(&doc)?;
    write_file(&truth, |w| w.write_all(text.as_bytes()))?;
    Ok(vec![spine, skin, fat, truth])
}
