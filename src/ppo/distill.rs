//! Learning from search: DAgger-style distillation of an expert planner into the policy.
//!
//! Each round collects `episodes` episodes on fresh training fields. At every state the expert
//! (any planner of the registry: `rollout`, `beam:width=16,top_k=8`, `puct:policy=…`) labels
//! the action it would take; the action actually played is the expert's with probability
//! `beta^round` and the policy's own (masked argmax) otherwise, so from the second round on the
//! dataset holds the states the policy itself reaches and the network learns to recover from its
//! own mistakes (Ross et al., 2011). The labelled states are aggregated over rounds (up to
//! `max_states`, oldest dropped first), and the network is trained for `epochs` passes of
//! masked cross-entropy toward the expert's action, plus `vf_coef` × the squared error of its
//! value head against the discounted return of the played trajectory. Episodes of a round are
//! stepped in lockstep (in chunks of at most 1024, which bounds the memory the live experts'
//! searches hold): one batched forward pass per step on this thread, the expert's labels and
//! the environment steps in parallel on all cores.
//!
//! This module never names a concrete planner: the caller (the `adr-train` binary, through the
//! registry) passes the expert as a [`PlannerFactory`].

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Bool, Int, Tensor, TensorData};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::env::{AdrEnv, EnvConfig, Scenario};
use crate::error::{Error, Result};
use crate::planner::{Planner, PlannerFactory};
use crate::ppo::checkpoint::{self, Meta};
use crate::ppo::config::{GradShards, LrSchedule, TrainConfig};
use crate::ppo::dist::{argmax_row, masked_log_probs};
use crate::ppo::metrics::{MetricsWriter, progress_message};
use crate::ppo::model::ActorCritic;
use crate::ppo::run_dir;
use crate::ppo::train::{announce_shards, evaluate_policy, forward_cpu, write_run_config};
use crate::ppo::update::{clip_global_norm, ensure_finite, param_ids, shard_blocks};

/// The `[distill]` section of a training config: when present, `adr-train` distils the expert
/// instead of running PPO.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DistillConfig {
    /// The expert, as a planner spec of the registry (`adr-eval --planners` syntax).
    pub expert: String,
    /// DAgger rounds.
    pub rounds: usize,
    /// Episodes collected per round.
    pub episodes: usize,
    /// Passes over the aggregated dataset per round.
    pub epochs: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Adam learning rate (of the first round, under `lr_schedule`).
    pub learning_rate: f64,
    /// `constant`, or `linear`: round r of R trains at `learning_rate` × (1 − r / R).
    pub lr_schedule: LrSchedule,
    /// Probability of playing the expert's action is `beta^round` (round 0: always the
    /// expert's, behaviour cloning; 1.0: every round).
    pub beta: f64,
    /// Weight of the value loss (target: discounted return of the played trajectory).
    pub vf_coef: f64,
    /// Most labelled states kept (oldest dropped first).
    pub max_states: usize,
    /// Present every training row with its debris in a fresh random order (rows of the
    /// observation, mask bits and the label permuted alike). The observation has no
    /// index-dependent feature, so this is an exact symmetry, and it spares a flat MLP from
    /// learning the same rule once per debris slot.
    pub permute_debris: bool,
    /// Missions the episodes are played on, in turn (episode k of a round on
    /// `scenarios[k % len]`, the env's randomisation off); empty: every episode on the env
    /// section as configured (its scenario, or its domain randomisation).
    pub scenarios: Vec<Scenario>,
    /// What the policy is trained toward: `action` (cross-entropy toward the expert's choice),
    /// `visits` (toward the search's distribution over actions, PUCT's root visit counts:
    /// AlphaZero's policy target) or `improved` (toward Gumbel MuZero's improved policy,
    /// softmax(prior logits + σ(completed Q))); the last two need a `puct` or `gumbel` expert.
    pub target: DistillTarget,
    /// Weight in the policy loss of a state where the policy's own choice, when it was
    /// collected, differed from the expert's label (1: every state alike; above 1 the states
    /// the policy got wrong count more, as a hard-example weight).
    pub disagreement_weight: f64,
    /// Row blocks each minibatch's gradient is computed in at once, as `ppo.grad_shards` (a
    /// count, or `"auto"`: from the minibatch's weight reuse and the thread count, resolved
    /// when the run starts and recorded in its `config.toml`). With one block the update runs
    /// on one core while the labelling before it runs on all of them.
    pub grad_shards: GradShards,
}

/// The policy target of a distillation (`distill.target`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DistillTarget {
    /// The expert's action.
    #[default]
    Action,
    /// The search's visit distribution ([`Planner::last_policy`]): PUCT's root visits, the
    /// beam's equally good first actions.
    Visits,
    /// Gumbel MuZero's improved policy, the prior's logits shifted by σ(completed Q)
    /// ([`Planner::last_improved_policy`]): a target weighted by the searched values, so a
    /// state where the search found a much better action than the prior's pulls harder than
    /// a near-tie.
    Improved,
}

impl DistillTarget {
    /// The search's distribution this target trains toward, read from `expert` after a
    /// decision; `None` for `action` (or a planner without one).
    fn distribution(self, expert: &dyn Planner) -> Option<Vec<f32>> {
        match self {
            DistillTarget::Action => None,
            DistillTarget::Visits => expert.last_policy(),
            DistillTarget::Improved => expert.last_improved_policy(),
        }
    }
}

impl Default for DistillConfig {
    fn default() -> Self {
        DistillConfig {
            expert: "rollout".into(),
            rounds: 10,
            episodes: 64,
            epochs: 10,
            batch_size: 256,
            learning_rate: 1e-3,
            lr_schedule: LrSchedule::Constant,
            beta: 0.5,
            vf_coef: 0.5,
            max_states: 200_000,
            permute_debris: true,
            scenarios: Vec::new(),
            target: DistillTarget::Action,
            disagreement_weight: 1.0,
            grad_shards: GradShards::Auto,
        }
    }
}

impl DistillConfig {
    /// Check every field.
    ///
    /// # Errors
    /// [`Error::Config`] naming the first bad field (`distill.…`).
    pub fn validate(&self) -> Result<()> {
        let f = |n: &str| format!("distill.{n}");
        if self.expert.trim().is_empty() {
            return Err(Error::config(
                f("expert"),
                "name a planner, e.g. \"rollout\"",
            ));
        }
        for (n, v) in [
            ("rounds", self.rounds),
            ("episodes", self.episodes),
            ("epochs", self.epochs),
            ("batch_size", self.batch_size),
            ("max_states", self.max_states),
        ] {
            if v == 0 {
                return Err(Error::config(f(n), "must be at least 1"));
            }
        }
        self.grad_shards.check(&f("grad_shards"), self.batch_size)?;
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return Err(Error::config(f("learning_rate"), "must be positive"));
        }
        if !(0.0..=1.0).contains(&self.beta) {
            return Err(Error::config(f("beta"), "must lie in [0, 1]"));
        }
        if !(self.vf_coef.is_finite() && self.vf_coef >= 0.0) {
            return Err(Error::config(f("vf_coef"), "must be >= 0"));
        }
        if !(self.disagreement_weight.is_finite() && self.disagreement_weight > 0.0) {
            return Err(Error::config(f("disagreement_weight"), "must be positive"));
        }
        Ok(())
    }

    /// The env config of each episode slot: `env` itself when `scenarios` is empty, else one
    /// per scenario (its Δv and duration: no randomisation, no override).
    pub fn env_configs(&self, env: &EnvConfig) -> Vec<EnvConfig> {
        if self.scenarios.is_empty() {
            return vec![env.clone()];
        }
        self.scenarios
            .iter()
            .map(|&scenario| EnvConfig {
                scenario,
                randomize: false,
                dv_max_km_s: None,
                duration_days: None,
                ..env.clone()
            })
            .collect()
    }
}

/// Labelled states, flat and row-major.
#[derive(Default)]
struct Dataset {
    obs: Vec<f32>,
    masks: Vec<bool>,
    labels: Vec<i64>,
    returns: Vec<f32>,
    /// Each state's weight in the policy loss (`disagreement_weight` where the policy's own
    /// choice differed from the label, else 1).
    weights: Vec<f32>,
    /// The search's distributions `[n, n_actions]` (`target = "visits"` or `"improved"`; else
    /// empty).
    targets: Vec<f32>,
}

impl Dataset {
    fn len(&self) -> usize {
        self.labels.len()
    }

    /// Append the labelled states of a round's episodes, each with the discounted (`gamma`)
    /// return of its played trajectory from that state on.
    fn append(&mut self, played: &Played, gamma: f32) {
        for e in &played.episodes {
            let mut ret = vec![0.0f32; e.rewards.len()];
            let mut acc = 0.0f32;
            for t in (0..e.rewards.len()).rev() {
                acc = e.rewards[t] + gamma * acc;
                ret[t] = acc;
            }
            self.obs.extend_from_slice(&e.obs);
            self.masks.extend_from_slice(&e.masks);
            self.labels.extend_from_slice(&e.labels);
            self.returns.extend_from_slice(&ret);
            self.weights.extend_from_slice(&e.weights);
            self.targets.extend_from_slice(&e.targets);
        }
    }

    /// Drop the oldest rows beyond `max`.
    fn keep_last(&mut self, max: usize, os: usize, na: usize) {
        let n = self.len();
        if n > max {
            let cut = n - max;
            self.obs.drain(..cut * os);
            self.masks.drain(..cut * na);
            self.labels.drain(..cut);
            self.returns.drain(..cut);
            self.weights.drain(..cut);
            if !self.targets.is_empty() {
                self.targets.drain(..cut * na);
            }
        }
    }
}

/// One distillation round's figures (a row of `metrics.csv`).
#[derive(Clone, Debug, Default, Serialize)]
pub struct RoundLog {
    /// Round (1-based).
    pub round: usize,
    /// Labelled states collected so far.
    pub step: u64,
    /// Mean visits of the round's played episodes.
    pub visits_mean: f64,
    /// Fraction of the round's states where the policy's argmax equalled the expert's label
    /// (before this round's training).
    pub agreement: f64,
    /// Mean cross-entropy of the last epoch (each state weighted as the policy loss weighs it).
    pub ce_loss: f64,
    /// Mean value loss of the last epoch.
    pub value_loss: f64,
    /// Held-out mean visits after the round.
    pub eval_visits_mean: f64,
    /// Wall-clock seconds of the round's three phases: playing and labelling its episodes,
    /// training on the aggregated states, and the held-out evaluation (with the checkpoint
    /// writes). The only columns a re-run does not repeat.
    pub seconds: [f64; 3],
}

impl RoundLog {
    /// The fields the progress line shows, with their labels.
    pub const PROGRESS: [(&'static str, &'static str); 2] = [
        ("distill/agreement", "agreement"),
        ("eval/visits_mean", "eval"),
    ];

    /// Every logged figure with its `metrics.csv` column name, in column order (step, and the
    /// rollout and eval columns, named as PPO's so `adr-eval curves` reads both).
    pub fn fields(&self) -> [(&'static str, f64); 10] {
        [
            ("step", self.step as f64),
            ("distill/round", self.round as f64),
            ("rollout/visits_mean", self.visits_mean),
            ("distill/agreement", self.agreement),
            ("distill/ce_loss", self.ce_loss),
            ("distill/value_loss", self.value_loss),
            ("eval/visits_mean", self.eval_visits_mean),
            ("time/collect_s", self.seconds[0]),
            ("time/train_s", self.seconds[1]),
            ("time/eval_s", self.seconds[2]),
        ]
    }
}

/// What a distillation did.
pub struct DistillSummary {
    /// Per round.
    pub rounds: Vec<RoundLog>,
    /// Best held-out mean visits.
    pub best_eval: f64,
    /// The final network.
    pub model: ActorCritic,
}

/// Append the observation and mask of one state with debris `perm[j]` moved to slot `j` (the
/// global features and the station's row stay), rows of any layout's width.
fn permute_row(obs: &[f32], mask: &[bool], perm: &[usize], o: &mut Vec<f32>, m: &mut Vec<bool>) {
    use crate::env::{N_CHASER, N_GLOBAL};
    let n = perm.len();
    let head = N_GLOBAL + N_CHASER;
    let per = (obs.len() - head) / (n + 1);
    debug_assert_eq!(obs.len(), head + per * (n + 1));
    o.extend_from_slice(&obs[..head]);
    for &p in perm {
        o.extend_from_slice(&obs[head + per * p..head + per * (p + 1)]);
    }
    o.extend_from_slice(&obs[head + per * n..]);
    permute_actions(mask, perm, m);
}

/// Append a row indexed by action (mask bits, a search's distribution) with debris `perm[j]`'s
/// entry moved to slot `j` (the refuel entry, last, stays).
fn permute_actions<T: Copy>(row: &[T], perm: &[usize], out: &mut Vec<T>) {
    out.extend(perm.iter().map(|&p| row[p]));
    out.push(row[perm.len()]);
}

/// An episode being played: its env, its expert, and what it has labelled so far.
struct Episode {
    env: AdrEnv,
    expert: Box<dyn Planner>,
    rng: ChaCha8Rng,
    data: EpisodeData,
}

/// A played episode's labelled states.
#[derive(Default)]
struct EpisodeData {
    obs: Vec<f32>,
    masks: Vec<bool>,
    labels: Vec<i64>,
    rewards: Vec<f32>,
    weights: Vec<f32>,
    targets: Vec<f32>,
}

/// A round's played episodes and their counts (summed over its chunks as they are, so a
/// round's figures do not depend on how it was chunked).
#[derive(Default)]
struct Played {
    episodes: Vec<EpisodeData>,
    /// States the expert labelled.
    labelled: usize,
    /// Of those, the states where the policy's argmax equalled the label.
    agreed: usize,
    /// Debris visited, summed over the played episodes.
    visits: f64,
}

impl Played {
    /// Fraction of the labelled states where the policy's argmax equalled the label.
    fn agreement(&self) -> f64 {
        self.agreed as f64 / self.labelled.max(1) as f64
    }

    /// Mean visits of the played episodes.
    fn visits_mean(&self) -> f64 {
        self.visits / self.episodes.len() as f64
    }
}

/// Episodes played in lockstep at most: a round of more is played in chunks of this many, one
/// after the other. Each live episode holds its env and its expert (a search planner with its
/// tree), 1.5-3 MB for PUCT over the object-wise network, so a round of 10 000 episodes in
/// one lockstep held 15 GB before its first label. Rounds of up to this many episodes (every
/// shipped config) play exactly as before.
const LOCKSTEP_MAX: usize = 1024;

/// Play round `round`'s `dc.episodes` episodes in lockstep chunks of at most `chunk`
/// ([`collect_chunk`]; [`LOCKSTEP_MAX`] in training) and pool their figures.
fn collect_round(
    model: &ActorCritic,
    expert: &dyn PlannerFactory,
    envs: &[EnvConfig],
    (dc, round): (&DistillConfig, usize),
    seed: impl Fn(usize) -> u64,
    device: &burn::tensor::Device,
    chunk: usize,
) -> Result<Played> {
    let mut all = Played {
        episodes: Vec::with_capacity(dc.episodes),
        ..Played::default()
    };
    for start in (0..dc.episodes).step_by(chunk) {
        let ks = start..(start + chunk).min(dc.episodes);
        let p = collect_chunk(model, expert, envs, (dc, round), ks, &seed, device)?;
        all.labelled += p.labelled;
        all.agreed += p.agreed;
        all.visits += p.visits;
        all.episodes.extend(p.episodes);
    }
    Ok(all)
}

/// Play episodes `ks` of round `round` in lockstep (episode k on `envs[k % len]` with
/// field seed `seed(k)`): at every state the expert labels its action (and, for a soft
/// `target`, its distribution), the state gets its loss weight (`disagreement_weight` where the
/// policy's masked argmax differs from the label), and the action played is the expert's with
/// probability `dc.beta^round`, else the policy's masked argmax. One batched forward pass of `model`
/// per step on this thread; the expert's labels and the env steps run on all cores.
fn collect_chunk(
    model: &ActorCritic,
    expert: &dyn PlannerFactory,
    envs: &[EnvConfig],
    (dc, round): (&DistillConfig, usize),
    ks: std::ops::Range<usize>,
    seed: &impl Fn(usize) -> u64,
    device: &burn::tensor::Device,
) -> Result<Played> {
    let p_expert = dc.beta.powi(round as i32);
    let soft = dc.target != DistillTarget::Action;
    let layout = model.layout();
    let (os, na) = (layout.obs_size(envs[0].n_debris), envs[0].n_debris + 1);
    let mut eps: Vec<Episode> = ks
        .map(|k| {
            let seed = seed(k);
            let mut planner = expert.build();
            planner.begin_episode(seed);
            Ok(Episode {
                env: AdrEnv::new(envs[k % envs.len()].clone(), seed)?,
                expert: planner,
                rng: ChaCha8Rng::seed_from_u64(seed ^ 0x5eed),
                data: EpisodeData::default(),
            })
        })
        .collect::<Result<_>>()?;
    let (mut agree, mut labelled) = (0usize, 0usize);
    loop {
        let live: Vec<usize> = (0..eps.len()).filter(|&i| !eps[i].env.is_done()).collect();
        if live.is_empty() {
            break;
        }
        let mut obs = vec![0.0f32; live.len() * os];
        for (j, &i) in live.iter().enumerate() {
            eps[i]
                .env
                .write_observation_as(layout, &mut obs[j * os..(j + 1) * os]);
        }
        let (logits, _) = forward_cpu(model, &obs, live.len(), device);
        let own: Vec<usize> = live
            .iter()
            .enumerate()
            .map(|(j, &i)| argmax_row(&logits[j * na..(j + 1) * na], eps[i].env.action_masks()))
            .collect();
        let mut pos = vec![None; eps.len()];
        for (j, &i) in live.iter().enumerate() {
            pos[i] = Some(j);
        }
        let stats: Vec<(bool, bool)> = eps
            .par_iter_mut()
            .enumerate()
            .filter_map(|(i, e)| pos[i].map(|j| (j, own[j], e)))
            .map(|(j, own, e)| {
                let o = &obs[j * os..(j + 1) * os];
                let Some(label) = e.expert.act(&e.env) else {
                    // no valid action: the env ends the episode on the next step
                    e.env.step(own);
                    return (false, false);
                };
                e.data.obs.extend_from_slice(o);
                e.data.masks.extend_from_slice(e.env.action_masks());
                e.data.labels.push(label as i64);
                e.data.weights.push(if own == label {
                    1.0
                } else {
                    dc.disagreement_weight as f32
                });
                if soft {
                    match dc.target.distribution(e.expert.as_ref()) {
                        Some(p) => e.data.targets.extend_from_slice(&p),
                        None => e
                            .data
                            .targets
                            .extend((0..na).map(|a| (a == label) as u8 as f32)),
                    }
                }
                let play = if e.rng.random::<f64>() < p_expert {
                    label
                } else {
                    own
                };
                let s = e.env.step(play);
                e.data.rewards.push(s.reward as f32);
                (true, own == label)
            })
            .collect();
        for (l, a) in stats {
            labelled += l as usize;
            agree += a as usize;
        }
    }
    Ok(Played {
        visits: eps.iter().map(|e| e.env.visited_count() as f64).sum(),
        agreed: agree,
        labelled,
        episodes: eps.into_iter().map(|e| e.data).collect(),
    })
}

/// `epochs` passes of minibatches over `data` (shuffled with `rng`; with `permute_debris`,
/// every row's debris in a fresh random order): masked cross-entropy toward the label (or the
/// search's distribution), each state weighted as `Dataset::weights` says, plus `vf_coef` ×
/// the value head's squared error against the return,
/// gradients clipped as PPO's, Adam at learning rate `lr`. Each minibatch's gradient is
/// computed in `shards` row blocks at once ([`shard_blocks`]; one block: the whole minibatch,
/// as before the setting existed, to the bit). Returns the model and the last epoch's mean
/// cross-entropy and value loss.
#[allow(clippy::too_many_arguments)]
fn train_round(
    mut model: ActorCritic,
    optim: &mut burn::optim::ModuleOptimizer,
    data: &Dataset,
    (dc, shards): (&DistillConfig, usize),
    cfg: &TrainConfig,
    ids: &[(burn::module::ParamId, usize)],
    rng: &mut ChaCha8Rng,
    lr: f64,
    ad: &burn::tensor::Device,
) -> (ActorCritic, f64, f64) {
    let (os, na) = (
        cfg.policy.observation.obs_size(cfg.env.n_debris),
        cfg.env.n_debris + 1,
    );
    let n = data.len();
    let mut idx: Vec<usize> = (0..n).collect();
    let n_debris = cfg.env.n_debris;
    let mut perm: Vec<usize> = (0..n_debris).collect();
    let (mut ce_sum, mut vl_sum, mut batches) = (0.0f64, 0.0f64, 0usize);
    // train toward the search's distributions when the dataset holds them
    let soft = !data.targets.is_empty();
    for epoch in 0..dc.epochs {
        idx.shuffle(rng);
        let last = epoch + 1 == dc.epochs;
        for chunk in idx.chunks(dc.batch_size) {
            let b = chunk.len();
            let mut o = Vec::with_capacity(b * os);
            let mut mk = Vec::with_capacity(b * na);
            let mut l = Vec::with_capacity(b);
            let mut rv = Vec::with_capacity(b);
            let mut w = Vec::with_capacity(b);
            let mut t = Vec::with_capacity(if soft { b * na } else { 0 });
            for &i in chunk {
                let (obs, mask) = (
                    &data.obs[i * os..(i + 1) * os],
                    &data.masks[i * na..(i + 1) * na],
                );
                if dc.permute_debris {
                    perm.shuffle(rng);
                    permute_row(obs, mask, &perm, &mut o, &mut mk);
                    if soft {
                        permute_actions(&data.targets[i * na..(i + 1) * na], &perm, &mut t);
                    }
                    let lab = data.labels[i] as usize;
                    l.push(if lab < n_debris {
                        perm.iter().position(|&p| p == lab).expect("a permutation") as i64
                    } else {
                        lab as i64
                    });
                } else {
                    o.extend_from_slice(obs);
                    mk.extend_from_slice(mask);
                    l.push(data.labels[i]);
                    if soft {
                        t.extend_from_slice(&data.targets[i * na..(i + 1) * na]);
                    }
                }
                rv.push(data.returns[i]);
                w.push(data.weights[i]);
            }
            // each state's share of the policy loss: its weight over the batch's total (with
            // every weight 1, the plain mean, computed as before)
            let weighted = dc.disagreement_weight != 1.0;
            let w_sum: f32 = w.iter().sum();
            // the loss of rows `r` of the minibatch, weighted by their share of it (their
            // count over `b`; the whole minibatch: the loss itself), and its gradient
            let block = |m: &ActorCritic, r: std::ops::Range<usize>| {
                let (k, whole) = (r.len(), r.len() == b);
                let scale = k as f32 / b as f32;
                let x = Tensor::<2>::from_data(
                    TensorData::new(o[r.start * os..r.end * os].to_vec(), [k, os]),
                    ad,
                );
                let valid = Tensor::<2, Bool>::from_data(
                    TensorData::new(mk[r.start * na..r.end * na].to_vec(), [k, na]),
                    ad,
                );
                let labels =
                    Tensor::<2, Int>::from_data(TensorData::new(l[r.clone()].to_vec(), [k, 1]), ad);
                let ret = Tensor::<1>::from_data(TensorData::new(rv[r.clone()].to_vec(), [k]), ad);
                let share = Tensor::<1>::from_data(TensorData::new(w[r.clone()].to_vec(), [k]), ad)
                    .div_scalar(w_sum);
                let mean = |t: Tensor<1>| {
                    if whole {
                        t.mean()
                    } else {
                        t.mean().mul_scalar(scale)
                    }
                };
                let average = |per_state: Tensor<1>| {
                    if weighted {
                        (per_state * share.clone()).sum()
                    } else {
                        mean(per_state)
                    }
                };
                let (logits, values) = m.forward(x);
                let lp = masked_log_probs(logits, valid);
                let ce = if soft {
                    // cross-entropy toward the search's distribution
                    let target = Tensor::<2>::from_data(
                        TensorData::new(t[r.start * na..r.end * na].to_vec(), [k, na]),
                        ad,
                    );
                    average((lp * target).sum_dim(1).flatten::<1>(0, 1)).neg()
                } else {
                    average(lp.gather(1, labels).flatten::<1>(0, 1)).neg()
                };
                let vl = mean((values - ret).square());
                let total = ce.clone() + vl.clone().mul_scalar(dc.vf_coef as f32);
                let figures = if last {
                    Tensor::cat(vec![ce.detach(), vl.detach()], 0)
                        .into_data()
                        .try_to_vec::<f32>()
                        .unwrap_or_else(|_| vec![f32::NAN; 2])
                } else {
                    Vec::new()
                };
                (figures, GradientsParams::from_grads(total.backward(), m))
            };
            let (figures, mut grads) = shard_blocks(&model, b, shards, ids, block);
            if last {
                // each block's terms are already weighted by its share: their sum is the batch's
                let sum = |i: usize| figures.iter().map(|f| f[i] as f64).sum::<f64>();
                ce_sum += sum(0);
                vl_sum += sum(1);
                batches += 1;
            }
            clip_global_norm(&mut grads, ids, cfg.ppo.max_grad_norm);
            model = optim.step(lr, model, grads);
        }
    }
    (
        model,
        ce_sum / batches.max(1) as f64,
        vl_sum / batches.max(1) as f64,
    )
}

/// Distil `expert` into the network of `cfg` (which must have a `[distill]` section), writing
/// `config.toml`, `latest/` and `best/` (weights and metadata, as PPO does) and `metrics.csv`
/// into `cfg.run_dir` under the run-directory lock. `overwrite` as for PPO. When `stop` is set
/// (Ctrl-C, SIGTERM) the round in progress finishes, is written, and the call returns. A
/// distillation cannot be resumed: a stopped one is started again with `overwrite`.
///
/// # Errors
/// An invalid config, an expert that cannot act on the env, a busy or non-empty run
/// directory, I/O. `[init]` starts the student from a checkpoint (as `--init` does for PPO).
pub fn distill(
    cfg: &TrainConfig,
    expert: &dyn PlannerFactory,
    overwrite: bool,
    progress: bool,
    stop: Option<&AtomicBool>,
) -> Result<DistillSummary> {
    cfg.validate()?;
    let dc = cfg
        .distill
        .clone()
        .ok_or_else(|| Error::config("distill", "the config has no [distill] section"))?;
    dc.validate()?;
    let envs = dc.env_configs(&cfg.env);
    for e in &envs {
        expert.check(e)?;
    }
    if dc.target != DistillTarget::Action {
        let mut probe = expert.build();
        let env = AdrEnv::new(envs[0].clone(), 0)?;
        probe.begin_episode(0);
        probe.act(&env);
        if dc.target.distribution(probe.as_ref()).is_none() {
            let name = match dc.target {
                DistillTarget::Visits => {
                    "\"visits\" needs a search that reports a visit distribution (puct, gumbel, beam)"
                }
                _ => {
                    "\"improved\" needs a search that reports an improved policy (puct, gumbel, beam)"
                }
            };
            return Err(Error::config(
                "distill.target",
                format!(
                    "{name}; {} does not: use target = \"action\"",
                    expert.label()
                ),
            ));
        }
    }
    let device = crate::ppo::device(cfg.backend)?;
    let ad = device.clone().autodiff();
    let run_dir: PathBuf = cfg.run_dir.clone();
    let _lock = run_dir::RunLock::acquire(&run_dir)?;
    run_dir::check_fresh(&run_dir, overwrite)?;

    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut model = ActorCritic::new(&cfg.policy, cfg.env.n_debris, &mut rng, &ad)?;
    let mut optim = crate::ppo::adam::optimizer(cfg.ppo.adam_eps, cfg.backend);
    if let Some(init) = &cfg.init {
        // warm start, as for PPO: the student begins as a compatible checkpoint
        (model, optim) = checkpoint::load_init(init, &cfg.policy, cfg.env.n_debris, &ad, optim)?;
    }
    // the shard count, resolved once and recorded, as PPO's
    let shards = announce_shards(
        "distill.grad_shards",
        dc.grad_shards,
        dc.batch_size,
        &model,
        progress,
    );
    let mut recorded = cfg.clone();
    if let Some(d) = recorded.distill.as_mut() {
        d.grad_shards = GradShards::Fixed(shards);
    }
    write_run_config(&recorded)?;
    let mut metrics = MetricsWriter::open(&run_dir, &RoundLog::default().fields().map(|(n, _)| n))?;
    let ids = param_ids(&model);
    let (os, na) = (
        cfg.policy.observation.obs_size(cfg.env.n_debris),
        cfg.env.n_debris + 1,
    );
    let gamma = cfg.ppo.gamma as f32;
    let mut data = Dataset::default();
    let mut logs = Vec::new();
    let mut best = f64::NEG_INFINITY;
    let bar = progress.then(|| {
        let b = indicatif::ProgressBar::new(dc.rounds as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} round {pos}/{len} [{elapsed_precise} < {eta_precise}] {msg}",
            )
            .expect("template"),
        );
        b
    });
    for round in 0..dc.rounds {
        // 1. collect: lockstep episodes, batched policy, parallel expert labels and steps
        let seeds = |k: usize| {
            // training fields: a seed stream of their own, disjoint from the test cases
            // (1000 + k) and the held-out evaluation fields (2^40 + k)
            (1u64 << 41)
                .wrapping_add(cfg.seed.wrapping_mul(1 << 24))
                .wrapping_add((round * dc.episodes + k) as u64)
        };
        let t0 = std::time::Instant::now();
        let played = collect_round(
            &model.valid(),
            expert,
            &envs,
            (&dc, round),
            seeds,
            &device,
            LOCKSTEP_MAX,
        )?;
        data.append(&played, gamma);
        data.keep_last(dc.max_states, os, na);
        let t1 = std::time::Instant::now();
        // 2. train on the aggregated dataset
        let lr = dc
            .lr_schedule
            .at(dc.learning_rate, 1.0 - round as f64 / dc.rounds as f64);
        let (ce, vl);
        (model, ce, vl) = train_round(
            model,
            &mut optim,
            &data,
            (&dc, shards),
            cfg,
            &ids,
            &mut rng,
            lr,
            &ad,
        );
        ensure_finite(&model, round as u64)?;
        let n = data.len();
        let t2 = std::time::Instant::now();
        // 3. evaluate, log, checkpoint
        let valid_model = model.valid();
        let ev = evaluate_policy(
            &valid_model,
            cfg,
            &cfg.eval_scenarios,
            cfg.eval_episodes,
            &device,
        );
        let step = logs.last().map_or(0, |l: &RoundLog| l.step) + played.labelled as u64;
        let meta = Meta::new(cfg.env.clone(), cfg.policy.clone(), step, Some(ev));
        checkpoint::write_dir(&run_dir.join("latest"), |d| {
            checkpoint::save_model(d, &valid_model, &meta)
        })?;
        if ev > best {
            best = ev;
            checkpoint::write_dir(&run_dir.join("best"), |d| {
                checkpoint::save_model(d, &valid_model, &meta)
            })?;
        }
        let log = RoundLog {
            round: round + 1,
            step,
            visits_mean: played.visits_mean(),
            agreement: played.agreement(),
            ce_loss: ce,
            value_loss: vl,
            eval_visits_mean: ev,
            seconds: [t1 - t0, t2 - t1, t2.elapsed()].map(|d| d.as_secs_f64()),
        };
        let fields = log.fields();
        metrics.write(&fields)?;
        if let Some(b) = &bar {
            b.inc(1);
            b.set_message(format!(
                "states {n} {}",
                progress_message(&fields, &RoundLog::PROGRESS)
            ));
        }
        logs.push(log);
        if stop.is_some_and(|s| s.load(Ordering::SeqCst)) {
            break;
        }
    }
    if let Some(b) = &bar {
        b.finish();
    }
    Ok(DistillSummary {
        rounds: logs,
        best_eval: best,
        model: model.valid(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{AdrEnv, EnvConfig};

    /// With `scenarios`, one env config per mission (randomisation off); without, the env
    /// section itself.
    #[test]
    fn episode_envs_follow_the_listed_scenarios() {
        let env = EnvConfig {
            randomize: true,
            ..Default::default()
        };
        let mut dc = DistillConfig::default();
        assert_eq!(dc.env_configs(&env), vec![env.clone()]);
        dc.scenarios = vec![Scenario::ReducedTime, Scenario::ReducedFuel];
        let got = dc.env_configs(&env);
        assert_eq!(got.len(), 2);
        assert_eq!(got[0].mission(), Scenario::ReducedTime.mission());
        assert_eq!(got[1].mission(), Scenario::ReducedFuel.mission());
        assert!(
            got.iter()
                .all(|c| !c.randomize && c.n_debris == env.n_debris)
        );
    }

    /// A minibatch's gradient in two or three row blocks at once gives the update one block
    /// gives, up to float summation order: the same parameters after a round's training (one
    /// epoch, several minibatches, the hard-example weights off and on) and the same loss
    /// figures, for the object-wise network and the MLP; and `distill.grad_shards` reads a count or
    /// `"auto"` and refuses 0 and a count above the minibatch, by name.
    #[test]
    fn sharded_distill_updates_equal_one_block() {
        use crate::baselines::{Greedy, Score};
        use crate::planner::FnFactory;
        use crate::ppo::config::{PolicyConfig, PolicyKind};
        let env = EnvConfig {
            n_debris: 8,
            ..Default::default()
        };
        let device = crate::ppo::default_device();
        let ad = device.clone().autodiff();
        for (kind, weight) in [
            (PolicyKind::Objectwise, 1.0),
            (PolicyKind::Objectwise, 3.0),
            (PolicyKind::Mlp, 3.0),
        ] {
            let dc = DistillConfig {
                episodes: 6,
                epochs: 1,
                batch_size: 16,
                beta: 1.0,
                disagreement_weight: weight,
                ..Default::default()
            };
            let cfg = TrainConfig {
                env: env.clone(),
                policy: PolicyConfig {
                    kind,
                    ..Default::default()
                },
                ..Default::default()
            };
            let model =
                ActorCritic::new(&cfg.policy, 8, &mut ChaCha8Rng::seed_from_u64(9), &ad).unwrap();
            let expert = FnFactory::new("greedy-ratio", || Box::new(Greedy(Score::Ratio)));
            let played = collect_round(
                &model.valid(),
                &expert,
                std::slice::from_ref(&env),
                (&dc, 1),
                |k| 30 + k as u64,
                &device,
                LOCKSTEP_MAX,
            )
            .unwrap();
            let mut data = Dataset::default();
            data.append(&played, 0.99);
            assert!(data.len() > 2 * dc.batch_size, "{} states", data.len());
            let ids = param_ids(&model);
            let train = |shards| {
                let mut optim = crate::ppo::adam::optimizer(cfg.ppo.adam_eps, cfg.backend);
                let mut rng = ChaCha8Rng::seed_from_u64(4);
                let (m, ce, vl) = train_round(
                    model.clone(),
                    &mut optim,
                    &data,
                    (&dc, shards),
                    &cfg,
                    &ids,
                    &mut rng,
                    1e-3,
                    &ad,
                );
                (m.flat_params(), ce, vl)
            };
            let (p1, ce1, vl1) = train(1);
            for shards in [2, 3] {
                let (p, ce, vl) = train(shards);
                assert!(
                    (ce - ce1).abs() < 1e-5 * ce1.abs().max(1.0),
                    "{kind:?} {shards}: {ce} vs {ce1}"
                );
                assert!(
                    (vl - vl1).abs() < 1e-5 * vl1.abs().max(1.0),
                    "{kind:?} {shards}: {vl} vs {vl1}"
                );
                let moved = p1
                    .iter()
                    .zip(&p)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0f32, f32::max);
                assert!(
                    moved < 1e-5,
                    "{kind:?} {shards} shards: parameters differ by {moved}"
                );
            }
            // the update did move the parameters (the comparison is not of two no-ops)
            let start = model.flat_params();
            assert!(start.iter().zip(&p1).any(|(a, b)| (a - b).abs() > 1e-4));
        }
        let p = std::path::Path::new("t.toml");
        let c = TrainConfig::from_toml("[distill]\ngrad_shards = 2\n", p).unwrap();
        assert_eq!(c.distill.unwrap().grad_shards, GradShards::Fixed(2));
        let c = TrainConfig::from_toml("[distill]\ngrad_shards = \"auto\"\n", p).unwrap();
        assert_eq!(c.distill.unwrap().grad_shards, GradShards::Auto);
        for (bad, want) in [("0", "at least 1"), ("257", "exceeds batch_size")] {
            let c =
                TrainConfig::from_toml(&format!("[distill]\ngrad_shards = {bad}\n"), p).unwrap();
            let e = c.distill.unwrap().validate().unwrap_err().to_string();
            assert!(e.contains("distill.grad_shards") && e.contains(want), "{e}");
        }
    }

    /// A round played in lockstep chunks labels the same states as one lockstep over all its
    /// episodes: the same observations, masks, labels, rewards and pooled figures (the expert
    /// plays every action, so the states do not depend on the batch a forward pass ran in).
    #[test]
    fn a_round_in_chunks_equals_one_lockstep() {
        use crate::baselines::{Greedy, Score};
        use crate::planner::FnFactory;
        use crate::ppo::config::PolicyConfig;
        let envs = [
            EnvConfig {
                n_debris: 8,
                ..Default::default()
            },
            EnvConfig {
                n_debris: 8,
                scenario: Scenario::ReducedFuel,
                ..Default::default()
            },
        ];
        let dc = DistillConfig {
            episodes: 7,
            beta: 1.0,
            ..Default::default()
        };
        let device = crate::ppo::default_device();
        let model = ActorCritic::new(
            &PolicyConfig::default(),
            8,
            &mut ChaCha8Rng::seed_from_u64(5),
            &device,
        )
        .unwrap();
        let expert = FnFactory::new("greedy-ratio", || Box::new(Greedy(Score::Ratio)));
        let play = |chunk| {
            collect_round(
                &model,
                &expert,
                &envs,
                (&dc, 0),
                |k| 90 + k as u64,
                &device,
                chunk,
            )
            .unwrap()
        };
        let (one, chunked) = (play(64), play(3));
        assert_eq!(chunked.episodes.len(), 7);
        assert_eq!(one.labelled, chunked.labelled);
        assert!(one.labelled > 7);
        assert_eq!(one.agreement(), chunked.agreement());
        assert_eq!(one.visits_mean(), chunked.visits_mean());
        for (a, b) in one.episodes.iter().zip(&chunked.episodes) {
            assert_eq!(a.obs, b.obs);
            assert_eq!(a.masks, b.masks);
            assert_eq!(a.labels, b.labels);
            assert_eq!(a.rewards, b.rewards);
        }
    }

    /// Every collected state is weighted `disagreement_weight` exactly where the policy's own
    /// masked argmax on that state's observation differs from the expert's label (in round 0
    /// the network does not change while it plays), and the weights stay aligned with the
    /// labels through the dataset's aggregation and trimming; a weight that is not positive
    /// is refused by name.
    #[test]
    fn states_the_policy_got_wrong_carry_the_disagreement_weight() {
        use crate::baselines::{Greedy, Score};
        use crate::planner::FnFactory;
        use crate::ppo::config::PolicyConfig;
        let env = EnvConfig {
            n_debris: 8,
            ..Default::default()
        };
        let dc = DistillConfig {
            episodes: 6,
            beta: 0.5,
            disagreement_weight: 4.0,
            ..Default::default()
        };
        let device = crate::ppo::default_device();
        let policy = PolicyConfig::default();
        let model =
            ActorCritic::new(&policy, 8, &mut ChaCha8Rng::seed_from_u64(3), &device).unwrap();
        let expert = FnFactory::new("greedy-ratio", || Box::new(Greedy(Score::Ratio)));
        let played = collect_round(
            &model,
            &expert,
            &[env],
            (&dc, 1),
            |k| 70 + k as u64,
            &device,
            LOCKSTEP_MAX,
        )
        .unwrap();
        let os = policy.observation.obs_size(8);
        let (mut wrong, mut n) = (0, 0);
        for e in &played.episodes {
            assert_eq!(e.weights.len(), e.labels.len());
            let rows = e.labels.len();
            let (logits, _) = forward_cpu(&model, &e.obs, rows, &device);
            for i in 0..rows {
                let own = argmax_row(&logits[i * 9..(i + 1) * 9], &e.masks[i * 9..(i + 1) * 9]);
                let want = if own as i64 == e.labels[i] { 1.0 } else { 4.0 };
                assert_eq!(e.weights[i], want, "state {i}");
                wrong += (want > 1.0) as usize;
                n += 1;
            }
            assert_eq!(e.obs.len(), rows * os);
        }
        assert!(
            wrong > 0 && wrong < n,
            "{wrong} of {n}: both kinds of state"
        );
        let mut data = Dataset::default();
        data.append(&played, 0.99);
        let all: Vec<(i64, f32)> = played
            .episodes
            .iter()
            .flat_map(|e| e.labels.iter().copied().zip(e.weights.iter().copied()))
            .collect();
        data.keep_last(n - 5, os, 9);
        let kept: Vec<(i64, f32)> = data
            .labels
            .iter()
            .copied()
            .zip(data.weights.iter().copied())
            .collect();
        assert_eq!(kept, all[5..]);
        for bad in [0.0, -1.0, f64::NAN] {
            let e = DistillConfig {
                disagreement_weight: bad,
                ..Default::default()
            }
            .validate()
            .unwrap_err()
            .to_string();
            assert!(e.contains("distill.disagreement_weight"), "{e}");
        }
    }

    /// A permuted state is the state of the permuted field: stepping debris `perm[j]` in the
    /// original equals what row `j` of the permuted observation shows (same row, same mask bit).
    #[test]
    fn permuted_rows_follow_their_debris() {
        let cfg = EnvConfig {
            n_debris: 6,
            ..Default::default()
        };
        let mut env = AdrEnv::new(cfg.clone(), 3).unwrap();
        let a = (0..6).find(|&k| env.action_masks()[k]).unwrap();
        env.step(a);
        let obs = env.observation();
        let mask = env.action_masks().to_vec();
        let perm = vec![4, 2, 0, 5, 1, 3];
        let (mut o, mut m) = (Vec::new(), Vec::new());
        permute_row(&obs, &mask, &perm, &mut o, &mut m);
        assert_eq!(o.len(), obs.len());
        let head = crate::env::N_GLOBAL + crate::env::N_CHASER;
        assert_eq!(&o[..head], &obs[..head]);
        for (j, &p) in perm.iter().enumerate() {
            assert_eq!(
                &o[head + 12 * j..head + 12 * (j + 1)],
                &obs[head + 12 * p..head + 12 * (p + 1)]
            );
            assert_eq!(m[j], mask[p]);
        }
        assert_eq!(&o[head + 72..], &obs[head + 72..]);
        assert_eq!(m[6], mask[6]);
    }
}
