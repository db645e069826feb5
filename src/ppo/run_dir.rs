//! A training run's directory: who may write it, what a fresh run or a resume may find there,
//! and how a resume puts the logs back in step with the checkpoint after a crash.
//!
//! - [`RunLock`]: an advisory lock on `RUN/.lock` (the standard library's `File::try_lock`,
//!   flock on Unix, `LockFileEx` on Windows) held for the whole training; a second trainer is
//!   refused with the holder's PID. The OS drops the lock when the process dies, even by SIGKILL.
//! - [`check_fresh`]: a fresh run refuses a directory that holds anything, unless told to
//!   overwrite it.
//! - [`check_resume`]: a resume may change only [`RESUMABLE`] settings.
//! - [`repair_for_resume`]: removes the temporary files a killed run left, cuts `metrics.csv`
//!   back to the checkpoint's step and rebuilds the TensorBoard log from it, so a killed and
//!   resumed run logs exactly what an uninterrupted one does.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::path::{Path, PathBuf};

use crate::error::{Error, Result, write_atomic};
use crate::ppo::config::TrainConfig;

/// The lock file inside a run directory.
pub const LOCK_FILE: &str = ".lock";

/// Settings a resumed run may change: they say how long to go on and where the run lives, never
/// what the checkpoint holds.
pub const RESUMABLE: [&str; 2] = ["total_steps", "run_dir"];

/// An exclusive advisory lock on a run directory, released on drop (or when the process dies).
#[derive(Debug)]
pub struct RunLock {
    _file: File,
    path: PathBuf,
}

impl RunLock {
    /// Create `dir` if needed and lock it for this process.
    ///
    /// # Errors
    /// [`Error::Other`] naming the holder's PID when another process holds the lock;
    /// [`Error::Io`] when the directory or lock file cannot be created.
    pub fn acquire(dir: &Path) -> Result<RunLock> {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| Error::io(&path, e))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.read_to_string(&mut holder);
                let holder = holder.trim();
                return Err(Error::Other(format!(
                    "run directory {} is in use by another training (PID {}); wait for it to \
                     end or choose another --run-dir",
                    dir.display(),
                    if holder.is_empty() { "unknown" } else { holder }
                )));
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(Error::io(&path, e)),
        }
        file.set_len(0).map_err(|e| Error::io(&path, e))?;
        file.rewind().map_err(|e| Error::io(&path, e))?;
        writeln!(file, "{}", std::process::id()).map_err(|e| Error::io(&path, e))?;
        file.flush().map_err(|e| Error::io(&path, e))?;
        Ok(RunLock { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Entries of `dir` other than the lock file (none when `dir` does not exist).
fn contents(dir: &Path) -> Result<Vec<PathBuf>> {
    if !dir.exists() {
        return Ok(vec![]);
    }
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let e = e.map_err(|e| Error::io(dir, e))?;
        if e.file_name() != LOCK_FILE {
            out.push(e.path());
        }
    }
    out.sort();
    Ok(out)
}

/// A fresh run may start in `dir` only if it is empty (or missing); with `overwrite` its
/// contents are deleted first. Call with the [`RunLock`] held.
///
/// # Errors
/// [`Error::Other`] naming the directory and what it holds, with the `--resume` / `--overwrite`
/// hint; I/O errors while deleting.
pub fn check_fresh(dir: &Path, overwrite: bool) -> Result<()> {
    let found = contents(dir)?;
    if found.is_empty() {
        return Ok(());
    }
    if !overwrite {
        let names: Vec<String> = found
            .iter()
            .take(6)
            .filter_map(|p| p.file_name().map(|s| s.to_string_lossy().into_owned()))
            .collect();
        return Err(Error::Other(format!(
            "run directory {} is not empty ({}{}); continue it with --resume {0}, delete it \
             with --overwrite, or choose another --run-dir",
            dir.display(),
            names.join(", "),
            if found.len() > 6 { ", …" } else { "" }
        )));
    }
    found.iter().try_for_each(|p| remove_entry(p))
}

/// Delete a file or a whole directory.
fn remove_entry(p: &Path) -> Result<()> {
    let r = if p.is_dir() {
        std::fs::remove_dir_all(p)
    } else {
        std::fs::remove_file(p)
    };
    r.map_err(|e| Error::io(p, e))
}

/// The settings that differ between two configs: (dotted path, description with both values).
fn differences(run: &toml::Value, given: &toml::Value, at: &str, out: &mut Vec<(String, String)>) {
    match (run, given) {
        (toml::Value::Table(a), toml::Value::Table(b)) => {
            let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                let path = if at.is_empty() {
                    k.clone()
                } else {
                    format!("{at}.{k}")
                };
                match (a.get(k), b.get(k)) {
                    (Some(x), Some(y)) => differences(x, y, &path, out),
                    (x, y) => {
                        let text = format!(
                            "`{path}` ({} in the run, {} given)",
                            x.map_or("unset".into(), |v| v.to_string()),
                            y.map_or("unset".into(), |v| v.to_string())
                        );
                        out.push((path, text));
                    }
                }
            }
        }
        (a, b) if a != b => out.push((
            at.to_string(),
            format!("`{at}` ({a} in the run, {b} given)"),
        )),
        _ => {}
    }
}

/// A resume of the run whose `config.toml` says `run` with settings `given` may change only
/// [`RESUMABLE`] ones.
///
/// # Errors
/// [`Error::Config`] naming every other setting that differs, with both values.
pub fn check_resume(run: &TrainConfig, given: &TrainConfig) -> Result<()> {
    let as_value = |c: &TrainConfig| {
        let mut v = toml::Value::try_from(c).map_err(|e| Error::Other(e.to_string()))?;
        if let toml::Value::Table(t) = &mut v {
            for k in RESUMABLE {
                t.remove(k);
            }
        }
        Ok::<_, Error>(v)
    };
    let mut diffs = Vec::new();
    differences(&as_value(run)?, &as_value(given)?, "", &mut diffs);
    let Some((field, _)) = diffs.first() else {
        return Ok(());
    };
    let texts: Vec<&str> = diffs.iter().map(|(_, t)| t.as_str()).collect();
    Err(Error::config(
        field.clone(),
        format!(
            "a resumed run can change only {}; it differs in {}. Nothing in the run directory \
             was changed",
            RESUMABLE.join(" and "),
            texts.join(", ")
        ),
    ))
}

/// Undo what a crash left behind before a resume from the checkpoint at `step`: delete the
/// temporary files and directories of interrupted atomic writes, cut `metrics.csv` back to the
/// rows of steps `<= step` (dropping a half-written last line), and rebuild the TensorBoard log
/// from those rows when rows were cut (its event files cannot be cut in place).
///
/// # Errors
/// I/O errors naming the file.
pub fn repair_for_resume(dir: &Path, step: u64, log_columns: &[&str]) -> Result<()> {
    for p in contents(dir)? {
        let name = p.file_name().map(|s| s.to_string_lossy().into_owned());
        let name = name.unwrap_or_default();
        if name.starts_with('.') && (name.contains(".tmp") || name.contains(".old-")) {
            remove_entry(&p)?;
        }
    }
    let csv = dir.join("metrics.csv");
    if !csv.exists() {
        return Ok(());
    }
    let text = std::fs::read_to_string(&csv).map_err(|e| Error::io(&csv, e))?;
    let mut kept = String::new();
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut cut = false;
    for (i, line) in text.split_inclusive('\n').enumerate() {
        if !line.ends_with('\n') {
            cut = true; // half-written by a killed run
            continue;
        }
        if i == 0 {
            kept.push_str(line);
            continue;
        }
        let first = line.split(',').next().unwrap_or("");
        match first.trim().parse::<f64>() {
            Ok(s) if s <= step as f64 => {
                kept.push_str(line);
                rows.push(
                    line.trim_end()
                        .split(',')
                        .map(|x| x.parse().unwrap_or(f64::NAN))
                        .collect(),
                );
            }
            _ => cut = true,
        }
    }
    if !cut {
        return Ok(());
    }
    write_atomic(&csv, kept.as_bytes())?;
    let tb = dir.join("tb");
    if tb.exists() {
        std::fs::remove_dir_all(&tb).map_err(|e| Error::io(&tb, e))?;
        let mut w = tensorboard_rs::summary_writer::SummaryWriter::new(&tb);
        for r in &rows {
            let s = r.first().copied().unwrap_or(0.0) as usize;
            for (c, v) in log_columns.iter().zip(r).skip(1) {
                if v.is_finite() {
                    w.add_scalar(c, *v as f32, s);
                }
            }
        }
        w.flush();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_names_the_holder_and_the_first_is_released_on_drop() {
        let d = tempfile::tempdir().unwrap();
        let lock = RunLock::acquire(d.path()).unwrap();
        let e = RunLock::acquire(d.path()).unwrap_err().to_string();
        assert!(e.contains(&format!("PID {}", std::process::id())), "{e}");
        drop(lock);
        RunLock::acquire(d.path()).unwrap();
    }

    #[test]
    fn fresh_runs_refuse_a_non_empty_directory_unless_overwriting() {
        let d = tempfile::tempdir().unwrap();
        let _lock = RunLock::acquire(d.path()).unwrap();
        check_fresh(d.path(), false).unwrap(); // only the lock file
        std::fs::create_dir(d.path().join("best")).unwrap();
        std::fs::write(d.path().join("metrics.csv"), "step\n").unwrap();
        let e = check_fresh(d.path(), false).unwrap_err().to_string();
        assert!(e.contains("best") && e.contains("--overwrite"), "{e}");
        assert!(d.path().join("best").exists(), "nothing deleted on refusal");
        check_fresh(d.path(), true).unwrap();
        assert_eq!(contents(d.path()).unwrap(), Vec::<PathBuf>::new());
        assert!(d.path().join(LOCK_FILE).exists());
    }

    #[test]
    fn resume_refuses_every_setting_but_total_steps_and_names_it() {
        let run = TrainConfig::default();
        let mut given = run.clone();
        given.total_steps *= 2;
        given.run_dir = "elsewhere".into();
        check_resume(&run, &given).unwrap();
        let mut given = run.clone();
        given.ppo.learning_rate = 1e-3;
        let e = check_resume(&run, &given).unwrap_err();
        assert!(
            matches!(&e, Error::Config { field, .. } if field == "ppo.learning_rate"),
            "{e}"
        );
        let mut given = run.clone();
        given.policy.kind = crate::ppo::PolicyKind::Objectwise;
        given.env.n_debris = 20;
        let e = check_resume(&run, &given).unwrap_err().to_string();
        assert!(
            e.contains("policy.kind") && e.contains("env.n_debris"),
            "{e}"
        );
    }

    #[test]
    fn repair_cuts_metrics_to_the_checkpoint_and_removes_temporaries() {
        let d = tempfile::tempdir().unwrap();
        let cols = ["step", "a", "b"];
        std::fs::write(
            d.path().join("metrics.csv"),
            "step,a,b\n64,1,2\n128,3,\n192,5,6\n256,7",
        )
        .unwrap();
        std::fs::create_dir(d.path().join(".latest.tmp-123")).unwrap();
        std::fs::write(d.path().join(".config.toml.tmp99"), "x").unwrap();
        std::fs::create_dir(d.path().join("latest")).unwrap();
        repair_for_resume(d.path(), 128, &cols).unwrap();
        assert_eq!(
            std::fs::read_to_string(d.path().join("metrics.csv")).unwrap(),
            "step,a,b\n64,1,2\n128,3,\n"
        );
        let left: Vec<_> = contents(d.path()).unwrap();
        assert_eq!(
            left,
            vec![d.path().join("latest"), d.path().join("metrics.csv")]
        );
    }
}
