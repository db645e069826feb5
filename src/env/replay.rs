//! [`Replay`]: an episode's state that steps by evaluating only the transfer it takes.
//!
//! [`AdrEnv::step`] recomputes the whole action mask after every step (N + 1 feasibility
//! tests), which is what a policy needs and what a search that replays thousands of variants of
//! one plan does not: it needs only whether the plan's next action is valid and what it costs.
//! A `Replay` answers exactly that, with the env's own choice ([`Row::pick_feasible`], which is
//! [`Row::evaluate`]'s pick for the one target), so a plan valid under `Replay` is valid under [`AdrEnv`] step by step, with the same
//! times and Δv to the bit (tested against the env on random plans).
//!
//! [`Row::evaluate`]: crate::env::row::Row::evaluate
//! [`Row::pick_feasible`]: crate::env::row::Row::pick_feasible

use crate::env::formulas::{DV_TOL, T_TOL};
use crate::env::{AdrEnv, FieldTables, Mission, Progress, Transfer, max_steps};

/// A cheap copy of an episode's state for replaying plans (see the module docs).
#[derive(Debug)]
pub struct Replay<'a> {
    tables: &'a FieldTables,
    mission: Mission,
    max_steps: usize,
    p: Progress,
    done: bool,
}

impl AdrEnv {
    /// The current state as a [`Replay`].
    pub fn replay(&self) -> Replay<'_> {
        Replay {
            tables: &self.tables,
            mission: self.mission,
            max_steps: max_steps(self.cfg.n_debris),
            p: self.p.clone(),
            done: self.done,
        }
    }
}

impl Clone for Replay<'_> {
    fn clone(&self) -> Self {
        Replay {
            p: self.p.clone(),
            ..*self
        }
    }

    /// Reuses `self`'s visited buffer (through [`Progress`]'s `clone_from`).
    fn clone_from(&mut self, other: &Self) {
        self.tables = other.tables;
        self.mission = other.mission;
        self.max_steps = other.max_steps;
        self.p.clone_from(&other.p);
        self.done = other.done;
    }
}

impl Replay<'_> {
    /// The transfer action `a` would take, if `a` is valid here (the env's mask entry).
    pub fn transfer(&self, a: usize) -> Option<Transfer> {
        let n = self.n_debris();
        if self.done || a > n || !self.p.may_target(a) {
            return None;
        }
        let phys = &self.tables.phys;
        let extra = if a == n { phys.refuel_dwell_s } else { 0.0 };
        let t_rem = self.t_rem_s();
        let tr = self.tables.row(self.p.at).pick_feasible(
            self.tables,
            a,
            self.p.t,
            self.p.dv_rem,
            t_rem,
            extra,
        )?;
        let reserve_ok = a == n
            || !phys.reserve_return
            || self.p.dv_rem - tr.dv_km_s >= self.return_lower_bound(a);
        reserve_ok.then_some(tr)
    }

    /// Whether stepping the debris `actions` from here, in order, must meet an action that is
    /// not valid where it comes (up to the first action that is not a debris, where the
    /// answer is `false`): the least Δv and the least duration of each transfer
    /// ([`Row::least`], over the pairs the actions make when all are valid) add up to more
    /// than what is left. A valid step costs at least those and at most what is left plus the
    /// fit test's tolerance, so a sequence with no invalid action cannot exceed it. Only
    /// bounds: `false` says nothing. Builds the rows of the objects passed through.
    ///
    /// [`Row::least`]: crate::env::row::Row::least
    pub fn must_fail(&self, actions: impl IntoIterator<Item = usize>) -> bool {
        // beyond the fit test's tolerance, a margin for the sums' rounding
        const DV_MARGIN_KM_S: f64 = 1e-9;
        const T_MARGIN_S: f64 = 1e-6;
        let n = self.n_debris();
        let dv_cap = self.p.dv_rem + DV_TOL + DV_MARGIN_KM_S;
        let t_cap = self.t_rem_s() + T_TOL + T_MARGIN_S;
        let (mut at, mut dv, mut dt) = (self.p.at, 0.0, 0.0);
        for a in actions {
            if a >= n {
                return false;
            }
            let (ldv, ldt) = self.tables.row(at).least[a];
            dv += ldv;
            dt += ldt;
            if dv > dv_cap || dt > t_cap {
                return true;
            }
            at = a;
        }
        false
    }

    /// Greedy-ratio's cost of action `a` here ([`Transfer::ratio`]), if `a` is valid.
    pub fn ratio_cost(&self, a: usize) -> Option<f64> {
        Some(self.transfer(a)?.ratio(self.p.dv_rem, self.t_rem_s()))
    }

    /// Take action `a` if it is valid here, returning its reward; otherwise change nothing and
    /// return `None` (unlike [`AdrEnv::step`], which ends the episode).
    pub fn step(&mut self, a: usize) -> Option<f64> {
        let tr = self.transfer(a)?;
        let reward = self.p.advance(a, &tr, &self.tables.phys, &self.mission);
        // the env's other end, "no valid action left", needs the mask; a plan's next action
        // being valid is the proof that the episode went on
        self.done = self.p.n_visited == self.n_debris() || self.p.steps >= self.max_steps;
        Some(reward)
    }

    /// Whether debris `k` has been visited.
    pub fn visited(&self, k: usize) -> bool {
        self.p.visited[k]
    }

    /// Mission time elapsed, s.
    pub fn t_s(&self) -> f64 {
        self.p.t
    }

    /// Mission time left, s.
    pub fn t_rem_s(&self) -> f64 {
        self.mission.duration_s - self.p.t
    }

    /// The least Δv (km/s) that a return to the station from debris `k` can cost
    /// ([`AdrEnv::return_lower_bound`]).
    pub fn return_lower_bound(&self, k: usize) -> f64 {
        self.tables.objects[k].lb_return
    }

    /// Δv left, km/s.
    pub fn dv_rem_km_s(&self) -> f64 {
        self.p.dv_rem
    }

    /// Resource slack: the fractions of Δv and time left, summed (as [`crate::search::slack`]).
    pub fn slack(&self) -> f64 {
        self.p.dv_rem / self.mission.dv_max_km_s + self.t_rem_s() / self.mission.duration_s
    }

    /// Debris visited.
    pub fn visited_count(&self) -> usize {
        self.p.n_visited
    }

    /// Refuels made.
    pub fn n_refuel(&self) -> usize {
        self.p.n_refuel
    }

    /// Number of debris.
    pub fn n_debris(&self) -> usize {
        self.p.visited.len()
    }

    /// Whether the episode has ended (all debris visited, or the step limit reached).
    pub fn is_done(&self) -> bool {
        self.done
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use crate::env::{AdrEnv, EnvConfig, Scenario};

    /// Random valid plans stepped by the env and by a `Replay` side by side: the same valid
    /// actions, the same state bit for bit; invalid actions are refused by both.
    fn agrees_with_env(cfg: EnvConfig) {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for case in 0..12u64 {
            let mut env = AdrEnv::new(cfg.clone(), 100 + case).unwrap();
            let mut shadow = env.clone();
            while !env.is_done() {
                let r = shadow.replay();
                let n = env.n_debris();
                for a in 0..=n {
                    assert_eq!(
                        r.transfer(a).is_some(),
                        env.action_masks()[a],
                        "case {case}, step {}, action {a}",
                        env.steps()
                    );
                }
                let valid: Vec<usize> = (0..=n).filter(|&a| env.action_masks()[a]).collect();
                if valid.is_empty() {
                    break;
                }
                let a = valid[rng.random_range(0..valid.len())];
                let mut r = shadow.replay();
                let got = r.step(a).expect("valid action");
                let s = env.step(a);
                assert_eq!(got, s.reward);
                assert_eq!(r.t_s().to_bits(), env.t_s().to_bits());
                assert_eq!(r.dv_rem_km_s().to_bits(), env.dv_rem_km_s().to_bits());
                assert_eq!(r.visited_count(), env.visited_count());
                assert_eq!(r.n_refuel(), env.n_refuel());
                shadow.step(a);
            }
        }
    }

    #[test]
    fn replay_equals_the_env_on_random_plans_in_every_scenario() {
        for s in [
            Scenario::Nominal,
            Scenario::ReducedTime,
            Scenario::ReducedFuel,
        ] {
            agrees_with_env(EnvConfig::for_scenario(s));
        }
        agrees_with_env(EnvConfig {
            randomize: true,
            ..Default::default()
        });
        agrees_with_env(EnvConfig {
            reserve_return: true,
            scenario: Scenario::ReducedFuel,
            ..Default::default()
        });
    }

    /// `must_fail` is a sound bound: on random states and random debris sequences, whenever
    /// it says a sequence must meet an invalid action, stepping that sequence does; and it
    /// says so for some of them (long sequences from states with little left).
    #[test]
    fn must_fail_only_where_stepping_fails() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut said, mut tried) = (0, 0);
        for s in [
            Scenario::Nominal,
            Scenario::ReducedTime,
            Scenario::ReducedFuel,
        ] {
            for case in 0..6u64 {
                let mut env = AdrEnv::new(EnvConfig::for_scenario(s), 200 + case).unwrap();
                let n = env.n_debris();
                while !env.is_done() {
                    let r = env.replay();
                    for _ in 0..20 {
                        let len = rng.random_range(1..12);
                        let seq: Vec<usize> = (0..len).map(|_| rng.random_range(0..n)).collect();
                        tried += 1;
                        if r.must_fail(seq.iter().copied()) {
                            said += 1;
                            let mut x = r.clone();
                            let all_valid = seq.iter().all(|&a| x.step(a).is_some());
                            assert!(!all_valid, "{s:?}, case {case}, {seq:?}");
                        }
                    }
                    // a sequence through the station is judged only up to it
                    assert!(!r.must_fail([n, 0, 1]));
                    let valid: Vec<usize> = (0..=n).filter(|&a| env.action_masks()[a]).collect();
                    if valid.is_empty() {
                        break;
                    }
                    env.step(valid[rng.random_range(0..valid.len())]);
                }
            }
        }
        assert!(said > tried / 50 && said < tried, "{said} of {tried}");
    }

    #[test]
    fn replay_refuses_an_invalid_action_and_keeps_its_state() {
        let env = AdrEnv::new(EnvConfig::default(), 3).unwrap();
        let mut r = env.replay();
        let n = env.n_debris();
        // refuel before any visit, and an action out of range
        assert_eq!(r.step(n), None);
        assert_eq!(r.step(n + 1), None);
        let a = (0..n).find(|&a| env.action_masks()[a]).unwrap();
        assert!(r.step(a).is_some());
        let (t, dv) = (r.t_s(), r.dv_rem_km_s());
        assert_eq!(r.step(a), None, "a visited debris is refused");
        assert_eq!((r.t_s(), r.dv_rem_km_s(), r.visited_count()), (t, dv, 1));
    }
}
