//! PPO hyperparameters (Stable-Baselines3's names and defaults), the policy
//! network's settings, and the training run config that composes them.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::env::{EnvConfig, ObsLayout, Scenario};
use crate::error::{Error, Result};

/// Learning-rate schedule over the run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum LrSchedule {
    /// `learning_rate` throughout.
    #[default]
    Constant,
    /// From `learning_rate` down to 0 at the end (SB3's `linear_schedule`).
    Linear,
}

impl LrSchedule {
    /// The learning rate when a fraction `progress_remaining` (1 at the start, 0 at the end) of
    /// the run is left.
    pub fn at(self, learning_rate: f64, progress_remaining: f64) -> f64 {
        match self {
            LrSchedule::Constant => learning_rate,
            LrSchedule::Linear => learning_rate * progress_remaining,
        }
    }
}

/// Where a warm-started run's optimizer state comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum InitOptimizer {
    /// A fresh Adam state.
    #[default]
    Fresh,
    /// The checkpoint's `optim.bpk` (a `latest/` directory of a PPO run has one).
    Carried,
}

/// The `[init]` section: start from the weights of a compatible checkpoint instead of a random
/// initialisation (`adr-train --init CHECKPOINT`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InitConfig {
    /// Checkpoint directory (or run directory: its `best/`, else `latest/`).
    pub checkpoint: PathBuf,
    /// Optimizer state: `fresh` (default) or `carried`.
    #[serde(default)]
    pub optimizer: InitOptimizer,
}

/// How many row blocks each minibatch's gradient is computed in (`ppo.grad_shards`): a count, or
/// `"auto"`, which [`GradShards::resolve`] turns into a count from the minibatch's work and the
/// thread count when a run starts (the run's `config.toml` records the count, so a resumed run
/// keeps it on any machine).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum GradShards {
    /// One block per [`AUTO_REUSE_PER_SHARD`] of the minibatch's weight reuse (rows × MACs
    /// per row ÷ parameters, rounded), at least 1, at most the thread count.
    #[default]
    Auto,
    /// Exactly this many blocks.
    Fixed(usize),
}

/// How much weight reuse (forward multiply-adds per parameter: rows × MACs per row ÷
/// parameters) one gradient shard must hold for `"auto"` to split a minibatch. A minibatch's
/// fixed costs (summing the shards' gradients, clipping, the Adam step) scale with the
/// parameters and do not parallelise; its row work does. The object-wise network reuses its few
/// weights on every object, so it splits from 64 rows. Chosen from `adr-train --bench` on 2
/// cores (README, Speed).
pub const AUTO_REUSE_PER_SHARD: usize = 128;

/// The reuse one shard must hold when each shard already runs its networks on tasks of their
/// own (the MLP's policy and value networks, [`crate::ppo::train::shard_count`]): four times
/// [`AUTO_REUSE_PER_SHARD`]. For the 2×256 MLP the reuse is the row count (MACs per row ≈
/// parameters), so it splits from 640 rows: one shard at SB3's 64 and up to 512, two at 2048
/// (`adr-train --bench` on 2 cores: at 256 rows one shard was 13 % faster than two, at 2048
/// two were 15 % faster than one).
pub const AUTO_REUSE_PER_SPLIT_SHARD: usize = 4 * AUTO_REUSE_PER_SHARD;

impl GradShards {
    /// The shard count for minibatches of `batch_size` rows of a model of `macs_per_row`
    /// multiply-adds per row and `params` parameters, on `threads` threads, one shard per
    /// `reuse_per_shard` of weight reuse ([`AUTO_REUSE_PER_SHARD`] or
    /// [`AUTO_REUSE_PER_SPLIT_SHARD`]).
    pub fn resolve(
        self,
        batch_size: usize,
        (macs_per_row, params): (usize, usize),
        threads: usize,
        reuse_per_shard: usize,
    ) -> usize {
        match self {
            GradShards::Fixed(n) => n,
            GradShards::Auto => {
                let reuse = batch_size as f64 * macs_per_row as f64 / params.max(1) as f64;
                ((reuse / reuse_per_shard.max(1) as f64).round() as usize)
                    .clamp(1, threads.max(1))
                    .min(batch_size.max(1))
            }
        }
    }

    /// Check a fixed count against minibatches of `batch_size` rows: at least 1, at most
    /// `batch_size`. `"auto"` always passes.
    ///
    /// # Errors
    /// [`Error::Config`] naming `field`.
    pub fn check(self, field: &str, batch_size: usize) -> Result<()> {
        match self {
            GradShards::Fixed(0) => Err(Error::config(field, "must be at least 1")),
            GradShards::Fixed(n) if n > batch_size => Err(Error::config(
                field,
                format!("{n} exceeds batch_size = {batch_size}"),
            )),
            _ => Ok(()),
        }
    }
}

impl Serialize for GradShards {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            GradShards::Auto => s.serialize_str("auto"),
            GradShards::Fixed(n) => s.serialize_u64(*n as u64),
        }
    }
}

impl<'de> Deserialize<'de> for GradShards {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Count(u64),
            Word(String),
        }
        match Raw::deserialize(d)
            .map_err(|_| serde::de::Error::custom("expected a shard count or \"auto\""))?
        {
            Raw::Count(n) => Ok(GradShards::Fixed(n as usize)),
            Raw::Word(w) if w == "auto" => Ok(GradShards::Auto),
            Raw::Word(w) => Err(serde::de::Error::custom(format!(
                "expected a shard count or \"auto\", got \"{w}\""
            ))),
        }
    }
}

impl std::fmt::Display for GradShards {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            GradShards::Auto => f.write_str("auto"),
            GradShards::Fixed(n) => write!(f, "{n}"),
        }
    }
}

/// MaskablePPO hyperparameters. Defaults are SB3's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PpoConfig {
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Schedule of the learning rate.
    pub lr_schedule: LrSchedule,
    /// Steps per environment per rollout.
    pub n_steps: usize,
    /// Parallel environments.
    pub n_envs: usize,
    /// Minibatch size.
    pub batch_size: usize,
    /// Passes over each rollout.
    pub n_epochs: usize,
    /// Discount.
    pub gamma: f64,
    /// GAE λ.
    pub gae_lambda: f64,
    /// Policy clip range.
    pub clip_range: f64,
    /// Value clip range (None: no value clipping).
    pub clip_range_vf: Option<f64>,
    /// Normalise advantages per minibatch.
    pub normalize_advantage: bool,
    /// Entropy coefficient.
    pub ent_coef: f64,
    /// Value-loss coefficient.
    pub vf_coef: f64,
    /// Global gradient-norm clip.
    pub max_grad_norm: f64,
    /// Stop the epochs of an update when approx KL exceeds 1.5 × this.
    pub target_kl: Option<f64>,
    /// Adam ε.
    pub adam_eps: f64,
    /// Row blocks each minibatch's loss and gradient are computed in, in parallel on
    /// separate autodiff replicas and summed (not in SB3: a speed setting). The result equals
    /// one whole-minibatch gradient up to float summation order, and depends on this number,
    /// never on the machine's thread count. `"auto"` (the default) picks it from the
    /// minibatch's work and the thread count at the start of a run ([`GradShards::resolve`]).
    pub grad_shards: GradShards,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            learning_rate: 3e-4,
            lr_schedule: LrSchedule::Constant,
            n_steps: 2048,
            n_envs: 1,
            batch_size: 64,
            n_epochs: 10,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_range: 0.2,
            clip_range_vf: None,
            normalize_advantage: true,
            ent_coef: 0.0,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            target_kl: None,
            adam_eps: 1e-5,
            grad_shards: GradShards::Auto,
        }
    }
}

/// Hidden-layer activation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Activation {
    /// tanh (SB3's default for PPO).
    #[default]
    Tanh,
    /// ReLU.
    Relu,
}

/// Which policy architecture.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PolicyKind {
    /// Two separate MLPs over the flat observation (the study's).
    #[default]
    Mlp,
    /// One shared MLP scoring every object row (any number of debris).
    Objectwise,
}

/// The order in which the MLP sees the debris rows of the observation (`policy.row_order`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RowOrder {
    /// The env's order, debris 0, 1, … 49 (the study's).
    #[default]
    Given,
    /// Cheapest first: the network sorts the 50 debris rows by greedy-ratio's cost (features
    /// f4 + f5 of spec §5.5: the transfer's share of the remaining Δv plus its share of the
    /// remaining time), valid rows before invalid ones, and maps its debris logits back to
    /// the env's order, so slot 0 always shows the greedy choice. The station row stays last.
    /// A canonical order instead of learning the debris symmetry: the network becomes
    /// invariant to the debris' numbering.
    Cost,
}

/// Policy network settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PolicyConfig {
    /// Architecture.
    pub kind: PolicyKind,
    /// Hidden layer sizes of the MLP policy and value networks.
    pub hidden: Vec<usize>,
    /// Activation.
    pub activation: Activation,
    /// Hidden sizes of the object-wise shared trunk.
    pub object_hidden: Vec<usize>,
    /// Activation of the object-wise network (ReLU by default: burn flex's tanh costs about
    /// twice as much over the 51 × batch rows this network processes).
    pub object_activation: Activation,
    /// Hidden sizes of the object-wise value head.
    pub value_hidden: Vec<usize>,
    /// Order of the debris rows the MLP reads (MLP only; the object-wise network is
    /// equivariant already).
    pub row_order: RowOrder,
    /// Self-attention blocks between the object-wise trunk's first and second layers
    /// (object-wise only; 0: none, each object is scored alone). Each block adds
    /// multi-head attention over all 51 object embeddings to every embedding (a residual), so
    /// an object's score can depend on the others: which debris lie near it, what is left.
    pub attention_blocks: usize,
    /// Heads of each attention block; must divide `object_hidden[0]`.
    pub attention_heads: usize,
    /// The observation the network reads: `"spec"` (spec §5.5, the default) or
    /// `"lookahead"` (each object row widened with four features of the state its action
    /// leads to, [`ObsLayout::Lookahead`]; not with `row_order = "cost"`).
    #[serde(skip_serializing_if = "is_spec")]
    pub observation: ObsLayout,
}

fn is_spec(l: &ObsLayout) -> bool {
    *l == ObsLayout::Spec
}

impl Default for PolicyConfig {
    fn default() -> Self {
        PolicyConfig {
            kind: PolicyKind::Mlp,
            hidden: vec![256, 256],
            activation: Activation::Tanh,
            object_hidden: vec![64, 64],
            object_activation: Activation::Relu,
            value_hidden: vec![128, 128],
            row_order: RowOrder::Given,
            attention_blocks: 0,
            attention_heads: 4,
            observation: ObsLayout::Spec,
        }
    }
}

/// Compute backend for training.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum BackendKind {
    /// burn's pure-Rust CPU backend (default).
    #[default]
    Flex,
    /// burn-ndarray (deprecated; cargo feature `ndarray`).
    Ndarray,
    /// CUDA (cargo feature `cuda`).
    Cuda,
    /// wgpu (cargo feature `wgpu`).
    Wgpu,
}

/// A training run: composes the env, PPO and policy configs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// Environment (scenario, randomisation, constants).
    pub env: EnvConfig,
    /// PPO hyperparameters.
    pub ppo: PpoConfig,
    /// Policy network.
    pub policy: PolicyConfig,
    /// Seed of everything (network init, environments, sampling).
    pub seed: u64,
    /// Environment steps to train for.
    pub total_steps: u64,
    /// Run directory (checkpoints, logs, resolved config).
    pub run_dir: PathBuf,
    /// Write `latest` every this many steps (rounded up to whole iterations).
    pub checkpoint_every: u64,
    /// Evaluate (and maybe update `best`) every this many steps; 0 = only at the end.
    pub eval_every: u64,
    /// Held-out evaluation fields per scenario.
    pub eval_episodes: usize,
    /// Scenarios of the held-out evaluation.
    pub eval_scenarios: Vec<Scenario>,
    /// Backend.
    pub backend: BackendKind,
    /// Distil a search planner instead of running PPO (see [`crate::ppo::distill`]).
    pub distill: Option<crate::ppo::distill::DistillConfig>,
    /// Add a search planner's choices to the PPO loss (see [`crate::ppo::kickstart`]).
    pub kickstart: Option<crate::ppo::kickstart::KickstartConfig>,
    /// Warm start from a checkpoint.
    pub init: Option<InitConfig>,
}

/// First seed of the held-out evaluation fields used to choose `best`. `adr-eval`'s cases use
/// seeds `--seed + k` (default 1000 + k); this range (2⁴⁰ + k) is disjoint from any practical one.
pub const EVAL_SEED_BASE: u64 = 1 << 40;

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            env: EnvConfig::default(),
            ppo: PpoConfig::default(),
            policy: PolicyConfig::default(),
            seed: 0,
            total_steps: 1_000_000,
            run_dir: PathBuf::from("runs/nominal"),
            checkpoint_every: 100_000,
            eval_every: 50_000,
            eval_episodes: 32,
            eval_scenarios: vec![Scenario::Nominal],
            backend: BackendKind::Flex,
            distill: None,
            kickstart: None,
            init: None,
        }
    }
}

/// Counts derived by [`TrainConfig::validate`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Derived {
    /// n_steps × n_envs.
    pub rollout_size: usize,
    /// Minibatches per epoch (the last may be smaller).
    pub minibatches: usize,
    /// Iterations to reach total_steps.
    pub iterations: u64,
}

impl TrainConfig {
    /// Parse a TOML file's text.
    ///
    /// # Errors
    /// [`Error::Toml`] naming the key and line of a syntax error, unknown key or wrong type.
    pub fn from_toml(text: &str, path: &std::path::Path) -> Result<Self> {
        toml::from_str(text).map_err(|e| Error::Toml {
            path: path.into(),
            message: e.to_string(),
        })
    }

    /// Check every field and derive the batch counts.
    ///
    /// # Errors
    /// [`Error::Config`] naming the first bad field.
    pub fn validate(&self) -> Result<Derived> {
        self.env.validate("env.")?;
        if let Some(d) = &self.distill {
            d.validate()?;
        }
        if let Some(k) = &self.kickstart {
            if self.distill.is_some() {
                return Err(Error::config(
                    "kickstart",
                    "[distill] trains toward the expert alone and [kickstart] adds it to PPO's \
                     loss: a config has one of them",
                ));
            }
            k.validate()?;
        }
        let p = &self.ppo;
        let pos = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::config(
                    format!("ppo.{name}"),
                    format!("must be positive, got {v}"),
                ))
            }
        };
        pos("learning_rate", p.learning_rate)?;
        pos("adam_eps", p.adam_eps)?;
        pos("clip_range", p.clip_range)?;
        pos("max_grad_norm", p.max_grad_norm)?;
        if let Some(v) = p.clip_range_vf {
            pos("clip_range_vf", v)?;
        }
        if let Some(v) = p.target_kl {
            pos("target_kl", v)?;
        }
        for (name, v) in [
            ("n_steps", p.n_steps),
            ("n_envs", p.n_envs),
            ("batch_size", p.batch_size),
            ("n_epochs", p.n_epochs),
        ] {
            if v == 0 {
                return Err(Error::config(format!("ppo.{name}"), "must be at least 1"));
            }
        }
        if !(0.0..=1.0).contains(&p.gamma) {
            return Err(Error::config("ppo.gamma", "must lie in [0, 1]"));
        }
        if !(0.0..=1.0).contains(&p.gae_lambda) {
            return Err(Error::config("ppo.gae_lambda", "must lie in [0, 1]"));
        }
        if !(p.ent_coef >= 0.0 && p.vf_coef >= 0.0) {
            return Err(Error::config(
                "ppo.ent_coef",
                "ent_coef and vf_coef must be >= 0",
            ));
        }
        let rollout = p.n_steps * p.n_envs;
        if p.batch_size > rollout {
            return Err(Error::config(
                "ppo.batch_size",
                format!("{} exceeds n_steps × n_envs = {rollout}", p.batch_size),
            ));
        }
        p.grad_shards.check("ppo.grad_shards", p.batch_size)?;
        if p.normalize_advantage && p.batch_size < 2 {
            return Err(Error::config(
                "ppo.batch_size",
                "must be >= 2 when normalize_advantage is on",
            ));
        }
        if self.policy.hidden.is_empty() || self.policy.hidden.contains(&0) {
            return Err(Error::config(
                "policy.hidden",
                "needs at least one layer, all sizes > 0",
            ));
        }
        if self.policy.object_hidden.is_empty() || self.policy.object_hidden.contains(&0) {
            return Err(Error::config(
                "policy.object_hidden",
                "needs at least one layer, all sizes > 0",
            ));
        }
        if self.policy.value_hidden.contains(&0) {
            return Err(Error::config("policy.value_hidden", "sizes must be > 0"));
        }
        if self.policy.row_order != RowOrder::Given && self.policy.kind != PolicyKind::Mlp {
            return Err(Error::config(
                "policy.row_order",
                "applies to kind = \"mlp\" only (the object-wise network reads every row alike)",
            ));
        }
        if self.policy.row_order != RowOrder::Given && self.policy.observation != ObsLayout::Spec {
            return Err(Error::config(
                "policy.observation",
                "\"lookahead\" cannot be combined with row_order = \"cost\" (the sort reads rows of the spec's 12 features)",
            ));
        }
        if self.policy.attention_blocks > 0 {
            if self.policy.kind != PolicyKind::Objectwise {
                return Err(Error::config(
                    "policy.attention_blocks",
                    "applies to kind = \"objectwise\" only",
                ));
            }
            let h = self.policy.object_hidden[0];
            let heads = self.policy.attention_heads;
            if heads == 0 || !h.is_multiple_of(heads) {
                return Err(Error::config(
                    "policy.attention_heads",
                    format!("must be >= 1 and divide object_hidden[0] = {h} (got {heads})"),
                ));
            }
        }
        if self.total_steps == 0 {
            return Err(Error::config("total_steps", "must be at least 1"));
        }
        if self.eval_episodes == 0 {
            return Err(Error::config("eval_episodes", "must be at least 1"));
        }
        if self.eval_scenarios.is_empty() {
            return Err(Error::config(
                "eval_scenarios",
                "needs at least one scenario",
            ));
        }
        Ok(Derived {
            rollout_size: rollout,
            minibatches: rollout.div_ceil(p.batch_size),
            iterations: self.total_steps.div_ceil(rollout as u64),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::config::{DURATION_LIMIT_DAYS, DV_MAX_LIMIT_KM_S};

    #[test]
    fn grad_shards_auto_splits_by_weight_reuse_and_threads() {
        let r = AUTO_REUSE_PER_SHARD;
        // an MLP-like model (MACs per row = parameters): the reuse is the row count
        assert_eq!(GradShards::Auto.resolve(64, (1000, 1000), 8, r), 1);
        assert_eq!(GradShards::Auto.resolve(r + r / 4, (1000, 1000), 8, r), 1);
        assert_eq!(GradShards::Auto.resolve(2 * r - 2, (1000, 1000), 8, r), 2);
        assert_eq!(GradShards::Auto.resolve(3 * r, (1000, 1000), 8, r), 3);
        assert_eq!(GradShards::Auto.resolve(3 * r, (1000, 1000), 2, r), 2);
        // weights reused 50 times per row: 64 rows already split
        assert_eq!(GradShards::Auto.resolve(64, (50_000, 1000), 2, r), 2);
        // never more shards than rows, never fewer than one
        assert_eq!(GradShards::Auto.resolve(2, (10_000_000, 1), 8, r), 2);
        assert_eq!(GradShards::Auto.resolve(64, (1000, 1000), 0, r), 1);
        assert_eq!(GradShards::Fixed(3).resolve(64, (1, 1), 1, r), 3);
    }

    #[test]
    fn grad_shards_read_a_count_or_auto_and_name_the_field() {
        let p = std::path::Path::new("c.toml");
        let c = TrainConfig::from_toml("[ppo]\ngrad_shards = 3\n", p).unwrap();
        assert_eq!(c.ppo.grad_shards, GradShards::Fixed(3));
        let c = TrainConfig::from_toml("[ppo]\ngrad_shards = \"auto\"\n", p).unwrap();
        assert_eq!(c.ppo.grad_shards, GradShards::Auto);
        assert_eq!(TrainConfig::default().ppo.grad_shards, GradShards::Auto);
        let e = TrainConfig::from_toml("[ppo]\ngrad_shards = \"many\"\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("grad_shards") && e.contains("auto"), "{e}");
        let printed = toml::to_string(&TrainConfig::default()).unwrap();
        assert!(printed.contains("grad_shards = \"auto\""), "{printed}");
        let mut c = TrainConfig::default();
        c.ppo.grad_shards = GradShards::Fixed(0);
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("ppo.grad_shards")
        );
    }

    #[test]
    fn row_order_reads_given_or_cost_and_refuses_the_objectwise_network() {
        let p = std::path::Path::new("c.toml");
        assert_eq!(TrainConfig::default().policy.row_order, RowOrder::Given);
        let c = TrainConfig::from_toml("[policy]\nrow_order = \"cost\"\n", p).unwrap();
        assert_eq!(c.policy.row_order, RowOrder::Cost);
        let e = TrainConfig::from_toml("[policy]\nrow_order = \"cheap\"\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("row_order") && e.contains("cost"), "{e}");
        let e =
            TrainConfig::from_toml("[policy]\nkind = \"objectwise\"\nrow_order = \"cost\"\n", p)
                .unwrap()
                .validate()
                .unwrap_err()
                .to_string();
        assert!(e.contains("policy.row_order") && e.contains("mlp"), "{e}");
    }

    #[test]
    fn observation_reads_spec_or_lookahead_and_refuses_the_cost_order() {
        let p = std::path::Path::new("c.toml");
        let read = |text: &str| TrainConfig::from_toml(text, p);
        assert_eq!(TrainConfig::default().policy.observation, ObsLayout::Spec);
        let c = read("[policy]\nkind = \"objectwise\"\nobservation = \"lookahead\"\n").unwrap();
        assert_eq!(c.policy.observation, ObsLayout::Lookahead);
        assert!(c.validate().is_ok());
        let e = read("[policy]\nobservation = \"wide\"\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("observation") && e.contains("lookahead"), "{e}");
        let e = read("[policy]\nrow_order = \"cost\"\nobservation = \"lookahead\"\n")
            .unwrap()
            .validate()
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("policy.observation") && e.contains("row_order"),
            "{e}"
        );
        // the spec's layout is the default, so configs and checkpoints do not write it
        let text = toml::to_string(&TrainConfig::default()).unwrap();
        assert!(!text.contains("observation"), "{text}");
    }

    #[test]
    fn attention_needs_the_objectwise_network_and_heads_that_divide_its_width() {
        let p = std::path::Path::new("c.toml");
        let check = |text: &str| TrainConfig::from_toml(text, p).unwrap().validate();
        let base = "[policy]\nkind = \"objectwise\"\nattention_blocks = 1\n";
        assert!(check(base).is_ok());
        let e = check("[policy]\nattention_blocks = 1\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("policy.attention_blocks") && e.contains("objectwise"),
            "{e}"
        );
        for heads in [0, 3] {
            let e = check(&format!("{base}attention_heads = {heads}\n"))
                .unwrap_err()
                .to_string();
            assert!(
                e.contains("policy.attention_heads")
                    && e.contains("64")
                    && e.contains(&heads.to_string()),
                "{e}"
            );
        }
        // heads without blocks are a no-op, and accepted
        assert!(check("[policy]\nattention_heads = 3\n").is_ok());
    }

    proptest::proptest! {
        /// Arbitrary bytes as a training config never panic the reader or the validation.
        #[test]
        fn arbitrary_bytes_never_panic_the_config_reader(
            bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..300),
            key in "(env|ppo|policy)",
        ) {
            let text = String::from_utf8_lossy(&bytes);
            let p = std::path::Path::new("c.toml");
            for t in [text.to_string(), format!("[{key}]\n{text}")] {
                if let Ok(c) = TrainConfig::from_toml(&t, p) {
                    let _ = c.validate();
                }
            }
        }

        /// Any numbers in the env's physical settings end in a valid config or an error naming
        /// the field, never a panic in validation.
        #[test]
        fn extreme_env_numbers_are_refused_or_accepted_never_panic(
            dv in proptest::num::f64::ANY,
            days in proptest::num::f64::ANY,
            alt in proptest::num::f64::ANY,
        ) {
            let text = format!("[env]\ndv_max_km_s = {dv:?}\nduration_days = {days:?}\nstation_altitude_km = {alt:?}\n");
            if let Ok(c) = TrainConfig::from_toml(&text, std::path::Path::new("c.toml")) {
                match c.validate() {
                    Ok(_) => proptest::prop_assert!(dv <= DV_MAX_LIMIT_KM_S && days <= DURATION_LIMIT_DAYS),
                    Err(e) => proptest::prop_assert!(e.to_string().contains("env.")),
                }
            }
        }
    }

    #[test]
    fn out_of_domain_env_settings_are_refused_by_name() {
        for (text, field) in [
            ("[env]\nduration_days = 1e300\n", "env.duration_days"),
            ("[env]\ndv_max_km_s = 1e9\n", "env.dv_max_km_s"),
            (
                "[env]\nstation_altitude_km = -100\n",
                "env.station_altitude_km",
            ),
            (
                "[env]\ndebris_altitude_km = [700, 1e9]\n",
                "env.debris_altitude_km",
            ),
            (
                "[env]\ndebris_inclination_deg = [94, 200]\n",
                "env.debris_inclination_deg",
            ),
            (
                "[env.randomization]\nduration_days = [1, 1e6]\n",
                "env.randomization.duration_days",
            ),
        ] {
            let c = TrainConfig::from_toml(text, std::path::Path::new("c.toml")).unwrap();
            let e = c.validate().unwrap_err();
            assert!(
                matches!(&e, Error::Config { field: f, .. } if f == field),
                "{text}: {e}"
            );
        }
    }

    #[test]
    fn defaults_are_sb3s_and_derive_counts() {
        let c = TrainConfig::default();
        let d = c.validate().unwrap();
        assert_eq!(
            (c.ppo.n_steps, c.ppo.batch_size, c.ppo.n_epochs),
            (2048, 64, 10)
        );
        assert_eq!(
            (
                c.ppo.gamma,
                c.ppo.gae_lambda,
                c.ppo.clip_range,
                c.ppo.ent_coef,
                c.ppo.vf_coef,
                c.ppo.max_grad_norm
            ),
            (0.99, 0.95, 0.2, 0.0, 0.5, 0.5)
        );
        assert_eq!(
            d,
            Derived {
                rollout_size: 2048,
                minibatches: 32,
                iterations: 489
            }
        );
    }

    #[test]
    fn bad_toml_and_values_name_the_field() {
        let p = std::path::Path::new("t.toml");
        let e = TrainConfig::from_toml("[ppo]\nlearning_rat = 1e-3\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("learning_rat") && e.contains("t.toml"), "{e}");
        let e = TrainConfig::from_toml("[env]\nbogus = 1\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("bogus"), "{e}");
        let c = TrainConfig::from_toml("[env]\ndv_max_km_s = -1.0\n", p).unwrap();
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("env.dv_max_km_s")
        );
        let c = TrainConfig::from_toml("[env]\nduration_days = 0.0\n", p).unwrap();
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("env.duration_days")
        );
        let c = TrainConfig::from_toml("[env]\nn_debris = 0\n", p).unwrap();
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("env.n_debris")
        );
        let c = TrainConfig::from_toml("[ppo]\nbatch_size = 4096\n", p).unwrap();
        assert!(
            c.validate()
                .unwrap_err()
                .to_string()
                .contains("ppo.batch_size")
        );
    }
}
