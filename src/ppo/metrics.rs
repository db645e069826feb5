//! The logged metrics of a run: one table of `(name, value)` pairs per iteration (PPO) or round
//! (distillation), whose first entry is `step`, written as a row of `metrics.csv` (the table's
//! names are its header) and as TensorBoard scalars, and summarised on the progress line. NaN
//! means "not measured this time": an empty CSV cell, no TensorBoard point, nothing on the line.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result, write_atomic};

/// One `metrics.csv` row of `fields`' values, comma-separated; NaN (not measured) is an empty
/// cell.
pub fn csv_row(fields: &[(&str, f64)]) -> String {
    fields
        .iter()
        .map(|(_, v)| {
            if v.is_nan() {
                String::new()
            } else {
                v.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// The progress line's summary of `fields`: each of `shown` (name, label) that was measured,
/// as `label value` with two decimals.
pub fn progress_message(fields: &[(&str, f64)], shown: &[(&str, &str)]) -> String {
    shown
        .iter()
        .filter_map(|&(name, label)| {
            let v = fields.iter().find(|(n, _)| *n == name)?.1;
            (!v.is_nan()).then(|| format!("{label} {v:.2}"))
        })
        .collect::<Vec<_>>()
        .join(" ")
}

/// Writes each table to `RUN_DIR/metrics.csv` and `RUN_DIR/tb/`.
pub struct MetricsWriter {
    csv: PathBuf,
    tb: tensorboard_rs::summary_writer::SummaryWriter,
}

impl MetricsWriter {
    /// Open the metrics of `run_dir` with these `columns`: `metrics.csv` is created with its
    /// header when absent and appended to when present (a resumed run, whose file
    /// [`crate::ppo::run_dir::repair_for_resume`] has already cut back to its checkpoint).
    ///
    /// # Errors
    /// I/O errors naming the file.
    pub fn open(run_dir: &Path, columns: &[&str]) -> Result<Self> {
        let csv = run_dir.join("metrics.csv");
        if !csv.exists() {
            write_atomic(&csv, format!("{}\n", columns.join(",")).as_bytes())?;
        }
        Ok(MetricsWriter {
            csv,
            tb: tensorboard_rs::summary_writer::SummaryWriter::new(run_dir.join("tb")),
        })
    }

    /// Append one table: a CSV row, and a TensorBoard scalar at step `fields[0]` for every
    /// other finite value.
    ///
    /// # Errors
    /// I/O errors naming `metrics.csv`.
    pub fn write(&mut self, fields: &[(&str, f64)]) -> Result<()> {
        let step = fields.first().map_or(0, |(_, s)| *s as usize);
        for (tag, v) in fields.iter().skip(1) {
            if v.is_finite() {
                self.tb.add_scalar(tag, *v as f32, step);
            }
        }
        self.tb.flush();
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&self.csv)
            .map_err(|e| Error::io(&self.csv, e))?;
        writeln!(f, "{}", csv_row(fields)).map_err(|e| Error::io(&self.csv, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The header is the table's names, each write one row in that order with NaN as an empty
    /// cell; reopening appends instead of rewriting.
    #[test]
    fn rows_follow_the_header_and_reopening_appends() {
        let dir = tempfile::tempdir().unwrap();
        let cols = ["step", "a/x", "b/y"];
        let mut w = MetricsWriter::open(dir.path(), &cols).unwrap();
        w.write(&[("step", 10.0), ("a/x", 0.5), ("b/y", f64::NAN)])
            .unwrap();
        drop(w);
        let mut w = MetricsWriter::open(dir.path(), &cols).unwrap();
        w.write(&[("step", 20.0), ("a/x", 1.25), ("b/y", 3.0)])
            .unwrap();
        let text = std::fs::read_to_string(dir.path().join("metrics.csv")).unwrap();
        assert_eq!(text, "step,a/x,b/y\n10,0.5,\n20,1.25,3\n");
        assert!(dir.path().join("tb").is_dir());
    }

    #[test]
    fn progress_shows_only_measured_values() {
        let f = [
            ("step", 1.0),
            ("rollout/visits_mean", 7.256),
            ("eval/visits_mean", f64::NAN),
        ];
        let shown = [
            ("rollout/visits_mean", "visits"),
            ("eval/visits_mean", "eval"),
        ];
        assert_eq!(progress_message(&f, &shown), "visits 7.26");
        let f = [
            ("step", 1.0),
            ("rollout/visits_mean", 7.0),
            ("eval/visits_mean", 8.0),
        ];
        assert_eq!(progress_message(&f, &shown), "visits 7.00 eval 8.00");
    }
}
