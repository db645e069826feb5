//! The one interface every planner implements: given the environment's state,
//! choose an action. Heuristics, MCTS, search and PPO policies all implement it,
//! and the evaluator runs anything that does. Beside it: [`PlannerFactory`]
//! (one planner per episode, shared across threads) and [`PolicyNet`], the
//! batched network interface through which search uses a trained policy
//! without importing burn (the `ppo` module implements it).

use crate::env::{AdrEnv, EnvConfig, ObsLayout, PlaneMode};
use crate::error::Result;

/// A mission planner.
pub trait Planner: Send {
    /// Called before each episode with the case's seed (planners with randomness reseed from it).
    fn begin_episode(&mut self, _seed: u64) {}

    /// Choose an action for the current state; `None` when no action is valid.
    /// Must return only actions whose mask entry is true.
    fn act(&mut self, env: &AdrEnv) -> Option<usize>;

    /// The search's distribution over the actions (`n_debris + 1` entries summing to 1, zero on
    /// masked actions) at its last decision, for planners that have one: PUCT's root visit
    /// counts, the beam's first actions as good as its plan's. Learning from search trains
    /// toward it (`distill.target = "visits"`).
    fn last_policy(&self) -> Option<Vec<f32>> {
        None
    }

    /// Gumbel MuZero's improved policy at the last decision, for searches that have one:
    /// softmax(prior logits + σ(completed Q)) over the valid actions (zero on masked ones), the
    /// prior shifted toward the actions whose searched value is high (Danihelka et al., 2022).
    /// Learning from search can train toward it (`distill.target = "improved"`).
    fn last_improved_policy(&self) -> Option<Vec<f32>> {
        None
    }
}

/// Builds one planner per episode; shared across threads.
pub trait PlannerFactory: Send + Sync {
    /// Label in tables and files (planner name with its non-default parameters, or checkpoint name).
    fn label(&self) -> String;
    /// A fresh planner.
    fn build(&self) -> Box<dyn Planner>;
    /// Check that the planner can act in environments of `cfg` (e.g. observation size).
    ///
    /// # Errors
    /// An error naming the mismatch.
    fn check(&self, _cfg: &EnvConfig) -> Result<()> {
        Ok(())
    }
}

/// A check of an environment config (see [`PlannerFactory::check`]).
pub type ConfigCheck = dyn Fn(&EnvConfig) -> Result<()> + Send + Sync;

/// A factory from a closure.
pub struct FnFactory<F: Fn() -> Box<dyn Planner> + Send + Sync> {
    label: String,
    make: F,
    check: Option<Box<ConfigCheck>>,
}

impl<F: Fn() -> Box<dyn Planner> + Send + Sync> FnFactory<F> {
    /// Factory labelled `label` that calls `make`.
    pub fn new(label: impl Into<String>, make: F) -> Self {
        FnFactory {
            label: label.into(),
            make,
            check: None,
        }
    }

    /// The same factory with a [`PlannerFactory::check`].
    pub fn with_check(
        mut self,
        check: impl Fn(&EnvConfig) -> Result<()> + Send + Sync + 'static,
    ) -> Self {
        self.check = Some(Box::new(check));
        self
    }
}

impl<F: Fn() -> Box<dyn Planner> + Send + Sync> PlannerFactory for FnFactory<F> {
    fn label(&self) -> String {
        self.label.clone()
    }
    fn build(&self) -> Box<dyn Planner> {
        (self.make)()
    }
    fn check(&self, cfg: &EnvConfig) -> Result<()> {
        self.check.as_ref().map_or(Ok(()), |c| c(cfg))
    }
}

/// A trained policy-value network as search sees it: masked logits and values for a batch of
/// observations. `ppo` implements it over its burn models; search never imports burn.
pub trait PolicyNet: Send {
    /// Evaluate `batch` observations laid out row-major in `obs` (`batch × obs_size`): `logits`
    /// is cleared and filled with `batch × n_actions` values, `values` with `batch` value estimates.
    fn evaluate(&mut self, obs: &[f32], batch: usize, logits: &mut Vec<f32>, values: &mut Vec<f32>);

    /// The logits of [`evaluate`](Self::evaluate) alone, for callers that never read the
    /// values (acting, completions); a network may skip its value head.
    fn logits(&mut self, obs: &[f32], batch: usize, logits: &mut Vec<f32>) {
        let mut values = Vec::new();
        self.evaluate(obs, batch, logits, &mut values);
    }

    /// The logits of [`logits`](Self::logits) for the actions `mask` allows (`batch ×
    /// n_actions` entries, as the logits); the others may be anything (a network that scores
    /// each action from its own part of the observation can skip them). For callers that read
    /// only the allowed actions' logits (a masked argmax).
    fn masked_logits(&mut self, obs: &[f32], mask: &[bool], batch: usize, logits: &mut Vec<f32>) {
        let _ = mask;
        self.logits(obs, batch, logits);
    }

    /// The observation the network reads (the spec's unless it says otherwise).
    fn layout(&self) -> ObsLayout {
        ObsLayout::Spec
    }
}

/// Hands out [`PolicyNet`] instances (one per planner, so threads never share one); shared across
/// threads. A loaded checkpoint is one.
pub trait NetSource: Send + Sync {
    /// Short name for labels (the checkpoint's run name).
    fn name(&self) -> String;
    /// A network to evaluate with.
    fn instance(&self) -> Box<dyn PolicyNet>;
    /// Check that the network fits environments of `cfg`.
    ///
    /// # Errors
    /// An error naming the mismatch.
    fn check(&self, cfg: &EnvConfig) -> Result<()>;
}

/// The valid action of highest logit (ties: the lowest index); `None` if nothing is valid.
pub fn masked_argmax(logits: &[f32], mask: &[bool]) -> Option<usize> {
    let mut best: Option<(f32, usize)> = None;
    for a in valid_actions(mask) {
        if best.is_none_or(|(b, _)| logits[a] > b) {
            best = Some((logits[a], a));
        }
    }
    best.map(|(_, a)| a)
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
    /// The actions played, in order (the plan; the environment is deterministic, so replaying
    /// them on the same case reproduces the episode).
    pub actions: Vec<usize>,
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
        out.actions.push(a);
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
