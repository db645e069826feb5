//! Search planners over whole missions: [`beam`] search over partial plans (with
//! an optional [`local`] search on its best plan), [`rollout`] (Bertsekas' one-step
//! lookahead with any base policy), and [`puct`] (AlphaZero-style tree search with
//! a network prior, optionally a Gumbel root with Sequential Halving).
//!
//! The environment is deterministic: the same actions from the same state give
//! the same mission, bit for bit. A plan found once by search can therefore be
//! replayed; [`beam`] searches once at the start of an episode and then plays
//! its best plan step by step ([`PlanCursor`]), and [`rollout`] keeps the best
//! complete plan it has seen (the "fortified" rollout), so neither can end below
//! a plan it found.
//!
//! Completions of partial plans go through a [`Base`] policy: a greedy
//! heuristic, or a trained network through [`PolicyNet`], whose completions of
//! many states are stepped together and evaluated in one batched forward pass
//! per step. This module needs only `env`, `planner` and `baselines`; never burn.

pub mod beam;
pub mod local;
pub mod puct;
pub mod rollout;

use std::sync::Arc;

use crate::baselines::{Score, greedy_replay_completion};
use crate::env::AdrEnv;
use crate::planner::{NetSource, PolicyNet, masked_argmax, valid_actions};

pub use beam::{Beam, BeamConfig};
pub use puct::{Backup, Puct, PuctConfig, RootRule};
pub use rollout::{PolicyRollout, RolloutConfig};

/// The policy that completes a partial plan to the end of the mission.
#[derive(Clone)]
pub enum BaseSpec {
    /// The reserve-aware greedy rule over a score.
    Greedy(Score),
    /// The argmax of a trained network.
    Net(Arc<dyn NetSource>),
}

impl std::fmt::Debug for BaseSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BaseSpec::Greedy(s) => write!(f, "Greedy({s:?})"),
            BaseSpec::Net(n) => write!(f, "Net({})", n.name()),
        }
    }
}

impl BaseSpec {
    /// A base policy ready to run (a network instance of its own).
    pub fn build(&self) -> Base {
        match self {
            BaseSpec::Greedy(s) => Base::Greedy(*s),
            BaseSpec::Net(n) => Base::Net(NetBatch::new(n.instance())),
        }
    }
}

/// A network with its host buffers, evaluating batches of environments.
pub struct NetBatch {
    net: Box<dyn PolicyNet>,
    obs: Vec<f32>,
    /// The masks of the last batch, row-major (passes without values).
    masks: Vec<bool>,
    /// Logits of the last batch, row-major.
    pub logits: Vec<f32>,
    /// Values of the last batch.
    pub values: Vec<f32>,
    /// Forward passes made.
    pub passes: usize,
}

impl NetBatch {
    /// Wrap a network.
    pub fn new(net: Box<dyn PolicyNet>) -> Self {
        NetBatch {
            net,
            obs: Vec::new(),
            masks: Vec::new(),
            logits: Vec::new(),
            values: Vec::new(),
            passes: 0,
        }
    }

    /// Evaluate the observations of `envs` in one forward pass; results in `logits` / `values`.
    pub fn evaluate<'a>(&mut self, envs: impl ExactSizeIterator<Item = &'a AdrEnv>) {
        self.pass(envs, true);
    }

    /// [`evaluate`](Self::evaluate) without the values (`values` is left empty), and only for
    /// the actions each env's mask allows: the other logits may be anything
    /// ([`PolicyNet::masked_logits`]), for callers that read the allowed ones alone.
    pub fn evaluate_logits<'a>(&mut self, envs: impl ExactSizeIterator<Item = &'a AdrEnv>) {
        self.pass(envs, false);
    }

    fn pass<'a>(&mut self, envs: impl ExactSizeIterator<Item = &'a AdrEnv>, with_values: bool) {
        let b = envs.len();
        self.values.clear();
        if b == 0 {
            self.logits.clear();
            return;
        }
        let layout = self.net.layout();
        let mut os = 0;
        self.masks.clear();
        for (r, e) in envs.enumerate() {
            if r == 0 {
                os = e.obs_size_as(layout);
                self.obs.resize(b * os, 0.0);
            }
            e.write_observation_as(layout, &mut self.obs[r * os..(r + 1) * os]);
            if !with_values {
                self.masks.extend_from_slice(e.action_masks());
            }
        }
        let obs = &self.obs[..b * os];
        if with_values {
            self.net
                .evaluate(obs, b, &mut self.logits, &mut self.values);
        } else {
            self.net
                .masked_logits(obs, &self.masks, b, &mut self.logits);
        }
        self.passes += 1;
    }
}

/// A base policy, ready to complete states.
pub enum Base {
    /// Greedy over a score.
    Greedy(Score),
    /// A network's argmax.
    Net(NetBatch),
}

impl Base {
    /// Run the base policy from each of `envs` to the end of its mission. Returns each env's sum
    /// of rewards from its state on; with `plans`, appends the actions taken to `plans[i]`.
    /// Network completions are stepped together: one batched forward pass per step, on the
    /// envs themselves (left at the end); greedy ones on a [`Replay`](crate::env::Replay) of
    /// each (the envs are left as they were).
    pub fn complete(
        &mut self,
        envs: &mut [AdrEnv],
        mut plans: Option<&mut [Vec<usize>]>,
    ) -> Vec<f64> {
        let mut ret = vec![0.0; envs.len()];
        let alive = |e: &AdrEnv| !e.is_done() && e.action_masks().iter().any(|&m| m);
        match self {
            Base::Greedy(score) => {
                // on a replay of each state: the same actions as stepping the env with
                // greedy_action, without its mask and transfer table at every step
                for (i, e) in envs.iter().enumerate() {
                    let plan = plans.as_deref_mut().map(|p| &mut p[i]);
                    ret[i] = greedy_replay_completion(&mut e.replay(), *score, plan);
                }
            }
            Base::Net(nb) => {
                let mut active: Vec<usize> = (0..envs.len()).filter(|&i| alive(&envs[i])).collect();
                while !active.is_empty() {
                    nb.evaluate_logits(active.iter().map(|&i| &envs[i]));
                    let na = nb.logits.len() / active.len();
                    for (r, &i) in active.iter().enumerate() {
                        let e = &mut envs[i];
                        let a = masked_argmax(&nb.logits[r * na..(r + 1) * na], e.action_masks())
                            .expect("alive env has a valid action");
                        ret[i] += e.step(a).reward;
                        if let Some(p) = plans.as_deref_mut() {
                            p[i].push(a);
                        }
                    }
                    active.retain(|&i| alive(&envs[i]));
                }
            }
        }
        ret
    }
}

/// A copy of `env` whose transfer table is computed at every step together with the mask, in
/// one pass, for search that reads the observation at nearly every state it visits (PUCT node
/// evaluations, rollout candidates). Decisions are the same either way; only the work differs.
/// Beam search keeps the lazy default: its greedy completions profit from the per-object rows
/// the lazy path caches, which the eager path does not build (measured: 20–60 % slower eager).
pub fn search_copy(env: &AdrEnv) -> AdrEnv {
    let mut e = env.clone();
    e.set_eager_transfers(true);
    e
}

/// A complete plan from some state: its actions and the sum of their rewards.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Plan {
    /// Actions from the state the plan starts in.
    pub actions: Vec<usize>,
    /// Sum of rewards of the plan.
    pub reward: f64,
}

/// What identifies a state of an episode: its step count, the object the servicer is at, the
/// visited set, and the exact time and Δv left (two different histories practically never
/// share all of them; a deterministic replay of one history always does).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Waypoint {
    steps: usize,
    object: usize,
    t_s: u64,
    dv_km_s: u64,
    visited: Vec<bool>,
}

impl Waypoint {
    /// The waypoint of `env`'s current state.
    pub fn of(env: &AdrEnv) -> Self {
        Waypoint {
            steps: env.steps(),
            object: env.current_object(),
            t_s: env.t_s().to_bits(),
            dv_km_s: env.dv_rem_km_s().to_bits(),
            visited: env.visited().to_vec(),
        }
    }
}

/// Replays a plan found from a state of an episode, checking that the episode is still on it:
/// each state the plan passes through is recorded when the cursor is made, and the plan's next
/// action is offered only in that state. An episode that leaves the plan (another action was
/// played, as when a DAgger student overrules its expert) gets `None`, and the planner
/// searches again from where the episode is.
#[derive(Clone, Debug, Default)]
pub struct PlanCursor {
    plan: Plan,
    /// The state before each action of the plan (fewer where an action would be invalid).
    path: Vec<Waypoint>,
}

impl PlanCursor {
    /// Follow `plan`, which starts at `env`'s current state.
    pub fn new(plan: Plan, env: &AdrEnv) -> Self {
        // the env's own copy: its transfer mode, so the replay is what the episode will do
        let mut e = env.clone();
        let mut path = Vec::with_capacity(plan.actions.len());
        for &a in &plan.actions {
            path.push(Waypoint::of(&e));
            if e.is_done() || !e.action_masks()[a] {
                break;
            }
            e.step(a);
        }
        PlanCursor { plan, path }
    }

    /// The plan's action for `env`'s state, if `env` is in a state of the plan and the action
    /// is valid there.
    pub fn next(&self, env: &AdrEnv) -> Option<usize> {
        let first = self.path.first()?;
        let k = env.steps().checked_sub(first.steps)?;
        if self.path.get(k)? != &Waypoint::of(env) {
            return None;
        }
        let a = *self.plan.actions.get(k)?;
        env.action_masks()[a].then_some(a)
    }
}

/// Resource slack of a state: the fractions of Δv and time left, summed (ties in search go to
/// the larger).
pub fn slack(env: &AdrEnv) -> f64 {
    let m = env.mission();
    env.dv_rem_km_s() / m.dv_max_km_s + env.t_rem_s() / m.duration_s
}

/// The actions search expands from `env`: every valid action, or with `top_k > 0` the `top_k`
/// valid debris of lowest greedy-ratio score (ties to the lower index) plus refuel when valid.
pub fn candidates(env: &AdrEnv, top_k: usize) -> Vec<usize> {
    let mask = env.action_masks();
    if top_k == 0 {
        return valid_actions(mask).collect();
    }
    let n = env.n_debris();
    let mut idx: Vec<(f64, usize)> = valid_actions(&mask[..n])
        .map(|k| (Score::Ratio.of(env, k), k))
        .collect();
    idx.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut out: Vec<usize> = idx.iter().take(top_k).map(|&(_, k)| k).collect();
    if mask[n] {
        out.push(n);
    }
    out
}

#[cfg(test)]
mod tests;
