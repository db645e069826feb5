//! Kickstarting: PPO with a search planner's choices added to its loss (issue 13's "added to the
//! PPO loss with a weight"; Schmitt et al., 2018, "Kickstarting deep reinforcement learning").
//!
//! With a `[kickstart]` section, every state of every rollout, the policy's own (DAgger-style:
//! the states it visits, not the expert's), is labelled with the action the expert planner
//! chooses there, and the PPO loss of each minibatch gains `coef × CE`, the cross-entropy of the
//! masked policy toward those labels (the mean of −log π(label | s) over the minibatch's rows).
//! `coef` follows `coef_schedule` over the run (`linear`: down to 0 at `total_steps`, so PPO's
//! own objective takes over, as the paper anneals its distillation weight).
//!
//! Each label is a fresh search from the state (`begin_episode` before every decision, seeded
//! by the row's place in the run), so labels depend on nothing but the state and the run's step:
//! a resumed run labels as the uninterrupted one did, and PPO stays resumable bit for bit. The
//! envs' states are labelled in parallel (rayon), one expert instance per env.

use serde::{Deserialize, Serialize};

use crate::env::VecEnv;
use crate::error::{Error, Result};
use crate::planner::{Planner, PlannerFactory};
use crate::ppo::config::LrSchedule;

/// The `[kickstart]` section.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct KickstartConfig {
    /// The expert planner, in `adr-eval --planners` syntax (e.g.
    /// `"puct:policy=checkpoints/objectwise-randomized,c=0.5,batch=16"`).
    pub expert: String,
    /// Weight of the cross-entropy toward the expert's actions in the PPO loss (at the start,
    /// under `coef_schedule`).
    pub coef: f64,
    /// `constant`, or `linear`: down to 0 at `total_steps`.
    pub coef_schedule: LrSchedule,
    /// SHA-256 of the weights (`model.bpk`) of the checkpoint the expert reads (its `policy=`):
    /// `adr-train` records it when a run starts and refuses to resume the run with other
    /// weights there; given in a config, it pins the expert from the start.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expert_sha256: Option<String>,
}

impl Default for KickstartConfig {
    fn default() -> Self {
        KickstartConfig {
            expert: "rollout".into(),
            coef: 1.0,
            coef_schedule: LrSchedule::Linear,
            expert_sha256: None,
        }
    }
}

impl KickstartConfig {
    /// Check every field.
    ///
    /// # Errors
    /// [`Error::Config`] naming the first bad field (`kickstart.…`).
    pub fn validate(&self) -> Result<()> {
        if self.expert.trim().is_empty() {
            return Err(Error::config(
                "kickstart.expert",
                "name a planner, e.g. \"rollout\"",
            ));
        }
        if !(self.coef.is_finite() && self.coef >= 0.0) {
            return Err(Error::config(
                "kickstart.coef",
                format!("must be a finite number >= 0, got {}", self.coef),
            ));
        }
        Ok(())
    }

    /// The weight when a fraction `progress_remaining` (1 at the start, 0 at the end) of the
    /// run is left.
    pub fn coef_at(&self, progress_remaining: f64) -> f64 {
        self.coef_schedule.at(self.coef, progress_remaining)
    }
}

/// A label's value where the expert chose nothing (it never happens on a live env; such a row
/// counts 0 in the cross-entropy, a mean over all rows).
pub const NO_LABEL: i64 = -1;

/// One expert instance per env of the vectorized env.
pub struct Labeller {
    experts: Vec<Box<dyn Planner>>,
}

impl Labeller {
    /// `n_envs` instances of `expert`.
    pub fn new(expert: &dyn PlannerFactory, n_envs: usize) -> Self {
        Labeller {
            experts: (0..n_envs).map(|_| expert.build()).collect(),
        }
    }

    /// The expert's action in the state of each env of `venv` (one per instance), searched
    /// afresh, the search of env `e` seeded with `first_row + e` (the row's index in the run);
    /// [`NO_LABEL`] where it chose none.
    pub fn label(&mut self, venv: &mut VecEnv, first_row: u64) -> Vec<i64> {
        venv.each_env_with(&mut self.experts, |e, env, x| {
            x.begin_episode(first_row + e as u64);
            x.act(env).map_or(NO_LABEL, |a| a as i64)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The section parses with its defaults and names its bad fields.
    #[test]
    fn the_section_parses_and_names_bad_fields() {
        let p = std::path::Path::new("k.toml");
        let c = crate::ppo::TrainConfig::from_toml(
            "[kickstart]\nexpert = \"greedy-ratio\"\ncoef = 0.5\n",
            p,
        )
        .unwrap();
        let k = c.kickstart.as_ref().unwrap();
        assert_eq!(k.expert, "greedy-ratio");
        assert_eq!(k.coef, 0.5);
        assert_eq!(k.coef_schedule, LrSchedule::Linear);
        assert_eq!(k.coef_at(0.25), 0.125);
        c.validate().unwrap();
        for (text, field) in [
            ("[kickstart]\ncoef = -1.0\n", "kickstart.coef"),
            ("[kickstart]\nexpert = \" \"\n", "kickstart.expert"),
            (
                "[kickstart]\nexpert = \"rollout\"\n[distill]\nexpert = \"rollout\"\n",
                "kickstart",
            ),
        ] {
            let c = crate::ppo::TrainConfig::from_toml(text, p).unwrap();
            let e = c.validate().unwrap_err().to_string();
            assert!(e.contains(field), "{text}: {e}");
        }
        let e = crate::ppo::TrainConfig::from_toml("[kickstart]\nweight = 1.0\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("weight"), "{e}");
    }
}
