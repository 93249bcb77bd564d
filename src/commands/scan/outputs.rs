//! Where a scan writes, checked before anything moves: no two outputs (nor an output and
//! the recording being replayed) name the same file, an output that exists is replaced
//! only with `--force` (the default report, `out/scan/report.json`, is replaced on each
//! run), and every output's folder takes a file. Reports are written atomically: a
//! temporary file beside the target, synced, then renamed over it.

use super::args::{DEFAULT_REPORT, ScanArgs};
use anyhow::{Context, Result, bail};
use std::io::Write;
use std::path::{Component, Path, PathBuf};

/// The files `--out DIR` writes.
pub const OUT_FILES: [&str; 5] = [
    "report.json",
    "volume.nrrd",
    "coronal.png",
    "coronal_measured.png",
    "path.csv",
];

/// `p` made absolute and lexically normal (`.` and `..` resolved), so two spellings of
/// one file compare equal.
fn normal(p: &Path) -> PathBuf {
    let abs = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

/// The outputs `args` asks for: (the option that names it, the path, whether it may be
/// replaced without `--force`).
fn outputs(args: &ScanArgs) -> Vec<(String, PathBuf, bool)> {
    let mut v = Vec::new();
    match &args.out {
        Some(dir) => {
            for f in OUT_FILES {
                v.push((format!("--out ({f})"), dir.join(f), false));
            }
        }
        None => {
            let default = args.report == Path::new(DEFAULT_REPORT);
            v.push(("--report".to_owned(), args.report.clone(), default));
        }
    }
    for (name, p) in [
        ("--record", &args.record),
        ("--trace", &args.trace),
        ("--rrd", &args.rrd),
    ] {
        if let Some(p) = p {
            v.push((name.to_owned(), p.clone(), false));
        }
    }
    v
}

/// Check every output before the scan starts: clashes, files that exist, folders that
/// take no file. Folders are created as needed.
pub fn check(args: &ScanArgs) -> Result<()> {
    let outs = outputs(args);
    let inputs = [
        ("--recording", &args.recording),
        ("--scenario", &args.scenario),
    ];
    for (i, (a, pa, _)) in outs.iter().enumerate() {
        for (b, pb, _) in &outs[i + 1..] {
            if normal(pa) == normal(pb) {
                bail!(
                    "{a} and {b} both name {}: one would replace the other; nothing was written",
                    pa.display()
                );
            }
        }
        for (b, pb) in inputs {
            if pb.as_ref().is_some_and(|pb| normal(pa) == normal(pb)) {
                bail!(
                    "{a} names {}, the file {b} reads: it would be replaced; nothing was written",
                    pa.display()
                );
            }
        }
    }
    if !args.force {
        for (name, p, replaceable) in &outs {
            if !replaceable && p.exists() {
                bail!(
                    "{name}: {} exists (an earlier scan?); pass --force to replace it, or name another file; nothing was written",
                    p.display()
                );
            }
        }
    }
    for (name, p, _) in &outs {
        let dir = match p.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&dir)
            .with_context(|| format!("{name}: creating {}", dir.display()))?;
        let probe = dir.join(format!(".spinetwin-write-check-{}", std::process::id()));
        std::fs::File::create(&probe)
            .and_then(|mut f| f.write_all(b"x"))
            .with_context(|| format!("{name}: {} takes no file", dir.display()))?;
        let _ = std::fs::remove_file(&probe);
    }
    Ok(())
}

/// Write `bytes` to `path` atomically: a temporary file in the same folder, synced,
/// renamed over `path`, and the folder synced; a crash leaves the old file or the new
/// one, never a part.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let name = path
        .file_name()
        .map_or_else(|| "output".into(), |n| n.to_string_lossy().into_owned());
    let tmp = dir.join(format!(".{name}.tmp-{}", std::process::id()));
    let written = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        // The rename itself reaches the disk with the folder.
        if let Ok(d) = std::fs::File::open(&dir) {
            let _ = d.sync_all();
        }
        Ok(())
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written.with_context(|| format!("writing {}", path.display()))
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]
    use super::*;

    #[test]
    fn spellings_of_one_file_compare_equal_and_writes_replace_whole() {
        assert_eq!(
            normal(Path::new("a/./b/../c.json")),
            normal(Path::new("a/c.json"))
        );
        let dir = std::env::temp_dir().join(format!("spinetwin-atomic-{}", std::process::id()));
        let p = dir.join("r.json");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1, "no temporary file left");
        std::fs::remove_dir_all(&dir).ok();
    }
}
