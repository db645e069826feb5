//! A PPO checkpoint as a [`Planner`]: deterministic (argmax) and masked.

use std::path::Path;

use crate::env::{AdrEnv, EnvConfig, ObsLayout};
use crate::error::Result;
use crate::planner::{Planner, PlannerFactory, PolicyNet};
use crate::ppo::checkpoint;
use crate::ppo::dist::argmax_row;
use crate::ppo::host::HostNet;
use crate::ppo::model::ActorCritic;

/// Acts with the most probable valid action of a network.
#[derive(Debug)]
pub struct PpoPlanner {
    net: NetEval,
    obs: Vec<f32>,
    logits: Vec<f32>,
}

impl PpoPlanner {
    /// A planner over `model` (non-autodiff; its weights are copied to the host).
    pub fn new(model: &ActorCritic) -> Self {
        Self::from_net(NetEval::new(model))
    }

    /// A planner over a network already on the host.
    fn from_net(net: NetEval) -> Self {
        PpoPlanner {
            net,
            obs: Vec::new(),
            logits: Vec::new(),
        }
    }

    /// The network's logits for `env`'s observation.
    pub fn logits(&mut self, env: &AdrEnv) -> Vec<f32> {
        self.observe(env);
        self.net.logits(&self.obs, 1, &mut self.logits);
        self.logits.clone()
    }

    /// Write `env`'s observation, in the network's layout, to `self.obs`.
    fn observe(&mut self, env: &AdrEnv) {
        let layout = self.net.layout();
        self.obs.resize(env.obs_size_as(layout), 0.0);
        env.write_observation_as(layout, &mut self.obs);
    }
}

impl Planner for PpoPlanner {
    fn act(&mut self, env: &AdrEnv) -> Option<usize> {
        if !env.action_masks().iter().any(|&m| m) {
            return None;
        }
        // only the valid actions' logits are read
        self.observe(env);
        let mask = env.action_masks();
        self.net.masked_logits(&self.obs, mask, 1, &mut self.logits);
        Some(argmax_row(&self.logits, mask))
    }
}

/// Check that `model` (the checkpoint `name`) can act on environments of `cfg`.
fn check_fits(model: &ActorCritic, name: &str, cfg: &EnvConfig) -> Result<()> {
    model
        .check_debris(cfg.n_debris)
        .map_err(|e| crate::Error::Checkpoint {
            path: name.into(),
            message: e.to_string(),
        })
}

/// A loaded checkpoint that builds [`PpoPlanner`]s.
pub struct CheckpointFactory {
    label: String,
    model: ActorCritic,
    net: NetEval,
}

impl PlannerFactory for CheckpointFactory {
    fn label(&self) -> String {
        self.label.clone()
    }
    fn build(&self) -> Box<dyn Planner> {
        Box::new(PpoPlanner::from_net(self.net.clone()))
    }
    fn check(&self, cfg: &EnvConfig) -> Result<()> {
        check_fits(&self.model, &self.label, cfg)
    }
}

/// Load the checkpoint at `path` (a checkpoint directory or a run directory) as a planner factory,
/// labelled `label` or by the run directory's name.
///
/// # Errors
/// [`crate::Error::Checkpoint`] for a missing, corrupt or mismatched checkpoint.
pub fn checkpoint_planner(path: &Path, label: Option<String>) -> Result<Box<dyn PlannerFactory>> {
    let dir = checkpoint::resolve(path)?;
    let device = crate::ppo::default_device();
    let (model, _meta) = checkpoint::load_model(&dir, &device)?;
    let label = label.unwrap_or_else(|| checkpoint_name(&dir));
    Ok(Box::new(CheckpointFactory {
        label,
        net: NetEval::new(&model),
        model,
    }))
}

/// A network as search uses it: batched forward passes on the host ([`HostNet`], whatever
/// device the checkpoint was loaded on).
#[derive(Debug, Clone)]
pub struct NetEval {
    host: HostNet,
}

impl NetEval {
    /// The network of `model`, its weights copied to the host.
    pub fn new(model: &ActorCritic) -> Self {
        NetEval {
            host: HostNet::new(model),
        }
    }
}

impl PolicyNet for NetEval {
    fn evaluate(
        &mut self,
        obs: &[f32],
        batch: usize,
        logits: &mut Vec<f32>,
        values: &mut Vec<f32>,
    ) {
        self.host.forward(obs, batch, logits, values);
    }

    fn logits(&mut self, obs: &[f32], batch: usize, logits: &mut Vec<f32>) {
        self.host.forward_logits(obs, batch, logits);
    }

    fn masked_logits(&mut self, obs: &[f32], mask: &[bool], batch: usize, logits: &mut Vec<f32>) {
        self.host.forward_logits_masked(obs, mask, batch, logits);
    }

    fn layout(&self) -> ObsLayout {
        self.host.layout()
    }
}

/// A loaded checkpoint as a [`crate::planner::NetSource`] for search planners.
pub struct CheckpointNet {
    name: String,
    model: ActorCritic,
    net: NetEval,
}

impl crate::planner::NetSource for CheckpointNet {
    fn name(&self) -> String {
        self.name.clone()
    }
    fn instance(&self) -> Box<dyn crate::planner::PolicyNet> {
        Box::new(self.net.clone())
    }
    fn check(&self, cfg: &EnvConfig) -> Result<()> {
        check_fits(&self.model, &self.name, cfg)
    }
}

/// The name a checkpoint directory goes by in tables: the run directory's name (`best/` and
/// `latest/` are named by their run, with the suffix `/latest` for `latest`).
fn checkpoint_name(dir: &Path) -> String {
    let leaf = dir.file_name().and_then(|s| s.to_str());
    let named = |p: &Path| {
        p.file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| "ppo".into())
    };
    match leaf {
        Some("best") => named(dir.parent().unwrap_or(dir)),
        Some("latest") => format!("{}/latest", named(dir.parent().unwrap_or(dir))),
        _ => named(dir),
    }
}

/// Load the checkpoint at `path` (a checkpoint or run directory) as a network source for search.
///
/// # Errors
/// [`crate::Error::Checkpoint`] for a missing, corrupt or mismatched checkpoint.
pub fn checkpoint_net(path: &Path) -> Result<std::sync::Arc<dyn crate::planner::NetSource>> {
    let dir = checkpoint::resolve(path)?;
    let device = crate::ppo::default_device();
    let (model, _meta) = checkpoint::load_model(&dir, &device)?;
    Ok(std::sync::Arc::new(CheckpointNet {
        name: checkpoint_name(&dir),
        net: NetEval::new(&model),
        model,
    }))
}
