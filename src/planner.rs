//! The one interface every planner implements: given the environment's state,
//! choose an action. Heuristics, MCTS and PPO policies all implement it, and the
//! evaluator runs anything that does.

use crate::env::{AdrEnv, PlaneMode};

/// A mission planner.
pub trait Planner: Send {
    /// Called before each episode with the case's seed (planners with randomness reseed from it).
    fn begin_episode(&mut self, _seed: u64) {}

    /// Choose an action for the current state; `None` when no action is valid.
    /// Must return only actions whose mask entry is true.
    fn act(&mut self, env: &AdrEnv) -> Option<usize>;
}

/// One step of a recorded plan.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct TraceStep {
    /// 0-based step.
    pub step: usize,
    /// Action taken (N = refuel).
    pub action: usize,
    /// Δv of the step, m/s.
    pub dv_m_s: f64,
    /// Duration of the step, s (without the refuel dwell).
    pub dt_s: f64,
    /// Mission time after the step, s.
    pub t_s: f64,
    /// Δv left after the step, m/s.
    pub dv_left_m_s: f64,
    /// Co-elliptic (phasing) altitude, km.
    pub h_coe_km: f64,
    /// Plane-change mode.
    pub plane_mode: PlaneMode,
    /// Reward of the step.
    pub reward: f64,
}

/// What an episode achieved.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct EpisodeOutcome {
    /// Debris visited.
    pub visits: usize,
    /// Refuels.
    pub refuels: usize,
    /// Sum of rewards.
    pub reward: f64,
    /// Steps taken.
    pub steps: usize,
    /// Total Δv spent, km/s.
    pub dv_used_km_s: f64,
    /// Mission time used, s.
    pub t_used_s: f64,
    /// The planner returned a masked action (a bug in the planner).
    pub invalid_action: bool,
}

/// Run `planner` on `env` from its current state to the end of the episode (at most 2N+2 steps).
/// With `trace`, every step is appended to it.
pub fn run_episode(
    env: &mut AdrEnv,
    planner: &mut dyn Planner,
    mut trace: Option<&mut Vec<TraceStep>>,
) -> EpisodeOutcome {
    let mut out = EpisodeOutcome::default();
    let max_steps = 2 * env.n_debris() + 2;
    while !env.is_done() && out.steps < max_steps {
        let Some(a) = planner.act(env) else { break };
        let s = env.step(a);
        if s.info.invalid_action {
            out.invalid_action = true;
            break;
        }
        out.reward += s.reward;
        out.dv_used_km_s += s.info.dv_used_km_s;
        if a < env.n_debris() {
            out.visits += 1;
        } else {
            out.refuels += 1;
        }
        if let Some(tr) = trace.as_deref_mut() {
            tr.push(TraceStep {
                step: out.steps,
                action: a,
                dv_m_s: s.info.dv_used_km_s * 1e3,
                dt_s: s.info.dt_used_s,
                t_s: s.info.t_s,
                dv_left_m_s: s.info.dv_rem_km_s * 1e3,
                h_coe_km: s.info.h_coe_km,
                plane_mode: s.info.plane_mode,
                reward: s.reward,
            });
        }
        out.steps += 1;
        if s.terminated || s.truncated {
            break;
        }
    }
    out.t_used_s = env.t_s();
    out
}

/// Indices of the true entries of a mask.
pub fn valid_actions(mask: &[bool]) -> impl Iterator<Item = usize> + '_ {
    mask.iter().enumerate().filter(|(_, m)| **m).map(|(i, _)| i)
}
