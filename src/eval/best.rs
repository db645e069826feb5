//! Best-known plans: for each (scenario, case), the plan with the most debris
//! visited among every planner's results on that case (ties: higher reward, then
//! the first planner), with the planner that found it. The environment is
//! deterministic, so each plan is checked by replaying it on its case before it
//! is written; `results/best_known.csv` is the reference against which the
//! table's "gap to best known" column is measured.

use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::env::{AdrEnv, DebrisField, EnvConfig, Scenario};
use crate::error::{Error, Result, write_atomic};
use crate::eval::report::{SummaryRow, csv_bytes, first_seen, read_rows};
use crate::eval::{CaseResult, format_plan, parse_plan};

/// One row of `best_known.csv`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BestKnown {
    /// Scenario name.
    pub scenario: String,
    /// Case index.
    pub case_index: usize,
    /// Case name.
    pub case: String,
    /// Seed of the case's field.
    pub seed: u64,
    /// Debris in the field.
    pub debris: usize,
    /// Debris visited by the plan.
    pub visits: usize,
    /// Refuels of the plan.
    pub refuels: usize,
    /// Sum of rewards of the plan.
    pub reward: f64,
    /// The planner (label, with its parameters) that found it.
    pub planner: String,
    /// The actions, space-separated.
    pub plan: String,
}

/// Columns of `best_known.csv`, in order.
pub const BEST_COLUMNS: [&str; 10] = [
    "scenario",
    "case_index",
    "case",
    "seed",
    "debris",
    "visits",
    "refuels",
    "reward",
    "planner",
    "plan",
];

/// The best result per (scenario, case index) of `results` (most visits, then higher reward,
/// then the earlier row), for generated cases of seeds `seed_of(case_index)` with `debris` debris.
/// Scenarios in order of first appearance, then case index.
pub fn best_of(
    results: &[CaseResult],
    seed_of: impl Fn(usize) -> u64,
    debris: usize,
) -> Vec<BestKnown> {
    let mut best: HashMap<(String, usize), &CaseResult> = HashMap::new();
    for r in results {
        if r.invalid_action {
            continue;
        }
        let k = (r.scenario.clone(), r.case_index);
        let better = best.get(&k).is_none_or(|b| {
            r.visits > b.visits || (r.visits == b.visits && r.reward > b.reward + 1e-9)
        });
        if better {
            best.insert(k, r);
        }
    }
    let scen = first_seen(results.iter().map(|r| r.scenario.as_str()));
    let mut rows: Vec<BestKnown> = best
        .into_values()
        .map(|r| BestKnown {
            scenario: r.scenario.clone(),
            case_index: r.case_index,
            case: r.case.clone(),
            seed: seed_of(r.case_index),
            debris,
            visits: r.visits,
            refuels: r.refuels,
            reward: r.reward,
            planner: r.planner.clone(),
            plan: r.plan.clone(),
        })
        .collect();
    rows.sort_by_key(|b| (scen.iter().position(|s| *s == b.scenario), b.case_index));
    rows
}

/// `rows` with every row of an earlier best-known file (`earlier`, read from `file`) that is
/// better: more visits, or as many and more reward (ties keep `rows`' plan); a case of
/// `earlier` that `rows` lacks is added. The result keeps `rows`' order, added cases after it.
/// So a rebuilt reference is never below the one it was built beside.
///
/// # Errors
/// [`Error::Other`] naming `file` and the case when an earlier row is for another field (its
/// seed or debris count differs from `rows`' row of the same scenario and case).
pub fn include(
    rows: Vec<BestKnown>,
    earlier: Vec<BestKnown>,
    file: &Path,
) -> Result<Vec<BestKnown>> {
    let mut rows = rows;
    let mut at: HashMap<(String, usize), usize> = rows
        .iter()
        .enumerate()
        .map(|(i, b)| ((b.scenario.clone(), b.case_index), i))
        .collect();
    for e in earlier {
        match at.get(&(e.scenario.clone(), e.case_index)) {
            Some(&i) => {
                let b = &rows[i];
                if (e.seed, e.debris) != (b.seed, b.debris) {
                    return Err(Error::Other(format!(
                        "{}: {} {} is the field of seed {} with {} debris; the evaluations' is seed {} with {}",
                        file.display(),
                        e.scenario,
                        e.case,
                        e.seed,
                        e.debris,
                        b.seed,
                        b.debris
                    )));
                }
                if e.visits > b.visits || (e.visits == b.visits && e.reward > b.reward + 1e-9) {
                    rows[i] = e;
                }
            }
            None => {
                at.insert((e.scenario.clone(), e.case_index), rows.len());
                rows.push(e);
            }
        }
    }
    Ok(rows)
}

/// Visits and refuels of a plan on a field of `n` debris.
fn counts(plan: &[usize], n: usize) -> (usize, usize) {
    let visits = plan.iter().filter(|&&a| a < n).count();
    (visits, plan.len() - visits)
}

/// The environment of row `b`'s case: `env` with the row's scenario and debris count, on the
/// field of the row's seed, at its first state.
fn case_env(b: &BestKnown, env: &EnvConfig) -> Result<AdrEnv> {
    let mut cfg = env.clone();
    cfg.scenario = Scenario::parse(&b.scenario)?;
    cfg.n_debris = b.debris;
    cfg.dv_max_km_s = None;
    cfg.duration_days = None;
    cfg.randomize = false;
    let field = DebrisField::from_seed(b.seed, &cfg);
    let mut e = AdrEnv::new(cfg.clone(), b.seed)?;
    e.reset_with(&field, cfg.mission());
    Ok(e)
}

/// A plan improver for [`polish`]: from a case's first state, a plan and its reward, and the
/// case's seed, a plan with its reward (the input itself when nothing better is found).
pub type Improver<'a> = dyn Fn(&AdrEnv, Vec<usize>, f64, u64) -> (Vec<usize>, f64) + Sync + 'a;

/// Improve every row's plan with `improve` (the local search of `beam:polish`, passed in by the
/// caller: this module does not know the search planners), on all cores. A row changes only
/// when the improver returns a plan with at least as many visits and more reward; its planner
/// becomes `<planner> + <how>`. Returns the rows changed; [`verify`] them before writing.
///
/// # Errors
/// A row whose scenario is unknown or whose plan does not parse.
pub fn polish(
    rows: &mut [BestKnown],
    env: &EnvConfig,
    how: &str,
    improve: &Improver<'_>,
) -> Result<usize> {
    use rayon::prelude::*;
    let changed: Vec<bool> = rows
        .par_iter_mut()
        .map(|b| -> Result<bool> {
            let e = case_env(b, env)?;
            let (actions, reward) = improve(&e, parse_plan(&b.plan)?, b.reward, b.seed);
            let (visits, refuels) = counts(&actions, b.debris);
            if visits < b.visits || reward <= b.reward + 1e-9 {
                return Ok(false);
            }
            b.visits = visits;
            b.refuels = refuels;
            b.reward = reward;
            b.plan = format_plan(&actions);
            b.planner = format!("{} + {how}", b.planner);
            Ok(true)
        })
        .collect::<Result<_>>()?;
    Ok(changed.into_iter().filter(|&c| c).count())
}

/// Replay every plan on its case (generated from its seed, on `env` with the row's scenario and
/// debris count) and check the visits, refuels and reward it claims.
///
/// # Errors
/// [`Error::Other`] naming the first row whose plan plays a masked action or scores otherwise.
pub fn verify(rows: &[BestKnown], env: &EnvConfig) -> Result<()> {
    for b in rows {
        let plan = parse_plan(&b.plan)?;
        let where_ = || format!("best-known {} {} ({})", b.scenario, b.case, b.planner);
        let reward = case_env(b, env)?.play(&plan).map_err(|i| {
            Error::Other(format!(
                "{}: action {} at step {i} is not valid",
                where_(),
                plan[i]
            ))
        })?;
        let (visits, refuels) = counts(&plan, b.debris);
        if visits != b.visits || refuels != b.refuels || (reward - b.reward).abs() > 1e-9 {
            return Err(Error::Other(format!(
                "{}: replaying the plan gives {visits} visits, {refuels} refuels, reward {reward}; the row says {}, {}, {}",
                where_(),
                b.visits,
                b.refuels,
                b.reward
            )));
        }
    }
    Ok(())
}

/// Write `best_known.csv`.
///
/// # Errors
/// I/O.
pub fn write_csv(path: &Path, rows: &[BestKnown]) -> Result<()> {
    write_atomic(path, &csv_bytes(rows, &BEST_COLUMNS)?)
}

/// Read a `best_known.csv`.
///
/// # Errors
/// I/O, other columns, or a malformed row (with its line).
pub fn read_csv(path: &Path) -> Result<Vec<BestKnown>> {
    read_rows(path, &BEST_COLUMNS)
}

/// Fill the gap columns of `summary` from `results` against `best` (matched by scenario and case
/// index). A (scenario, planner) cell gets a gap only when every one of its cases has a
/// best-known row; the gap is the mean of best − visits, and in % the mean of (best − visits) /
/// best. Returns the number of results that beat their best-known plan (the file is stale).
pub fn fill_gaps(summary: &mut [SummaryRow], results: &[CaseResult], best: &[BestKnown]) -> usize {
    let idx: HashMap<(&str, usize), &BestKnown> = best
        .iter()
        .map(|b| ((b.scenario.as_str(), b.case_index), b))
        .collect();
    let mut beaten = 0;
    for row in summary.iter_mut() {
        let cell: Vec<&CaseResult> = results
            .iter()
            .filter(|r| r.scenario == row.scenario && r.planner == row.planner)
            .collect();
        let mut gaps = Vec::with_capacity(cell.len());
        for r in &cell {
            let Some(b) = idx.get(&(r.scenario.as_str(), r.case_index)) else {
                break;
            };
            if r.visits > b.visits {
                beaten += 1;
            }
            let g = b.visits as f64 - r.visits as f64;
            gaps.push((g, g / (b.visits.max(1) as f64)));
        }
        if !cell.is_empty() && gaps.len() == cell.len() {
            let n = gaps.len() as f64;
            row.gap_visits = Some(gaps.iter().map(|g| g.0).sum::<f64>() / n);
            row.gap_pct = Some(100.0 * gaps.iter().map(|g| g.1).sum::<f64>() / n);
        }
    }
    beaten
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::baselines::{Greedy, Score};
    use crate::env::case_seed;
    use crate::planner::run_episode;

    fn result(planner: &str, visits: usize, reward: f64, plan: &str) -> CaseResult {
        CaseResult {
            scenario: "time".into(),
            planner: planner.into(),
            case_index: 0,
            case: "case-0000".into(),
            visits,
            refuels: 0,
            reward,
            steps: visits,
            dv_used_m_s: 0.0,
            time_used_h: 0.0,
            invalid_action: false,
            seconds: 0.0,
            plan: plan.into(),
        }
    }

    #[test]
    fn best_is_most_visits_then_reward_then_first() {
        let rs = vec![
            result("a", 10, 10.0, "1"),
            result("b", 12, 11.0, "2"),
            result("c", 12, 12.0, "3"),
            result("d", 12, 12.0, "4"),
        ];
        let b = best_of(&rs, |k| 7 + k as u64, 50);
        assert_eq!(b.len(), 1);
        assert_eq!((b[0].planner.as_str(), b[0].seed), ("c", 7));
        let mut summary = crate::eval::summarize(&rs);
        assert_eq!(fill_gaps(&mut summary, &rs, &b), 0);
        assert_eq!(summary[0].gap_visits, Some(2.0));
        assert!((summary[0].gap_pct.unwrap() - 100.0 / 6.0).abs() < 1e-12);
        assert_eq!(summary[2].gap_visits, Some(0.0));
    }

    #[test]
    fn a_replayed_greedy_plan_verifies_and_a_wrong_one_does_not() {
        let mut cfg = EnvConfig::for_scenario(Scenario::ReducedTime);
        let seed = case_seed(1000, 0);
        let field = DebrisField::from_seed(seed, &cfg);
        let mut env = AdrEnv::new(cfg.clone(), seed).unwrap();
        env.reset_with(&field, cfg.mission());
        let o = run_episode(&mut env, &mut Greedy(Score::Ratio), None);
        let mut r = result("greedy-ratio", o.visits, o.reward, &format_plan(&o.actions));
        r.refuels = o.refuels;
        let rows = best_of(&[r], |k| case_seed(1000, k as u64), 50);
        cfg.scenario = Scenario::Nominal; // verify takes the scenario from the row
        verify(&rows, &cfg).unwrap();
        let mut bad = rows.clone();
        bad[0].visits += 1;
        assert!(
            verify(&bad, &cfg)
                .unwrap_err()
                .to_string()
                .contains("replaying")
        );
        let mut bad = rows;
        bad[0].plan = format!("{} {}", bad[0].plan, bad[0].plan.split(' ').next().unwrap());
        assert!(
            verify(&bad, &cfg)
                .unwrap_err()
                .to_string()
                .contains("not valid")
        );
    }

    #[test]
    fn polish_keeps_only_improvements_and_labels_them() {
        let cfg = EnvConfig::default();
        let seed = case_seed(1000, 3);
        let field = DebrisField::from_seed(seed, &cfg);
        let mut env = AdrEnv::new(cfg.clone(), seed).unwrap();
        env.reset_with(&field, cfg.mission());
        let o = run_episode(&mut env, &mut Greedy(Score::Ratio), None);
        let mut r = result("greedy-ratio", o.visits, o.reward, &format_plan(&o.actions));
        r.scenario = "nominal".into();
        r.case_index = 3;
        r.refuels = o.refuels;
        let rows = best_of(&[r], |k| case_seed(1000, k as u64), 50);
        // an improver that drops the last action is worse: the row stays
        let shorter = |_: &AdrEnv, mut p: Vec<usize>, r: f64, _: u64| {
            p.pop();
            (p, r - 1.0)
        };
        let mut same = rows.clone();
        assert_eq!(polish(&mut same, &cfg, "drop", &shorter).unwrap(), 0);
        assert_eq!(same, rows);
        // one that gets the row's seed and returns a better plan (the rollout heuristic's, played
        // on the case's env) replaces it and names itself
        let better = |e: &AdrEnv, p: Vec<usize>, r: f64, s: u64| {
            assert_eq!(s, seed);
            let mut env = e.clone();
            let o = run_episode(&mut env, &mut crate::baselines::Rollout::default(), None);
            if o.reward > r {
                (o.actions, o.reward)
            } else {
                (p, r)
            }
        };
        let mut up = rows.clone();
        assert_eq!(polish(&mut up, &cfg, "rollout", &better).unwrap(), 1);
        assert!(up[0].visits > rows[0].visits);
        assert_eq!(up[0].planner, "greedy-ratio + rollout");
        verify(&up, &cfg).unwrap();
    }

    #[test]
    fn an_earlier_file_adds_only_better_plans_and_refuses_other_fields() {
        let row = |case_index: usize, visits: usize, reward: f64, planner: &str| BestKnown {
            scenario: "nominal".into(),
            case_index,
            case: format!("case-{case_index:04}"),
            seed: 1000 + case_index as u64,
            debris: 50,
            visits,
            refuels: 0,
            reward,
            planner: planner.into(),
            plan: String::new(),
        };
        let new = vec![
            row(0, 20, 20.0, "new"),
            row(1, 20, 20.0, "new"),
            row(2, 20, 20.0, "new"),
        ];
        let earlier = vec![
            row(0, 21, 21.0, "old"), // more visits: taken
            row(1, 20, 20.0, "old"), // a tie: the new row stays
            row(2, 19, 19.0, "old"), // worse: the new row stays
            row(3, 18, 18.0, "old"), // a case the evaluations lack: added
        ];
        let f = Path::new("old.csv");
        let got = include(new.clone(), earlier, f).unwrap();
        let planners: Vec<(usize, &str)> = got
            .iter()
            .map(|b| (b.case_index, b.planner.as_str()))
            .collect();
        assert_eq!(planners, [(0, "old"), (1, "new"), (2, "new"), (3, "old")]);
        let mut other = row(1, 25, 25.0, "old");
        other.seed = 7;
        let e = include(new, vec![other], f).unwrap_err().to_string();
        assert!(
            e.contains("old.csv") && e.contains("case-0001") && e.contains("seed 7"),
            "{e}"
        );
    }

    #[test]
    fn csv_round_trips() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("best_known.csv");
        let rows = best_of(&[result("beam:width=64", 12, 12.0, "1 2 3")], |_| 5, 50);
        write_csv(&p, &rows).unwrap();
        assert_eq!(read_csv(&p).unwrap(), rows);
    }
}
