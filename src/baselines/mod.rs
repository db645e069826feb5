//! Heuristic planners of spec §8.1: greedy by Δv, time or resource ratio
//! (reserve-aware), the literal naive greedy-Δv, uniform random, and the
//! one-step rollout over greedy-ratio. They need only `env`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::env::{AdrEnv, Replay, Transfer};
use crate::planner::{Planner, valid_actions};

/// What a greedy planner minimises.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Score {
    /// Δv of the transfer.
    Dv,
    /// Duration of the transfer.
    Time,
    /// dv/dv_rem + dt/t_rem: the fraction of each remaining resource consumed.
    Ratio,
}

impl Score {
    /// The score of target `k` in `env`'s current state.
    #[inline]
    pub fn of(self, env: &AdrEnv, k: usize) -> f64 {
        self.of_transfer(&env.transfers()[k], env.dv_rem_km_s(), env.t_rem_s())
    }

    /// The score of transfer `tr` with `dv_rem` km/s and `t_rem` s left.
    #[inline]
    pub fn of_transfer(self, tr: &Transfer, dv_rem: f64, t_rem: f64) -> f64 {
        match self {
            Score::Dv => tr.dv_km_s,
            Score::Time => tr.dt_s,
            Score::Ratio => tr.ratio(dv_rem, t_rem),
        }
    }
}

/// The reserve-aware greedy rule: among valid debris whose post-visit Δv still covers the return
/// lower bound, the minimum score (ties to the lowest index); else refuel if valid; else the
/// valid debris of minimum score; `None` if nothing is valid.
pub fn greedy_action(env: &AdrEnv, score: Score) -> Option<usize> {
    let mask = env.action_masks();
    let n = env.n_debris();
    greedy_rule(
        n,
        (env.dv_rem_km_s(), env.t_rem_s()),
        score,
        |k| mask[k].then(|| env.transfers()[k]),
        |k| env.return_lower_bound(k),
        || mask[n],
    )
}

/// [`greedy_action`] in the state of a [`Replay`]: the same choice (tested), from the transfers
/// of the debris not yet visited and the refuel's validity alone, without the env's mask and
/// transfer table (what completing plans in a search needs).
pub fn greedy_replay_action(r: &Replay<'_>, score: Score) -> Option<usize> {
    let n = r.n_debris();
    greedy_rule(
        n,
        (r.dv_rem_km_s(), r.t_rem_s()),
        score,
        |k| r.transfer(k),
        |k| r.return_lower_bound(k),
        || r.transfer(n).is_some(),
    )
}

/// [`greedy_action`]'s rule over `n` debris with `(dv, t_rem)` left, whatever answers the
/// questions: `transfer(k)`, debris `k`'s transfer where it is valid; `lower_bound(k)`, the
/// least Δv of a return from it; `refuel_valid()`, whether a refuel is valid (asked only when
/// no valid debris keeps the return reserve).
fn greedy_rule(
    n: usize,
    (dv, t_rem): (f64, f64),
    score: Score,
    transfer: impl Fn(usize) -> Option<Transfer>,
    lower_bound: impl Fn(usize) -> f64,
    refuel_valid: impl FnOnce() -> bool,
) -> Option<usize> {
    // (score, debris) of the best debris that keeps the return reserve, and of the best at all
    let mut safe: Option<(f64, usize)> = None;
    let mut any: Option<(f64, usize)> = None;
    for k in 0..n {
        let Some(tr) = transfer(k) else {
            continue;
        };
        let s = score.of_transfer(&tr, dv, t_rem);
        if any.is_none_or(|(b, _)| s < b) {
            any = Some((s, k));
        }
        let short_of_reserve = dv - tr.dv_km_s < lower_bound(k);
        if !short_of_reserve && safe.is_none_or(|(b, _)| s < b) {
            safe = Some((s, k));
        }
    }
    let pick = |best: Option<(f64, usize)>| best.map(|(_, k)| k);
    pick(safe).or_else(|| if refuel_valid() { Some(n) } else { pick(any) })
}

/// The greedy rule over `score` from `r`'s state to the end of the mission, on `r`
/// ([`greedy_replay_action`] at each step): the sum of rewards, the actions appended to `plan`.
pub fn greedy_replay_completion(
    r: &mut Replay<'_>,
    score: Score,
    mut plan: Option<&mut Vec<usize>>,
) -> f64 {
    let mut total = 0.0;
    while let Some(a) = greedy_replay_action(r, score) {
        total += r.step(a).expect("greedy picks a valid action");
        if let Some(p) = plan.as_deref_mut() {
            p.push(a);
        }
    }
    total
}

/// Greedy planner over a [`Score`].
#[derive(Clone, Copy, Debug)]
pub struct Greedy(pub Score);

impl Planner for Greedy {
    fn act(&mut self, env: &AdrEnv) -> Option<usize> {
        greedy_action(env, self.0)
    }
}

/// The literal brief: the cheapest valid debris by Δv; refuel only when no debris is valid.
#[derive(Clone, Copy, Debug, Default)]
pub struct NaiveDv;

impl Planner for NaiveDv {
    fn act(&mut self, env: &AdrEnv) -> Option<usize> {
        let n = env.n_debris();
        let mask = env.action_masks();
        let mut best: Option<(f64, usize)> = None;
        for k in valid_actions(&mask[..n]) {
            let s = env.transfers()[k].dv_km_s;
            if best.is_none_or(|(b, _)| s < b) {
                best = Some((s, k));
            }
        }
        best.map(|(_, k)| k)
            .or(if mask[n] { Some(n) } else { None })
    }
}

/// Uniformly random valid action, seeded per episode.
#[derive(Clone, Debug)]
pub struct RandomValid {
    rng: ChaCha8Rng,
}

impl RandomValid {
    /// A random planner with seed `seed` (reseeded by `begin_episode`).
    pub fn new(seed: u64) -> Self {
        RandomValid {
            rng: ChaCha8Rng::seed_from_u64(seed),
        }
    }
}

impl Planner for RandomValid {
    fn begin_episode(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
    }
    fn act(&mut self, env: &AdrEnv) -> Option<usize> {
        let valid: Vec<usize> = valid_actions(env.action_masks()).collect();
        if valid.is_empty() {
            None
        } else {
            Some(valid[self.rng.random_range(0..valid.len())])
        }
    }
}

/// Sum of rewards of following the greedy `score` planner from `env`'s state to the end (on a
/// [`Replay`]: the env is not stepped; the same actions as stepping it with [`greedy_action`]).
pub fn greedy_return(env: &AdrEnv, score: Score) -> f64 {
    greedy_replay_completion(&mut env.replay(), score, None)
}

/// One-step lookahead ("pilot method", spec §8.1): for the `top_k` valid debris by the base score,
/// plus refuel when valid, simulate the greedy base planner to the end and take the best return
/// (strictly better by 1e-9 replaces; earlier candidates win ties).
#[derive(Clone, Copy, Debug)]
pub struct Rollout {
    /// Base score (ratio in the spec).
    pub score: Score,
    /// How many debris candidates to simulate (8 in the spec).
    pub top_k: usize,
}

impl Default for Rollout {
    fn default() -> Self {
        Rollout {
            score: Score::Ratio,
            top_k: 8,
        }
    }
}

impl Planner for Rollout {
    fn act(&mut self, env: &AdrEnv) -> Option<usize> {
        let n = env.n_debris();
        let mask = env.action_masks();
        if !mask.iter().any(|&m| m) {
            return None;
        }
        let mut idx: Vec<(f64, usize)> = valid_actions(&mask[..n])
            .map(|k| (self.score.of(env, k), k))
            .collect();
        idx.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut cands: Vec<usize> = idx.iter().take(self.top_k).map(|&(_, k)| k).collect();
        if mask[n] {
            cands.push(n);
        }
        let mut best: Option<(f64, usize)> = None;
        for a in cands {
            let mut e = env.clone();
            let s = e.step(a);
            let mut v = s.reward;
            if !s.terminated {
                v += greedy_return(&e, self.score);
            }
            if best.is_none_or(|(bv, _)| v > bv + 1e-9) {
                best = Some((v, a));
            }
        }
        best.map(|(_, a)| a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{EnvConfig, Scenario};
    use crate::planner::run_episode;

    #[test]
    fn planners_only_take_valid_actions_and_finish() {
        let mut env = AdrEnv::new(EnvConfig::for_scenario(Scenario::ReducedTime), 5).unwrap();
        let planners: Vec<Box<dyn Planner>> = vec![
            Box::new(Greedy(Score::Ratio)),
            Box::new(Greedy(Score::Dv)),
            Box::new(Greedy(Score::Time)),
            Box::new(NaiveDv),
            Box::new(RandomValid::new(1)),
            Box::new(Rollout::default()),
        ];
        for mut p in planners {
            env.reset_seeded(3);
            let out = run_episode(&mut env, p.as_mut(), None);
            assert!(!out.invalid_action);
            assert!(env.is_done());
            assert!(out.visits > 0);
        }
    }

    /// The greedy rule on a replay takes the actions stepping the env with `greedy_action`
    /// takes, with the same return, from the first state and from states part-way through, in
    /// every scenario, under domain randomisation and with the return reserve in the mask; for
    /// all three scores.
    #[test]
    fn greedy_on_a_replay_equals_greedy_on_the_env() {
        let cfgs = crate::env::config::every_variant();
        let mut refuels = 0;
        for (c, cfg) in cfgs.into_iter().enumerate() {
            for seed in 0..3u64 {
                let mut start = AdrEnv::new(cfg.clone(), 40 + seed).unwrap();
                for score in [Score::Ratio, Score::Dv, Score::Time] {
                    // from the first state, then after a few greedy-dv steps
                    for skip in [0, 3] {
                        let mut env = start.clone();
                        for _ in 0..skip {
                            if let Some(a) = greedy_action(&env, Score::Dv) {
                                env.step(a);
                            }
                        }
                        let mut plan = Vec::new();
                        let got =
                            greedy_replay_completion(&mut env.replay(), score, Some(&mut plan));
                        let (mut want, mut acts) = (0.0, Vec::new());
                        while let Some(a) = greedy_action(&env, score) {
                            want += env.step(a).reward;
                            acts.push(a);
                        }
                        assert!(env.is_done(), "config {c}, seed {seed}");
                        assert_eq!(
                            plan, acts,
                            "config {c}, seed {seed}, {score:?}, skip {skip}"
                        );
                        assert_eq!(got, want, "config {c}, seed {seed}, {score:?}, skip {skip}");
                        refuels += acts.iter().filter(|&&a| a == env.n_debris()).count();
                    }
                    assert_eq!(greedy_return(&start, score), {
                        let mut e = start.clone();
                        let mut r = 0.0;
                        while let Some(a) = greedy_action(&e, score) {
                            r += e.step(a).reward;
                        }
                        r
                    });
                }
                start.reset();
            }
        }
        // the refuel branch of the rule was taken
        assert!(refuels > 0);
    }

    #[test]
    fn rollout_is_at_least_as_good_as_its_base_on_average() {
        let cfg = EnvConfig::for_scenario(Scenario::Nominal);
        let mut env = AdrEnv::new(cfg, 0).unwrap();
        let (mut g, mut r) = (0.0, 0.0);
        for seed in 0..3 {
            env.reset_seeded(seed);
            let mut e2 = env.clone();
            g += run_episode(&mut env, &mut Greedy(Score::Ratio), None).reward;
            r += run_episode(&mut e2, &mut Rollout::default(), None).reward;
        }
        assert!(r >= g, "rollout {r} < greedy {g}");
    }
}
