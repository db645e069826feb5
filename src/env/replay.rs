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
        let t_rem = self.mission.duration_s - self.p.t;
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
            || self.p.dv_rem - tr.dv_km_s >= self.tables.objects[a].lb_return;
        reserve_ok.then_some(tr)
    }

    /// Greedy-ratio's cost of action `a` here ([`Transfer::ratio`]), if `a` is valid.
    pub fn ratio_cost(&self, a: usize) -> Option<f64> {
        let t_rem = self.mission.duration_s - self.p.t;
        Some(self.transfer(a)?.ratio(self.p.dv_rem, t_rem))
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

    /// Δv left, km/s.
    pub fn dv_rem_km_s(&self) -> f64 {
        self.p.dv_rem
    }

    /// Resource slack: the fractions of Δv and time left, summed (as [`crate::search::slack`]).
    pub fn slack(&self) -> f64 {
        self.p.dv_rem / self.mission.dv_max_km_s
            + (self.mission.duration_s - self.p.t) / self.mission.duration_s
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
