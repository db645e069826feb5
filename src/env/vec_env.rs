//! N environments stepped in parallel (on helper threads of their own), with auto-reset.
//!
//! Buffers are contiguous and indexed `[env * obs_size + i]` so that they can be
//! turned into tensors as they are. When an episode ends, the observation that
//! ended it is kept in `final_obs` (for bootstrapping truncated episodes), the
//! environment resets from its own RNG, and `obs` holds the new first observation.
//! Environment i's RNG is seeded with [`env_seed`]`(seed, i)`, so the trajectories
//! depend on the seed only, never on the thread count.

use crate::env::{AdrEnv, EnvConfig, ObsLayout, PlaneMode, StepInfo};
use crate::error::Result;

/// Seed of environment `index` of a vectorized env with base `seed` (SplitMix64 of both).
pub fn env_seed(seed: u64, index: usize) -> u64 {
    let mut z = seed
        ^ (index as u64)
            .wrapping_add(1)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The [`VecEnv::infos`] entry of an environment that has not stepped since its reset.
const NO_STEP: StepInfo = StepInfo {
    dv_used_km_s: 0.0,
    dt_used_s: 0.0,
    h_coe_km: f64::NAN,
    plane_mode: PlaneMode::A,
    t_s: 0.0,
    dv_rem_km_s: 0.0,
    visited_count: 0,
    n_refuel: 0,
    invalid_action: false,
};

/// Summary of a finished episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpisodeStats {
    /// Which environment.
    pub env: usize,
    /// Sum of rewards.
    pub reward: f64,
    /// Steps.
    pub length: usize,
    /// Debris visited.
    pub visits: usize,
    /// Refuels.
    pub refuels: usize,
}

/// Serializable state of a [`VecEnv`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VecEnvSnapshot {
    /// Per environment.
    pub envs: Vec<crate::env::EnvSnapshot>,
    /// Running episode rewards.
    pub ep_reward: Vec<f64>,
    /// Running episode lengths.
    pub ep_len: Vec<usize>,
}

/// One environment's part of a [`VecEnv::step`]: the env and its buffer slices.
struct Job<'a> {
    index: usize,
    env: &'a mut AdrEnv,
    obs: &'a mut [f32],
    fin: &'a mut [f32],
    masks: &'a mut [bool],
    rew: &'a mut f32,
    info: &'a mut StepInfo,
    term: &'a mut bool,
    trunc: &'a mut bool,
    epr: &'a mut f64,
    epl: &'a mut usize,
    layout: ObsLayout,
    act: usize,
    done: Option<EpisodeStats>,
}

impl Job<'_> {
    fn run(&mut self) {
        let env = &mut *self.env;
        let s = env.step(self.act);
        *self.rew = s.reward as f32;
        *self.info = s.info;
        *self.term = s.terminated;
        *self.trunc = s.truncated;
        *self.epr += s.reward;
        *self.epl += 1;
        if s.terminated || s.truncated {
            env.write_observation_as(self.layout, self.fin);
            self.done = Some(EpisodeStats {
                env: self.index,
                reward: *self.epr,
                length: *self.epl,
                visits: env.visited_count(),
                refuels: env.n_refuel(),
            });
            *self.epr = 0.0;
            *self.epl = 0;
            env.reset();
        }
        env.write_observation_as(self.layout, self.obs);
        self.masks.copy_from_slice(env.action_masks());
    }
}

/// A batch of [`AdrEnv`]s with flat buffers.
#[derive(Clone, Debug)]
pub struct VecEnv {
    envs: Vec<AdrEnv>,
    layout: ObsLayout,
    obs_size: usize,
    n_actions: usize,
    /// Current observations, `n_envs × obs_size`.
    pub obs: Vec<f32>,
    /// Current masks, `n_envs × n_actions`.
    pub masks: Vec<bool>,
    /// Rewards of the last step.
    pub rewards: Vec<f32>,
    /// Terminated flags of the last step.
    pub terminated: Vec<bool>,
    /// Truncated flags of the last step.
    pub truncated: Vec<bool>,
    /// Observation that ended the episode, valid where `terminated || truncated`.
    pub final_obs: Vec<f32>,
    /// What each environment's last step reported (for a finished episode: its last step, before
    /// the reset).
    pub infos: Vec<StepInfo>,
    ep_reward: Vec<f64>,
    ep_len: Vec<usize>,
    finished: Vec<EpisodeStats>,
}

impl VecEnv {
    /// `n_envs` environments of `cfg`, env i seeded with [`env_seed`]`(seed, i)`.
    ///
    /// # Errors
    /// [`crate::Error::Config`] for an invalid config or `n_envs == 0`.
    pub fn new(cfg: &EnvConfig, n_envs: usize, seed: u64) -> Result<Self> {
        Self::with_layout(cfg, n_envs, seed, ObsLayout::Spec)
    }

    /// [`new`](Self::new) with observations in `layout` (the spec's for `new`).
    ///
    /// # Errors
    /// As [`new`](Self::new).
    pub fn with_layout(
        cfg: &EnvConfig,
        n_envs: usize,
        seed: u64,
        layout: ObsLayout,
    ) -> Result<Self> {
        if n_envs == 0 {
            return Err(crate::Error::config("n_envs", "must be at least 1"));
        }
        let envs = (0..n_envs)
            .map(|i| {
                let mut e = AdrEnv::new(cfg.clone(), env_seed(seed, i))?;
                e.set_eager_transfers(true);
                Ok(e)
            })
            .collect::<Result<Vec<_>>>()?;
        let os = layout.obs_size(cfg.n_debris);
        let na = cfg.n_debris + 1;
        let mut v = VecEnv {
            obs: vec![0.0; n_envs * os],
            masks: vec![false; n_envs * na],
            rewards: vec![0.0; n_envs],
            terminated: vec![false; n_envs],
            truncated: vec![false; n_envs],
            final_obs: vec![0.0; n_envs * os],
            infos: vec![NO_STEP; n_envs],
            ep_reward: vec![0.0; n_envs],
            ep_len: vec![0; n_envs],
            finished: Vec::new(),
            envs,
            layout,
            obs_size: os,
            n_actions: na,
        };
        for i in 0..n_envs {
            v.load_state(i);
        }
        Ok(v)
    }

    /// Copy environment `i`'s observation and mask into the buffers.
    fn load_state(&mut self, i: usize) {
        let (os, na) = (self.obs_size, self.n_actions);
        let e = &self.envs[i];
        e.write_observation_as(self.layout, &mut self.obs[i * os..(i + 1) * os]);
        self.masks[i * na..(i + 1) * na].copy_from_slice(e.action_masks());
    }

    /// Number of environments.
    pub fn n_envs(&self) -> usize {
        self.envs.len()
    }

    /// Observation length.
    pub fn obs_size(&self) -> usize {
        self.obs_size
    }

    /// Actions per environment.
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }

    /// The environments (read only).
    pub fn envs(&self) -> &[AdrEnv] {
        &self.envs
    }

    /// `f(e, env, item)` for each environment `e` and its item of `items` (one per environment), on
    /// rayon's threads: a read-only pass over the envs that needs a worker state per env (a
    /// planner labelling each env's state, say). An env holds a lazily filled cache, so it is
    /// `Send` but not `Sync`: each is lent to exactly one thread.
    ///
    /// # Panics
    /// When `items` does not have one item per environment.
    pub fn each_env_with<T: Send, R: Send>(
        &mut self,
        items: &mut [T],
        f: impl Fn(usize, &AdrEnv, &mut T) -> R + Sync,
    ) -> Vec<R> {
        assert_eq!(items.len(), self.envs.len(), "one item per environment");
        use rayon::prelude::*;
        self.envs
            .par_iter_mut()
            .zip(items.par_iter_mut())
            .enumerate()
            .map(|(e, (env, item))| f(e, env, item))
            .collect()
    }

    /// Step every environment with its action, in parallel; finished episodes auto-reset.
    ///
    /// The calling thread takes environments one at a time from the front of the batch and
    /// helper threads (rayon's thread count less one, spinning for 200 µs between steps, see
    /// `src/env/helper.rs`; `ADR_HELPER_SPIN_US` changes the spin) from the back, until they
    /// meet: the load balances, and an environment mostly stays on the same core from step to
    /// step. Each environment is stepped by exactly one
    /// thread, so results do not depend on the thread count.
    ///
    /// # Panics
    /// If `actions.len() != n_envs`.
    pub fn step(&mut self, actions: &[usize]) {
        assert_eq!(actions.len(), self.envs.len(), "one action per environment");
        let (os, na) = (self.obs_size, self.n_actions);
        let n = self.envs.len();
        let jobs: Vec<std::sync::Mutex<Job>> = self
            .envs
            .iter_mut()
            .zip(self.obs.chunks_mut(os))
            .zip(self.final_obs.chunks_mut(os))
            .zip(self.masks.chunks_mut(na))
            .zip(self.rewards.iter_mut())
            .zip(self.infos.iter_mut())
            .zip(self.terminated.iter_mut())
            .zip(self.truncated.iter_mut())
            .zip(self.ep_reward.iter_mut())
            .zip(self.ep_len.iter_mut())
            .zip(actions)
            .enumerate()
            .map(
                |(
                    i,
                    (
                        (((((((((env, obs), fin), masks), rew), info), term), trunc), epr), epl),
                        &act,
                    ),
                )| {
                    std::sync::Mutex::new(Job {
                        index: i,
                        env,
                        obs,
                        fin,
                        masks,
                        rew,
                        info,
                        term,
                        trunc,
                        epr,
                        epl,
                        layout: self.layout,
                        act,
                        done: None,
                    })
                },
            )
            .collect();
        // the untaken environments are front..back; the caller takes from the front, helpers
        // from the back, so that each environment mostly stays on one core from step to step
        let span = std::sync::Mutex::new((0usize, n));
        let take = |front: bool| {
            let mut g = span.lock().expect("vec env span");
            if g.0 == g.1 {
                return None;
            }
            Some(if front {
                g.0 += 1;
                g.0 - 1
            } else {
                g.1 -= 1;
                g.1
            })
        };
        let drain = |front: bool| {
            while let Some(i) = take(front) {
                // each index is taken once, so this lock is never contended
                jobs[i].lock().expect("vec env job").run();
            }
        };
        super::helper::run(&drain);
        self.finished.extend(
            jobs.into_iter()
                .filter_map(|j| j.into_inner().expect("vec env job").done),
        );
    }

    /// Start a new episode in environment `i`, its RNG reseeded with `seed` when given (as
    /// [`AdrEnv::reset_seeded`]), else drawn from its own RNG; its running episode sums restart
    /// and its buffers hold the new first observation and mask.
    ///
    /// # Panics
    /// If `i >= n_envs`.
    pub fn reset_env(&mut self, i: usize, seed: Option<u64>) {
        let e = &mut self.envs[i];
        match seed {
            Some(s) => e.reset_seeded(s),
            None => e.reset(),
        }
        self.load_state(i);
        self.rewards[i] = 0.0;
        self.terminated[i] = false;
        self.truncated[i] = false;
        self.infos[i] = NO_STEP;
        self.ep_reward[i] = 0.0;
        self.ep_len[i] = 0;
    }

    /// Capture every environment's state and the running episode sums.
    pub fn snapshot(&self) -> VecEnvSnapshot {
        VecEnvSnapshot {
            envs: self.envs.iter().map(|e| e.snapshot()).collect(),
            ep_reward: self.ep_reward.clone(),
            ep_len: self.ep_len.clone(),
        }
    }

    /// Restore a [`snapshot`](Self::snapshot) taken from a vec env of the same config and size.
    ///
    /// # Errors
    /// [`crate::Error::Other`] if sizes differ.
    pub fn restore(&mut self, s: &VecEnvSnapshot) -> Result<()> {
        if s.envs.len() != self.envs.len() {
            return Err(crate::Error::Other(format!(
                "snapshot has {} environments, run has {}",
                s.envs.len(),
                self.envs.len()
            )));
        }
        for (i, snap) in s.envs.iter().enumerate() {
            self.envs[i].restore(snap)?;
            self.load_state(i);
        }
        self.ep_reward.clone_from(&s.ep_reward);
        self.ep_len.clone_from(&s.ep_len);
        Ok(())
    }

    /// Episodes finished since the last call, in environment order within each step.
    pub fn drain_finished(&mut self) -> Vec<EpisodeStats> {
        std::mem::take(&mut self.finished)
    }
}
