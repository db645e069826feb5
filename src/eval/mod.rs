//! Runs planners on identical cases and reports the study's table.
//!
//! Every (scenario, planner, case) job builds a fresh planner from its
//! [`PlannerFactory`], runs one episode on the case's field, and records the
//! outcome; jobs run in parallel with rayon and are sorted back into a fixed
//! order, so the results (apart from wall-clock seconds) do not depend on the
//! thread count. This module runs anything that implements [`Planner`](crate::planner::Planner); it does
//! not name PPO or MCTS.

pub mod best;
pub mod plot;
pub mod report;

use std::time::Instant;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::env::{AdrEnv, DebrisField, EnvConfig, Scenario, case_seed};
use crate::error::{Error, Result};
pub use crate::planner::{FnFactory, PlannerFactory};
use crate::planner::{TraceStep, run_episode};

pub use report::{SummaryRow, format_table, summarize};

/// One test case: a generated field (from its seed) or a given one.
#[derive(Clone, Debug)]
pub struct Case {
    /// Position in the full case list (stable across shards).
    pub index: usize,
    /// Name in tables: `case-<index>` or the CSV file's stem.
    pub name: String,
    /// Seed of the field (generated cases) and of the planner's randomness.
    pub seed: u64,
    /// The field; `None` means generate it from `seed`.
    pub field: Option<DebrisField>,
}

/// `n` generated cases with seeds `case_seed(base_seed, k)`.
pub fn generated_cases(n: usize, base_seed: u64) -> Vec<Case> {
    (0..n)
        .map(|k| Case {
            index: k,
            name: format!("case-{k:04}"),
            seed: case_seed(base_seed, k as u64),
            field: None,
        })
        .collect()
}

/// One CSV field per `*.csv` file in `dir`, sorted by file name; the seed of case k is `case_seed(base_seed, k)`.
///
/// # Errors
/// I/O errors, malformed CSV (with line), or a directory without CSV files.
pub fn csv_cases(dir: &std::path::Path, base_seed: u64, re_km: f64) -> Result<Vec<Case>> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(Error::Other(format!(
            "{}: no *.csv debris fields found",
            dir.display()
        )));
    }
    files
        .iter()
        .enumerate()
        .map(|(k, p)| {
            Ok(Case {
                index: k,
                name: p
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                seed: case_seed(base_seed, k as u64),
                field: Some(DebrisField::read_csv(p, re_km)?),
            })
        })
        .collect()
}

/// Keep the cases of shard `i` of `n` (0-based): those with `index % n == i`.
///
/// # Errors
/// [`Error::Config`] unless `n >= 1` and `i < n`.
pub fn shard(cases: Vec<Case>, i: usize, n: usize) -> Result<Vec<Case>> {
    if n == 0 || i >= n {
        return Err(Error::config(
            "--shard",
            format!("shard {i}/{n}: need 0 <= I < N (I is 0-based)"),
        ));
    }
    Ok(cases.into_iter().filter(|c| c.index % n == i).collect())
}

/// Outcome of one (scenario, planner, case) job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaseResult {
    /// Scenario name.
    pub scenario: String,
    /// Planner label.
    pub planner: String,
    /// Case index.
    pub case_index: usize,
    /// Case name.
    pub case: String,
    /// Debris visited.
    pub visits: usize,
    /// Refuels.
    pub refuels: usize,
    /// Sum of rewards.
    pub reward: f64,
    /// Steps.
    pub steps: usize,
    /// Δv spent, m/s.
    pub dv_used_m_s: f64,
    /// Mission time used, h.
    pub time_used_h: f64,
    /// The planner returned a masked action.
    pub invalid_action: bool,
    /// Wall-clock seconds for the episode (planning included).
    pub seconds: f64,
    /// The actions played, space-separated (replayable: the environment is deterministic).
    pub plan: String,
}

/// One trace row: a [`TraceStep`] with its job.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TraceRow {
    /// Scenario name.
    pub scenario: String,
    /// Case name.
    pub case: String,
    /// Planner label.
    pub planner: String,
    /// The step.
    #[serde(flatten)]
    pub step: TraceStep,
}

/// What to evaluate.
#[derive(Clone, Debug)]
pub struct EvalSpec {
    /// Constants (its scenario fields are replaced per scenario).
    pub env: EnvConfig,
    /// Scenarios, in table order.
    pub scenarios: Vec<Scenario>,
    /// Cases.
    pub cases: Vec<Case>,
    /// Record every step.
    pub trace: bool,
}

/// Results of an evaluation.
#[derive(Clone, Debug, Default)]
pub struct Evaluation {
    /// Per job, sorted by scenario order, planner order, case index.
    pub results: Vec<CaseResult>,
    /// Per step, in the same order.
    pub traces: Vec<TraceRow>,
}

/// Run every planner on every case of every scenario. `on_done` is called after each job.
///
/// # Errors
/// A planner's [`PlannerFactory::check`] failure or an invalid config.
pub fn evaluate(
    spec: &EvalSpec,
    planners: &[Box<dyn PlannerFactory>],
    on_done: &(dyn Fn() + Sync),
) -> Result<Evaluation> {
    let mut jobs = Vec::new();
    for (si, &sc) in spec.scenarios.iter().enumerate() {
        for (pi, _) in planners.iter().enumerate() {
            for (ci, case) in spec.cases.iter().enumerate() {
                jobs.push((si, sc, pi, ci, case));
            }
        }
    }
    let mut cfgs = Vec::new();
    for &sc in &spec.scenarios {
        let mut cfg = spec.env.clone();
        cfg.scenario = sc;
        cfg.dv_max_km_s = None;
        cfg.duration_days = None;
        cfg.randomize = false;
        if let Some(f) = spec.cases.iter().find_map(|c| c.field.as_ref()) {
            cfg.n_debris = f.len();
        }
        cfg.validate("env.")?;
        for p in planners {
            p.check(&cfg)?;
        }
        cfgs.push(cfg);
    }
    if let Some(c) = spec.cases.iter().find(|c| {
        c.field
            .as_ref()
            .is_some_and(|f| f.len() != cfgs[0].n_debris)
    }) {
        return Err(Error::Other(format!(
            "case {} has a different number of debris than the others",
            c.name
        )));
    }
    let labels: Vec<String> = planners.iter().map(|p| p.label()).collect();
    let out: Vec<(usize, CaseResult, Vec<TraceRow>)> = jobs
        .par_iter()
        .enumerate()
        .map(|(j, &(si, sc, pi, _ci, case))| {
            let cfg = &cfgs[si];
            let field = case
                .field
                .clone()
                .unwrap_or_else(|| DebrisField::from_seed(case.seed, cfg));
            let mut env = AdrEnv::new(cfg.clone(), case.seed).expect("validated config");
            env.reset_with(&field, cfg.mission());
            let mut planner = planners[pi].build();
            let mut steps = Vec::new();
            let t0 = Instant::now();
            planner.begin_episode(case.seed);
            let o = run_episode(&mut env, planner.as_mut(), spec.trace.then_some(&mut steps));
            let seconds = t0.elapsed().as_secs_f64();
            let r = CaseResult {
                scenario: sc.name().to_string(),
                planner: labels[pi].clone(),
                case_index: case.index,
                case: case.name.clone(),
                visits: o.visits,
                refuels: o.refuels,
                reward: o.reward,
                steps: o.steps,
                dv_used_m_s: o.dv_used_km_s * 1e3,
                time_used_h: o.t_used_s / 3600.0,
                invalid_action: o.invalid_action,
                seconds,
                plan: format_plan(&o.actions),
            };
            let rows = steps
                .into_iter()
                .map(|s| TraceRow {
                    scenario: r.scenario.clone(),
                    case: r.case.clone(),
                    planner: r.planner.clone(),
                    step: s,
                })
                .collect();
            on_done();
            (j, r, rows)
        })
        .collect();
    let mut ev = Evaluation::default();
    for (_, r, t) in out {
        ev.results.push(r);
        ev.traces.extend(t);
    }
    Ok(ev)
}

/// A plan as `cases.csv` writes it: actions separated by spaces.
pub fn format_plan(actions: &[usize]) -> String {
    let v: Vec<String> = actions.iter().map(|a| a.to_string()).collect();
    v.join(" ")
}

/// Parse a plan written by [`format_plan`].
///
/// # Errors
/// [`Error::Other`] naming the token that is not an action index.
pub fn parse_plan(s: &str) -> Result<Vec<usize>> {
    s.split_whitespace()
        .map(|t| {
            t.parse()
                .map_err(|_| Error::Other(format!("plan: `{t}` is not an action index")))
        })
        .collect()
}

/// Combine shard results into the order an unsharded run produces: scenarios and planners in
/// order of first appearance, then case index. Duplicate jobs are kept once.
pub fn merge_results(mut all: Vec<CaseResult>) -> Vec<CaseResult> {
    let scen = report::first_seen(all.iter().map(|r| r.scenario.as_str()));
    let plan = report::first_seen(all.iter().map(|r| r.planner.as_str()));
    let key = |r: &CaseResult| {
        (
            scen.iter().position(|s| s == &r.scenario),
            plan.iter().position(|p| p == &r.planner),
            r.case_index,
        )
    };
    all.sort_by_key(|r| key(r));
    all.dedup_by(|a, b| key(a) == key(b));
    all
}
