//! One-step lookahead with a base policy (Bertsekas' rollout algorithm).
//!
//! At every decision each candidate action is tried on a copy of the
//! environment and the mission completed by the base policy; the action whose
//! reward plus completion is largest is played. With a network base, all
//! completions of one decision are stepped together, one batched forward pass
//! per step.
//!
//! Cost improvement: for a deterministic base policy the rollout never does
//! worse than the base policy itself. This implementation is also *fortified*:
//! it keeps the best complete plan found so far and follows it unless a
//! candidate's completion beats it, so its result is at least every plan it has
//! evaluated, even with candidates pruned by `top_k`.

use crate::env::AdrEnv;
use crate::planner::Planner;
use crate::search::{Base, BaseSpec, Plan, PlanCursor, candidates, search_copy};

/// Rollout settings.
#[derive(Clone, Debug)]
pub struct RolloutConfig {
    /// Candidate debris tried per decision, by greedy-ratio score (0 = every valid action).
    pub top_k: usize,
    /// The base policy.
    pub base: BaseSpec,
}

/// The best complete plan found so far and its value from the episode's current state on
/// (valid while the cursor confirms the episode is on the plan).
struct Stored {
    cursor: PlanCursor,
    value: f64,
}

/// The rollout planner.
pub struct PolicyRollout {
    cfg: RolloutConfig,
    base: Base,
    best: Option<Stored>,
}

impl PolicyRollout {
    /// A rollout planner.
    pub fn new(cfg: RolloutConfig) -> Self {
        let base = cfg.base.build();
        PolicyRollout {
            cfg,
            base,
            best: None,
        }
    }
}

impl Planner for PolicyRollout {
    fn begin_episode(&mut self, _seed: u64) {
        self.best = None;
    }

    fn act(&mut self, env: &AdrEnv) -> Option<usize> {
        let cands = candidates(env, self.cfg.top_k);
        if cands.is_empty() {
            return None;
        }
        let mut envs: Vec<AdrEnv> = Vec::with_capacity(cands.len());
        let mut rewards = Vec::with_capacity(cands.len());
        let root = search_copy(env);
        for &a in &cands {
            let mut e = root.clone();
            rewards.push(e.step(a).reward);
            envs.push(e);
        }
        let mut tails = vec![Vec::new(); cands.len()];
        let rets = self.base.complete(&mut envs, Some(&mut tails));
        let mut pick: Option<(f64, usize)> = None;
        for i in 0..cands.len() {
            let v = rewards[i] + rets[i];
            if pick.is_none_or(|(b, _)| v > b + 1e-9) {
                pick = Some((v, i));
            }
        }
        let (v, i) = pick.expect("at least one candidate");
        if let Some(st) = self.best.as_mut()
            && st.value + 1e-9 >= v
            && let Some(a) = st.cursor.next(env)
        {
            // no candidate beats the stored plan: follow it
            let mut e = env.clone();
            st.value -= e.step(a).reward;
            return Some(a);
        }
        let mut actions = vec![cands[i]];
        actions.extend_from_slice(&tails[i]);
        self.best = Some(Stored {
            cursor: PlanCursor::new(Plan { actions, reward: v }, env),
            value: v - rewards[i],
        });
        Some(cands[i])
    }
}
