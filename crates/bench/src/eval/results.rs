//! Per-pair results as JSON lines, appended as pairs finish, and read back on a re-run so
//! that finished pairs are skipped.
//!
//! Each line is `{"run": <fingerprint>, "result": <PairResult>}`; the fingerprint names every
//! setting that changes a result, so lines of another configuration in the same file are
//! ignored, not mixed in. A line cut by an interruption does not parse and is ignored too.

use std::collections::HashMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::error::ResultExt as _;
use crate::report::PairResult;

#[derive(serde::Serialize, serde::Deserialize)]
struct Line {
    run: String,
    result: PairResult,
}

/// Finished results by `(scene, pair_id)`.
pub type Finished = HashMap<(String, String), PairResult>;

/// The results already in `path` for the run `fingerprint`, by `(scene, pair_id)`, and the
/// number of lines ignored (another run, or unreadable).
///
/// # Errors
/// If the file exists but cannot be read.
pub fn read_finished(path: &Path, fingerprint: &str) -> crate::Result<(Finished, usize)> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((HashMap::new(), 0)),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let mut done = HashMap::new();
    let mut ignored = 0;
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        match serde_json::from_str::<Line>(line) {
            Ok(l) if l.run == fingerprint => {
                done.insert((l.result.scene.clone(), l.result.pair_id.clone()), l.result);
            }
            _ => ignored += 1,
        }
    }
    Ok((done, ignored))
}

/// The results of the most recent run in `path` (the fingerprint of its last readable line),
/// one per `(scene, pair_id)`, in file order: how another method's run is read back for the
/// comparison plots. Empty for a missing file or one with no readable line.
///
/// # Errors
/// If the file exists but cannot be read.
pub fn read_latest_run(path: &Path) -> crate::Result<Vec<PairResult>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let lines: Vec<Line> = text.lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    let Some(latest) = lines.last().map(|l| l.run.clone()) else { return Ok(Vec::new()) };
    let mut seen = std::collections::HashSet::new();
    Ok(lines
        .into_iter()
        .filter(|l| l.run == latest)
        .filter(|l| seen.insert((l.result.scene.clone(), l.result.pair_id.clone())))
        .map(|l| l.result)
        .collect())
}

/// Appends results to a JSON-lines file, one flushed line per pair, from any thread.
#[derive(Debug)]
pub struct ResultWriter {
    path: PathBuf,
    fingerprint: String,
    file: Mutex<std::fs::File>,
}

/// Writes `results` as the lines of the run `fingerprint` to `path`, replacing that run's
/// lines there and keeping every other run's (through a temporary file, so an interrupted
/// write leaves the old file).
///
/// # Errors
/// If the file cannot be read or written.
pub fn write_all(path: &Path, fingerprint: &str, results: &[PairResult]) -> crate::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let mut text = String::new();
    match std::fs::read_to_string(path) {
        Ok(old) => {
            for line in old.lines() {
                let of_this_run =
                    serde_json::from_str::<Line>(line).is_ok_and(|l| l.run == fingerprint);
                if !of_this_run && !line.trim().is_empty() {
                    text += line;
                    text.push('\n');
                }
            }
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    }
    for result in results {
        let line = Line { run: fingerprint.to_owned(), result: result.clone() };
        text += &serde_json::to_string(&line)?;
        text.push('\n');
    }
    let tmp = path.with_extension("jsonl.tmp");
    std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("renaming to {}", path.display()))?;
    Ok(())
}

impl ResultWriter {
    /// Opens `path` for appending (creating it and its folder), first ending a line an
    /// interruption left unfinished.
    ///
    /// # Errors
    /// If the file cannot be opened.
    pub fn open(path: &Path, fingerprint: &str) -> crate::Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        let unfinished =
            std::fs::read(path).ok().is_some_and(|b| !b.is_empty() && !b.ends_with(b"\n"));
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(path)
            .with_context(|| format!("opening {}", path.display()))?;
        if unfinished {
            file.write_all(b"\n").with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(Self {
            path: path.to_path_buf(),
            fingerprint: fingerprint.to_owned(),
            file: Mutex::new(file),
        })
    }

    /// Appends one result.
    ///
    /// # Errors
    /// If it cannot be serialised or written.
    pub fn append(&self, result: &PairResult) -> crate::Result<()> {
        let line =
            serde_json::to_string(&Line { run: self.fingerprint.clone(), result: result.clone() })?;
        let mut file =
            self.file.lock().map_err(|_| crate::Error::Eval("result writer poisoned".into()))?;
        writeln!(file, "{line}").with_context(|| format!("writing {}", self.path.display()))?;
        file.flush().with_context(|| format!("writing {}", self.path.display()))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::metrics::StageTimes;

    use super::*;

    fn result(pair_id: &str) -> PairResult {
        PairResult {
            scene: "s".into(),
            pair_id: pair_id.into(),
            src: "1".into(),
            tgt: "0".into(),
            consecutive: true,
            voxel_m: 0.025,
            n_src: 1,
            n_tgt: 1,
            fmr_matches: 1,
            fmr_inliers: 1,
            inlier_ratio: 1.0,
            n_correspondences: 1,
            n_correspondence_inliers: None,
            n_inliers: 1,
            valid: true,
            t_tgt_from_src: [
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
                [0.0; 4],
            ],
            rre_deg: 0.0,
            rte_m: 0.0,
            success: true,
            sre: 0.0,
            rr_error: Some(0.01),
            times: StageTimes::default(),
            cached_descriptors: false,
            seen_in_training: false,
            verified: Vec::new(),
        }
    }

    /// An interrupted run leaves a cut last line: it is ignored on reading, the next append
    /// starts a fresh line, and lines of another run are not mixed in.
    #[test]
    fn resumes_past_a_cut_line_and_other_runs() {
        let dir = std::env::temp_dir().join(format!("msreg-results-test-{}", std::process::id()));
        let path = dir.join("r.jsonl");
        let _ = std::fs::remove_dir_all(&dir);
        ResultWriter::open(&path, "run a").unwrap().append(&result("1")).unwrap();
        ResultWriter::open(&path, "run b").unwrap().append(&result("2")).unwrap();
        let mut text = std::fs::read_to_string(&path).unwrap();
        text.push_str("{\"run\":\"run a\",\"result\":{\"scene\":\"s\",\"pa");
        std::fs::write(&path, text).unwrap();
        let (done, ignored) = read_finished(&path, "run a").unwrap();
        assert_eq!((done.len(), ignored), (1, 2));
        assert_eq!(done[&("s".to_owned(), "1".to_owned())], result("1"));
        ResultWriter::open(&path, "run a").unwrap().append(&result("3")).unwrap();
        let (done, ignored) = read_finished(&path, "run a").unwrap();
        assert_eq!((done.len(), ignored), (2, 2));
        assert!(read_finished(&dir.join("absent.jsonl"), "run a").unwrap().0.is_empty());
        // The latest run is "run a" (last line), its pairs once each, in file order.
        ResultWriter::open(&path, "run a").unwrap().append(&result("1")).unwrap();
        let latest: Vec<String> =
            read_latest_run(&path).unwrap().into_iter().map(|r| r.pair_id).collect();
        assert_eq!(latest, ["1", "3"]);
        assert!(read_latest_run(&dir.join("absent.jsonl")).unwrap().is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
