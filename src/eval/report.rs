//! Summaries, the study's table, and the CSV / JSON files of an evaluation.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result, write_atomic};
use crate::eval::{CaseResult, TraceRow};

/// Statistics of one (scenario, planner) cell.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SummaryRow {
    /// Scenario name.
    pub scenario: String,
    /// Planner label.
    pub planner: String,
    /// Number of cases.
    pub cases: usize,
    /// Fewest debris visited.
    pub visits_min: usize,
    /// Most debris visited.
    pub visits_max: usize,
    /// Mean debris visited.
    pub visits_mean: f64,
    /// Population standard deviation of debris visited (ddof = 0, as numpy's default).
    pub visits_std: f64,
    /// Mean refuels.
    pub refuels_mean: f64,
    /// Mean Δv used, m/s.
    pub dv_used_mean_m_s: f64,
    /// Mean mission time used, h.
    pub time_used_mean_h: f64,
    /// Mean wall seconds per case.
    pub seconds_mean: f64,
    /// Median wall seconds per case.
    pub seconds_median: f64,
    /// Cases where the planner played a masked action (must be 0).
    pub invalid_actions: usize,
    /// Mean per-case shortfall in visits against the best-known plans (when given).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gap_visits: Option<f64>,
    /// The same shortfall as a mean percentage of the best-known visits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gap_pct: Option<f64>,
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Items in order of first appearance.
pub fn first_seen<'a>(it: impl Iterator<Item = &'a str>) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for s in it {
        if !v.iter().any(|x| x == s) {
            v.push(s.to_string());
        }
    }
    v
}

/// One row per (scenario, planner), scenarios and planners in order of first appearance.
pub fn summarize(results: &[CaseResult]) -> Vec<SummaryRow> {
    let scen = first_seen(results.iter().map(|r| r.scenario.as_str()));
    let plan = first_seen(results.iter().map(|r| r.planner.as_str()));
    let mut rows = Vec::new();
    for s in &scen {
        for p in &plan {
            let cell: Vec<&CaseResult> = results
                .iter()
                .filter(|r| &r.scenario == s && &r.planner == p)
                .collect();
            if cell.is_empty() {
                continue;
            }
            let n = cell.len() as f64;
            let mean = |f: &dyn Fn(&CaseResult) -> f64| cell.iter().map(|r| f(r)).sum::<f64>() / n;
            let vm = mean(&|r| r.visits as f64);
            let var = mean(&|r| (r.visits as f64 - vm).powi(2));
            rows.push(SummaryRow {
                scenario: s.clone(),
                planner: p.clone(),
                cases: cell.len(),
                visits_min: cell.iter().map(|r| r.visits).min().unwrap_or(0),
                visits_max: cell.iter().map(|r| r.visits).max().unwrap_or(0),
                visits_mean: vm,
                visits_std: var.sqrt(),
                refuels_mean: mean(&|r| r.refuels as f64),
                dv_used_mean_m_s: mean(&|r| r.dv_used_m_s),
                time_used_mean_h: mean(&|r| r.time_used_h),
                seconds_mean: mean(&|r| r.seconds),
                seconds_median: median(cell.iter().map(|r| r.seconds).collect()),
                invalid_actions: cell.iter().filter(|r| r.invalid_action).count(),
                gap_visits: None,
                gap_pct: None,
            });
        }
    }
    rows
}

fn fmt_secs(s: f64) -> String {
    if s >= 1.0 {
        format!("{s:.2}")
    } else if s >= 1e-3 {
        format!("{:.2} ms", s * 1e3)
    } else {
        format!("{:.0} µs", s * 1e6)
    }
}

/// The study's table as Markdown: per scenario and planner, debris visited (min, max, mean ± std),
/// refuels, Δv and time used, and wall seconds per case.
pub fn format_table(rows: &[SummaryRow]) -> String {
    let gaps = rows.iter().any(|r| r.gap_visits.is_some());
    let mut s = String::from(
        "| scenario | planner | cases | min | max | mean ± std | refuels | Δv used (m/s) | time used (h) | s/case mean | s/case median |",
    );
    s.push_str(if gaps {
        " gap to best known |\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n"
    } else {
        "\n|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n"
    });
    for r in rows {
        s.push_str(&format!(
            "| {} | {} | {} | {} | {} | {:.2} ± {:.2} | {:.2} | {:.0} | {:.1} | {} | {} |",
            r.scenario,
            r.planner,
            r.cases,
            r.visits_min,
            r.visits_max,
            r.visits_mean,
            r.visits_std,
            r.refuels_mean,
            r.dv_used_mean_m_s,
            r.time_used_mean_h,
            fmt_secs(r.seconds_mean),
            fmt_secs(r.seconds_median),
        ));
        if gaps {
            match (r.gap_visits, r.gap_pct) {
                (Some(v), Some(p)) => s.push_str(&format!(" {v:.2} ({p:.1} %) |")),
                _ => s.push_str(" — |"),
            }
        }
        s.push('\n');
    }
    if rows.iter().any(|r| r.invalid_actions > 0) {
        s.push_str("\nWARNING: some planners played masked actions (column `invalid_action` in cases.csv).\n");
    }
    s
}

/// Columns of `cases.csv`, in order.
pub const CASE_COLUMNS: [&str; 13] = [
    "scenario",
    "planner",
    "case_index",
    "case",
    "visits",
    "refuels",
    "reward",
    "steps",
    "dv_used_m_s",
    "time_used_h",
    "invalid_action",
    "seconds",
    "plan",
];

/// Columns of the trace CSV, in order.
pub const TRACE_COLUMNS: [&str; 12] = [
    "scenario",
    "case",
    "planner",
    "step",
    "action",
    "dv_m_s",
    "dt_s",
    "t_s",
    "dv_left_m_s",
    "h_coe_km",
    "plane_mode",
    "reward",
];

pub(crate) fn csv_bytes<T: Serialize>(rows: &[T], header: &[&str]) -> Result<Vec<u8>> {
    let mut w = csv::WriterBuilder::new()
        .has_headers(false)
        .from_writer(Vec::new());
    w.write_record(header)
        .map_err(|e| Error::Other(e.to_string()))?;
    for r in rows {
        w.serialize(r).map_err(|e| Error::Other(e.to_string()))?;
    }
    w.into_inner().map_err(|e| Error::Other(e.to_string()))
}

/// Write per-case results as CSV (columns [`CASE_COLUMNS`]).
///
/// # Errors
/// I/O.
pub fn write_cases_csv(path: &Path, results: &[CaseResult]) -> Result<()> {
    write_atomic(path, &csv_bytes(results, &CASE_COLUMNS)?)
}

/// Read a `cases.csv` written by [`write_cases_csv`].
///
/// # Errors
/// I/O or a malformed row (with its line).
pub fn read_cases_csv(path: &Path) -> Result<Vec<CaseResult>> {
    read_rows(path, &CASE_COLUMNS)
}

/// Read the rows of a CSV file whose header must be exactly `columns`.
pub(crate) fn read_rows<T: serde::de::DeserializeOwned>(
    path: &Path,
    columns: &[&str],
) -> Result<Vec<T>> {
    let mut r = csv::Reader::from_path(path)
        .map_err(|e| Error::Other(format!("{}: {e}", path.display())))?;
    let hdr: Vec<String> = r
        .headers()
        .map_err(|e| Error::Other(format!("{}: {e}", path.display())))?
        .iter()
        .map(String::from)
        .collect();
    if hdr != columns {
        return Err(Error::FieldCsv {
            path: path.into(),
            line: 1,
            message: format!("expected columns {}", columns.join(",")),
        });
    }
    r.deserialize()
        .enumerate()
        .map(|(i, row)| {
            row.map_err(|e| Error::FieldCsv {
                path: path.into(),
                line: i + 2,
                message: e.to_string(),
            })
        })
        .collect()
}

/// Write a trace as CSV (columns [`TRACE_COLUMNS`]).
///
/// # Errors
/// I/O.
pub fn write_trace_csv(path: &Path, rows: &[TraceRow]) -> Result<()> {
    let mut w = csv::WriterBuilder::new().from_writer(Vec::new());
    w.write_record(TRACE_COLUMNS)
        .map_err(|e| Error::Other(e.to_string()))?;
    for r in rows {
        let s = &r.step;
        w.write_record([
            r.scenario.clone(),
            r.case.clone(),
            r.planner.clone(),
            s.step.to_string(),
            s.action.to_string(),
            s.dv_m_s.to_string(),
            s.dt_s.to_string(),
            s.t_s.to_string(),
            s.dv_left_m_s.to_string(),
            s.h_coe_km.to_string(),
            s.plane_mode.as_str().to_string(),
            s.reward.to_string(),
        ])
        .map_err(|e| Error::Other(e.to_string()))?;
    }
    write_atomic(
        path,
        &w.into_inner().map_err(|e| Error::Other(e.to_string()))?,
    )
}

/// The JSON summary: metadata plus the rows.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SummaryFile {
    /// Base seed of the cases.
    pub seed: u64,
    /// Number of cases per scenario (before sharding).
    pub cases: usize,
    /// What was run (absent in files of older versions).
    #[serde(default)]
    pub run: Option<RunRecord>,
    /// The rows.
    pub summary: Vec<SummaryRow>,
}

/// What one `adr-eval` run (or shard) evaluated: `merge` combines only shards that agree on
/// everything here but `shard`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The `adr` version that wrote it.
    pub version: String,
    /// Planner labels (with their non-default parameters), in order.
    pub planners: Vec<String>,
    /// Scenario names, in order.
    pub scenarios: Vec<String>,
    /// Base seed of generated fields.
    pub seed: u64,
    /// Cases per scenario before sharding.
    pub cases: usize,
    /// Debris per field.
    pub debris: usize,
    /// Where the fields came from: `"generated"` or the CSV directory.
    pub fields: String,
    /// `[I, N]` of a shard (0-based I), absent for a whole run.
    pub shard: Option<[usize; 2]>,
}

/// Check that the runs in `dirs` (each with its record) are the shards of one run: all records
/// present and equal but for `shard`, every shard `0..N` given exactly once; or whole runs
/// that split one run by scenario (`--scenarios time` and `--scenarios nominal,fuel`), by
/// planner (`--planners A` and `--planners B,C`), or both: equal but for their planners and
/// scenarios, no planner on a scenario in two of them, and together every planner on every
/// scenario. A single whole run (or an older output without a record) passes as it is.
/// Returns the merged record (no `shard`; the planners and the scenarios in the order they
/// first appear), if any.
///
/// # Errors
/// [`Error::Other`] naming the directories and the field that disagrees, a shard given twice,
/// the shards missing, a planner on a scenario in two whole runs (naming both), or a planner
/// on a scenario in none of them.
pub fn check_shards(dirs: &[(PathBuf, Option<RunRecord>)]) -> Result<Option<RunRecord>> {
    let err = |m: String| Err(Error::Other(m));
    match dirs {
        [] => return err("no shard directories given".into()),
        [(_, r)] if r.as_ref().is_none_or(|r| r.shard.is_none()) => return Ok(r.clone()),
        _ => {}
    }
    if dirs
        .iter()
        .all(|(_, r)| r.as_ref().is_some_and(|r| r.shard.is_none()))
    {
        return by_cells(dirs);
    }
    let mut recs = Vec::new();
    for (d, r) in dirs {
        match r {
            Some(r) => recs.push((d, r)),
            None => {
                return err(format!(
                    "{}: summary.json records no run (written by an older adr-eval); re-run \
                     that shard",
                    d.display()
                ));
            }
        }
    }
    let (d0, r0) = recs[0];
    for &(d, r) in &recs[1..] {
        disagreement(d0, r0, d, r, true)?;
    }
    let Some([_, n]) = r0.shard else {
        return err(format!(
            "{} is a whole run, not a shard; merge combines the outputs of --shard I/N",
            d0.display()
        ));
    };
    let mut seen: Vec<Option<&PathBuf>> = vec![None; n];
    for &(d, r) in &recs {
        match r.shard {
            Some([i, m]) if m == n && i < n => {
                if let Some(prev) = seen[i] {
                    return err(format!(
                        "shard {i}/{n} given twice: {} and {}",
                        prev.display(),
                        d.display()
                    ));
                }
                seen[i] = Some(d);
            }
            other => {
                return err(format!(
                    "shards disagree on shard count: {} is shard {i}/{n}, {} is {}",
                    d0.display(),
                    d.display(),
                    other.map_or("a whole run".into(), |[i, m]| format!("shard {i}/{m}")),
                    i = r0.shard.map_or(0, |s| s[0])
                ));
            }
        }
    }
    let missing: Vec<String> = (0..n)
        .filter(|&i| seen[i].is_none())
        .map(|i| format!("{i}/{n}"))
        .collect();
    if !missing.is_empty() {
        return err(format!("shard {} missing", missing.join(", ")));
    }
    let mut r = r0.clone();
    r.shard = None;
    Ok(Some(r))
}

/// The first field but `shard` where the records of two runs differ, as the error that names
/// it and both directories: with `shards`, the records of two shards of one run (the
/// planners and the scenarios compared too); else of two whole runs split by scenario or
/// planner (those two not compared).
fn disagreement(d0: &Path, r0: &RunRecord, d: &Path, r: &RunRecord, shards: bool) -> Result<()> {
    let differs = [
        ("version", r0.version.clone(), r.version.clone()),
        (
            "planners",
            format!("{:?}", r0.planners),
            format!("{:?}", r.planners),
        ),
        (
            "scenarios",
            format!("{:?}", r0.scenarios),
            format!("{:?}", r.scenarios),
        ),
        ("seed", r0.seed.to_string(), r.seed.to_string()),
        ("cases", r0.cases.to_string(), r.cases.to_string()),
        ("debris", r0.debris.to_string(), r.debris.to_string()),
        ("fields", r0.fields.clone(), r.fields.clone()),
    ]
    .into_iter()
    .filter(|(f, _, _)| shards || !matches!(*f, "scenarios" | "planners"))
    .find(|(_, a, b)| a != b);
    match differs {
        Some((f, a, b)) => Err(Error::Other(format!(
            "{} disagree on {f}: {} has {a}, {} has {b}",
            if shards { "shards" } else { "runs" },
            d0.display(),
            d.display()
        ))),
        None => Ok(()),
    }
}

/// [`check_shards`] for whole runs (every record present, none a shard): one run split by
/// scenario, by planner, or both. Each run covers its planners on its scenarios; the merged
/// run has the planners and the scenarios in the order they first appear, and every planner on
/// every scenario exactly once.
fn by_cells(dirs: &[(PathBuf, Option<RunRecord>)]) -> Result<Option<RunRecord>> {
    let recs: Vec<(&PathBuf, &RunRecord)> = dirs
        .iter()
        .filter_map(|(d, r)| r.as_ref().map(|r| (d, r)))
        .collect();
    let (d0, r0) = recs[0];
    // which run each (planner, scenario) came from
    let mut from: Vec<(&str, &str, &PathBuf)> = Vec::new();
    for &(d, r) in &recs {
        disagreement(d0, r0, d, r, false)?;
        for p in &r.planners {
            for s in &r.scenarios {
                if let Some(&(_, _, prev)) = from.iter().find(|(fp, fs, _)| fp == p && fs == s) {
                    return Err(Error::Other(format!(
                        "{} and {} are whole runs that both have planner `{p}` on scenario {s}; \
                         merge combines the shards of one run (--shard I/N) or whole runs of \
                         different scenarios or planners",
                        prev.display(),
                        d.display()
                    )));
                }
                from.push((p, s, d));
            }
        }
    }
    let mut merged = r0.clone();
    merged.planners = first_seen(from.iter().map(|c| c.0));
    merged.scenarios = first_seen(from.iter().map(|c| c.1));
    for p in &merged.planners {
        for s in &merged.scenarios {
            if !from.iter().any(|(fp, fs, _)| fp == p && fs == s) {
                return Err(Error::Other(format!(
                    "no run has planner `{p}` on scenario {s}: whole runs merge when together \
                     they have every planner on every scenario"
                )));
            }
        }
    }
    Ok(Some(merged))
}

/// Write the JSON summary.
///
/// # Errors
/// I/O.
pub fn write_summary_json(path: &Path, s: &SummaryFile) -> Result<()> {
    let text = serde_json::to_string_pretty(s).map_err(|e| Error::Other(e.to_string()))?;
    write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn r(s: &str, p: &str, i: usize, v: usize, sec: f64) -> CaseResult {
        CaseResult {
            scenario: s.into(),
            planner: p.into(),
            case_index: i,
            case: format!("case-{i}"),
            visits: v,
            refuels: 1,
            reward: v as f64 - 0.5,
            steps: v + 1,
            dv_used_m_s: 100.0,
            time_used_h: 10.0,
            invalid_action: false,
            seconds: sec,
            plan: "3 1 50".into(),
        }
    }

    #[test]
    fn summary_statistics_by_hand() {
        let rs = vec![
            r("nominal", "a", 0, 10, 1.0),
            r("nominal", "a", 1, 14, 3.0),
            r("nominal", "a", 2, 12, 2.0),
            r("nominal", "b", 0, 5, 0.5),
        ];
        let s = summarize(&rs);
        assert_eq!(s.len(), 2);
        assert_eq!((s[0].visits_min, s[0].visits_max), (10, 14));
        assert!((s[0].visits_mean - 12.0).abs() < 1e-12);
        assert!((s[0].visits_std - (8.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert_eq!(s[0].seconds_median, 2.0);
        assert_eq!(s[1].planner, "b");
        let t = format_table(&s);
        assert!(
            t.contains("| nominal | a | 3 | 10 | 14 | 12.00 ± 1.63 |"),
            "{t}"
        );
    }

    #[test]
    fn cases_csv_round_trips_exactly() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("cases.csv");
        let rs = vec![
            r("nominal", "a", 0, 10, 0.1234567890123),
            r("fuel", "b,c", 3, 2, 1e-7),
        ];
        write_cases_csv(&p, &rs).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        assert!(text.starts_with(&CASE_COLUMNS.join(",")));
        assert_eq!(read_cases_csv(&p).unwrap(), rs);
    }

    fn rec(shard: Option<[usize; 2]>) -> RunRecord {
        RunRecord {
            version: "0.1.0".into(),
            planners: vec!["greedy-ratio".into(), "beam:width=4".into()],
            scenarios: vec!["nominal".into()],
            seed: 1000,
            cases: 10,
            debris: 50,
            fields: "generated".into(),
            shard,
        }
    }

    #[test]
    fn shards_merge_only_when_they_are_one_run_each_once() {
        let d = |s: &str| PathBuf::from(s);
        let ok = check_shards(&[
            (d("b"), Some(rec(Some([1, 2])))),
            (d("a"), Some(rec(Some([0, 2])))),
        ])
        .unwrap()
        .unwrap();
        assert_eq!(ok, rec(None));
        // one whole run passes as it is, with or without a record; one shard alone does not
        assert_eq!(check_shards(&[(d("a"), None)]).unwrap(), None);
        assert_eq!(
            check_shards(&[(d("a"), Some(rec(None)))]).unwrap(),
            Some(rec(None))
        );
        assert!(
            check_shards(&[(d("a"), Some(rec(Some([0, 2]))))])
                .unwrap_err()
                .to_string()
                .contains("shard 1/2 missing")
        );
        let e = |v: &[(PathBuf, Option<RunRecord>)]| check_shards(v).unwrap_err().to_string();
        let twice = e(&[
            (d("a"), Some(rec(Some([0, 2])))),
            (d("b"), Some(rec(Some([0, 2])))),
        ]);
        assert!(
            twice.contains("0/2 given twice") && twice.contains('b'),
            "{twice}"
        );
        let missing = e(&[
            (d("a"), Some(rec(Some([0, 3])))),
            (d("c"), Some(rec(Some([2, 3])))),
        ]);
        assert!(missing.contains("shard 1/3 missing"), "{missing}");
        let mut other = rec(Some([1, 2]));
        other.seed = 1001;
        let seed = e(&[(d("a"), Some(rec(Some([0, 2])))), (d("b"), Some(other))]);
        assert!(seed.contains("seed") && seed.contains("1001"), "{seed}");
        let mut other = rec(Some([1, 2]));
        other.planners.pop();
        assert!(
            e(&[(d("a"), Some(rec(Some([0, 2])))), (d("b"), Some(other))]).contains("planners")
        );
        let mut other = rec(Some([1, 2]));
        other.debris = 20;
        assert!(e(&[(d("a"), Some(rec(Some([0, 2])))), (d("b"), Some(other))]).contains("debris"));
        let count = e(&[
            (d("a"), Some(rec(Some([0, 2])))),
            (d("b"), Some(rec(Some([1, 3])))),
        ]);
        assert!(count.contains("shard count"), "{count}");
        assert!(e(&[(d("a"), Some(rec(Some([0, 2])))), (d("b"), None)]).contains("older"));
        let both = e(&[(d("a"), Some(rec(None))), (d("b"), Some(rec(None)))]);
        assert!(
            both.contains("whole run") && both.contains("scenario nominal"),
            "{both}"
        );
    }

    /// Whole runs of different scenarios are one run split by scenario: merged, with the
    /// scenarios in the order given; a scenario in two of them, or any other field that
    /// differs, is an error that names it.
    #[test]
    fn whole_runs_of_different_scenarios_merge() {
        let d = |s: &str| PathBuf::from(s);
        let with = |sc: &[&str]| {
            let mut r = rec(None);
            r.scenarios = sc.iter().map(|s| s.to_string()).collect();
            r
        };
        let ok = check_shards(&[
            (d("t"), Some(with(&["time"]))),
            (d("nf"), Some(with(&["nominal", "fuel"]))),
        ])
        .unwrap()
        .unwrap();
        assert_eq!(ok.scenarios, ["time", "nominal", "fuel"]);
        assert_eq!(ok.shard, None);
        assert_eq!((ok.seed, ok.cases), (1000, 10));
        let e = |v: &[(PathBuf, Option<RunRecord>)]| check_shards(v).unwrap_err().to_string();
        let twice = e(&[
            (d("t"), Some(with(&["time"]))),
            (d("nf"), Some(with(&["nominal", "fuel"]))),
            (d("f2"), Some(with(&["fuel"]))),
        ]);
        assert!(
            twice.contains("scenario fuel") && twice.contains("nf") && twice.contains("f2"),
            "{twice}"
        );
        let mut other = with(&["fuel"]);
        other.cases = 20;
        let cases = e(&[(d("t"), Some(with(&["time"]))), (d("f"), Some(other))]);
        assert!(
            cases.contains("runs disagree on cases") && cases.contains("20"),
            "{cases}"
        );
        // a shard among whole runs is still judged as a shard
        assert!(
            e(&[
                (d("t"), Some(with(&["time"]))),
                (d("f"), Some(rec(Some([0, 2]))))
            ])
            .contains("shard")
        );
    }

    /// Whole runs of different planners on the same scenarios are one run split by planner:
    /// merged, with the planners in the order given; so are runs split both ways when together
    /// they have every planner on every scenario once. A planner on a scenario in two runs, or
    /// in none, is an error that names it.
    #[test]
    fn whole_runs_of_different_planners_merge() {
        let d = |s: &str| PathBuf::from(s);
        let with = |pl: &[&str], sc: &[&str]| {
            let mut r = rec(None);
            r.planners = pl.iter().map(|s| s.to_string()).collect();
            r.scenarios = sc.iter().map(|s| s.to_string()).collect();
            r
        };
        let ok = check_shards(&[
            (d("b"), Some(with(&["beam:width=4"], &["nominal", "fuel"]))),
            (
                d("g"),
                Some(with(&["greedy-ratio", "mcts"], &["nominal", "fuel"])),
            ),
        ])
        .unwrap()
        .unwrap();
        assert_eq!(ok.planners, ["beam:width=4", "greedy-ratio", "mcts"]);
        assert_eq!(ok.scenarios, ["nominal", "fuel"]);
        assert_eq!((ok.seed, ok.cases, ok.shard), (1000, 10, None));
        // a grid: two planners on nominal, then both on time and fuel, then a third on all three
        let grid = check_shards(&[
            (d("n"), Some(with(&["greedy-ratio", "mcts"], &["nominal"]))),
            (
                d("tf"),
                Some(with(&["greedy-ratio", "mcts"], &["time", "fuel"])),
            ),
            (
                d("b"),
                Some(with(&["beam:width=4"], &["nominal", "time", "fuel"])),
            ),
        ])
        .unwrap()
        .unwrap();
        assert_eq!(grid.planners, ["greedy-ratio", "mcts", "beam:width=4"]);
        assert_eq!(grid.scenarios, ["nominal", "time", "fuel"]);
        let e = |v: &[(PathBuf, Option<RunRecord>)]| check_shards(v).unwrap_err().to_string();
        let twice = e(&[
            (d("g"), Some(with(&["greedy-ratio", "mcts"], &["nominal"]))),
            (d("m"), Some(with(&["mcts"], &["nominal"]))),
        ]);
        assert!(
            twice.contains("planner `mcts` on scenario nominal")
                && twice.contains('g')
                && twice.contains('m'),
            "{twice}"
        );
        let missing = e(&[
            (d("g"), Some(with(&["greedy-ratio"], &["nominal", "fuel"]))),
            (d("b"), Some(with(&["beam:width=4"], &["nominal"]))),
        ]);
        assert!(
            missing.contains("no run has planner `beam:width=4` on scenario fuel"),
            "{missing}"
        );
        // the other fields must still agree
        let mut other = with(&["mcts"], &["nominal"]);
        other.version = "0.0.9".into();
        let version = e(&[
            (d("g"), Some(with(&["greedy-ratio"], &["nominal"]))),
            (d("m"), Some(other)),
        ]);
        assert!(
            version.contains("runs disagree on version") && version.contains("0.0.9"),
            "{version}"
        );
    }
}
