//! The rollout buffer: `n_steps` × `n_envs` transitions collected from the vectorized env with
//! the non-autodiff copy of the network (actions sampled from the masked policy, truncated
//! episodes bootstrapped with γ·V(final observation)), then GAE advantages and returns, and the
//! minibatches the update draws from it. The window of the last 100 finished episodes (the
//! `rollout/*` metrics) is kept beside it.

use std::collections::VecDeque;

use burn::tensor::Device;
use rand_chacha::ChaCha8Rng;

use crate::env::VecEnv;
use crate::ppo::dist::sample_row;
use crate::ppo::gae::compute_gae;
use crate::ppo::kickstart::{Labeller, NO_LABEL};
use crate::ppo::model::ActorCritic;
use crate::ppo::train::forward_cpu;
use crate::ppo::update::{Minibatch, normalize};

/// One rollout, flat and row-major: row `s * n_envs + e` is env `e` at step `s`.
pub struct RolloutBuffer {
    n_envs: usize,
    n_steps: usize,
    obs_size: usize,
    n_actions: usize,
    obs: Vec<f32>,
    actions: Vec<i64>,
    masks: Vec<bool>,
    log_probs: Vec<f32>,
    /// V(s) at collection, per row.
    pub values: Vec<f32>,
    rewards: Vec<f32>,
    starts: Vec<bool>,
    adv: Vec<f32>,
    /// GAE returns (advantage + value), per row.
    pub returns: Vec<f32>,
    /// Whether each env's current observation starts an episode.
    last_starts: Vec<bool>,
    /// The expert's action per row when kickstarting ([`crate::ppo::kickstart`]), else empty.
    labels: Vec<i64>,
    /// Weight of the cross-entropy toward `labels` in this rollout's update.
    pub label_coef: f32,
    /// Share of the labelled rows whose sampled action was the expert's (NaN without labels).
    pub agreement: f64,
}

impl RolloutBuffer {
    /// An empty buffer; every env is taken to be at the start of an episode.
    pub fn new(n_envs: usize, n_steps: usize, obs_size: usize, n_actions: usize) -> Self {
        let n = n_envs * n_steps;
        RolloutBuffer {
            n_envs,
            n_steps,
            obs_size,
            n_actions,
            obs: vec![0.0; n * obs_size],
            actions: vec![0; n],
            masks: vec![false; n * n_actions],
            log_probs: vec![0.0; n],
            values: vec![0.0; n],
            rewards: vec![0.0; n],
            starts: vec![false; n],
            adv: vec![0.0; n],
            returns: vec![0.0; n],
            last_starts: vec![true; n_envs],
            labels: Vec::new(),
            label_coef: 0.0,
            agreement: f64::NAN,
        }
    }

    /// Rows per rollout.
    pub fn len(&self) -> usize {
        self.actions.len()
    }

    /// True when a rollout holds no rows (never, for a validated config).
    pub fn is_empty(&self) -> bool {
        self.actions.is_empty()
    }

    /// After a resume at a rollout boundary: an env at step 0 of its episode starts one.
    pub fn sync_starts(&mut self, venv: &VecEnv) {
        for (s, e) in self.last_starts.iter_mut().zip(venv.envs()) {
            *s = e.steps() == 0;
        }
    }

    /// Fill the buffer with one rollout of `venv` under `model` (sampling with `rng`), record
    /// finished episodes in `episodes`, and compute GAE(`gamma`, `lambda`). With `kick` (a
    /// labeller and the run's rows before this rollout), every row is also labelled with the
    /// expert's action in its state, before the policy's sampled action is stepped.
    #[allow(clippy::too_many_arguments)]
    pub fn collect(
        &mut self,
        venv: &mut VecEnv,
        model: &ActorCritic,
        rng: &mut ChaCha8Rng,
        (gamma, lambda): (f32, f32),
        device: &Device,
        episodes: &mut EpisodeWindow,
        mut kick: Option<(&mut Labeller, u64)>,
    ) {
        let (ne, os, na) = (self.n_envs, self.obs_size, self.n_actions);
        let mut actions = vec![0usize; ne];
        self.labels.clear();
        let mut agreed = 0usize;
        for s in 0..self.n_steps {
            let (logits, values) = forward_cpu(model, &venv.obs, ne, device);
            let base = s * ne;
            if let Some((labeller, rows_before)) = kick.as_mut() {
                let labels = labeller.label(venv, *rows_before + base as u64);
                self.labels.extend(labels);
            }
            self.obs[base * os..(base + ne) * os].copy_from_slice(&venv.obs);
            self.masks[base * na..(base + ne) * na].copy_from_slice(&venv.masks);
            for e in 0..ne {
                let (a, lp) = sample_row(
                    &logits[e * na..(e + 1) * na],
                    &venv.masks[e * na..(e + 1) * na],
                    rng,
                );
                actions[e] = a;
                if self.labels.get(base + e) == Some(&(a as i64)) {
                    agreed += 1;
                }
                self.actions[base + e] = a as i64;
                self.log_probs[base + e] = lp;
                self.values[base + e] = values[e];
                self.starts[base + e] = self.last_starts[e];
            }
            venv.step(&actions);
            let bootstrap = self.truncation_values(venv, model, device);
            for (e, (r, start)) in self.rewards[base..base + ne]
                .iter_mut()
                .zip(&mut self.last_starts)
                .enumerate()
            {
                *r = venv.rewards[e] + gamma * bootstrap[e];
                *start = venv.terminated[e] || venv.truncated[e];
            }
            for st in venv.drain_finished() {
                episodes.push(st.reward, st.length, st.visits);
            }
        }
        let labelled = self.labels.iter().filter(|&&l| l != NO_LABEL).count();
        self.agreement = if labelled == 0 {
            f64::NAN
        } else {
            agreed as f64 / labelled as f64
        };
        let (_, last_values) = forward_cpu(model, &venv.obs, ne, device);
        compute_gae(
            &self.rewards,
            &self.values,
            &self.starts,
            &last_values,
            &self.last_starts,
            ne,
            gamma,
            lambda,
            &mut self.adv,
            &mut self.returns,
        );
    }

    /// V(final observation) of each env whose episode was truncated (not terminated) by the
    /// last step, 0 elsewhere: one forward pass over those envs only.
    fn truncation_values(&self, venv: &VecEnv, model: &ActorCritic, device: &Device) -> Vec<f32> {
        let (ne, os) = (self.n_envs, self.obs_size);
        let trunc: Vec<usize> = (0..ne)
            .filter(|&e| venv.truncated[e] && !venv.terminated[e])
            .collect();
        let mut out = vec![0.0f32; ne];
        if !trunc.is_empty() {
            let fo: Vec<f32> = trunc
                .iter()
                .flat_map(|&e| venv.final_obs[e * os..(e + 1) * os].iter().copied())
                .collect();
            let (_, v) = forward_cpu(model, &fo, trunc.len(), device);
            for (j, &e) in trunc.iter().enumerate() {
                out[e] = v[j];
            }
        }
        out
    }

    /// The minibatch of rows `rows`, advantages normalised within it when `normalize_adv`
    /// (and it has more than one row).
    pub fn minibatch(&self, rows: &[usize], normalize_adv: bool) -> Minibatch {
        let (os, na) = (self.obs_size, self.n_actions);
        let mut mb = Minibatch {
            obs: Vec::with_capacity(rows.len() * os),
            actions: Vec::with_capacity(rows.len()),
            masks: Vec::with_capacity(rows.len() * na),
            old_log_probs: Vec::with_capacity(rows.len()),
            old_values: Vec::with_capacity(rows.len()),
            advantages: Vec::with_capacity(rows.len()),
            returns: Vec::with_capacity(rows.len()),
            labels: Vec::new(),
            label_coef: self.label_coef,
        };
        for &i in rows {
            mb.obs.extend_from_slice(&self.obs[i * os..(i + 1) * os]);
            mb.masks
                .extend_from_slice(&self.masks[i * na..(i + 1) * na]);
            mb.actions.push(self.actions[i]);
            mb.old_log_probs.push(self.log_probs[i]);
            mb.old_values.push(self.values[i]);
            mb.advantages.push(self.adv[i]);
            mb.returns.push(self.returns[i]);
            if !self.labels.is_empty() {
                mb.labels.push(self.labels[i]);
            }
        }
        if normalize_adv && mb.len() > 1 {
            normalize(&mut mb.advantages);
        }
        mb
    }
}

/// Rewards, lengths and visits of the last [`EpisodeWindow::SIZE`] finished episodes, oldest
/// first (saved in a checkpoint's trainer state as `ep_rewards`, `ep_lengths`, `ep_visits`).
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct EpisodeWindow {
    #[serde(rename = "ep_rewards")]
    rewards: VecDeque<f64>,
    #[serde(rename = "ep_lengths")]
    lengths: VecDeque<usize>,
    #[serde(rename = "ep_visits")]
    visits: VecDeque<usize>,
}

impl EpisodeWindow {
    /// Episodes kept (SB3's `stats_window_size`).
    pub const SIZE: usize = 100;

    /// Record a finished episode, dropping the oldest beyond [`Self::SIZE`].
    pub fn push(&mut self, reward: f64, length: usize, visits: usize) {
        self.rewards.push_back(reward);
        self.lengths.push_back(length);
        self.visits.push_back(visits);
        if self.rewards.len() > Self::SIZE {
            self.rewards.pop_front();
            self.lengths.pop_front();
            self.visits.pop_front();
        }
    }

    /// Mean (reward, length, visits); NaN before the first episode ends.
    pub fn means(&self) -> (f64, f64, f64) {
        (
            mean(self.rewards.iter().copied()),
            mean(self.lengths.iter().map(|&x| x as f64)),
            mean(self.visits.iter().map(|&x| x as f64)),
        )
    }
}

fn mean(v: impl ExactSizeIterator<Item = f64>) -> f64 {
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else {
        v.sum::<f64>() / n as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The window keeps the newest 100 episodes, oldest dropped first, and round-trips through
    /// the trainer state's JSON under its keys.
    #[test]
    fn episode_window_keeps_the_newest_hundred() {
        let mut w = EpisodeWindow::default();
        assert!(w.means().0.is_nan());
        for k in 0..150 {
            w.push(k as f64, k, 2 * k);
        }
        let (r, l, v) = (&w.rewards, &w.lengths, &w.visits);
        assert_eq!(r.len(), 100);
        assert_eq!(r[0], 50.0);
        assert_eq!(l[99], 149);
        assert_eq!(v[0], 100);
        // mean of 50..=149 is 99.5
        assert_eq!(w.means(), (99.5, 99.5, 199.0));
        let text = serde_json::to_string(&w).unwrap();
        for key in ["\"ep_rewards\"", "\"ep_lengths\"", "\"ep_visits\""] {
            assert!(text.contains(key), "{text}");
        }
        let back: EpisodeWindow = serde_json::from_str(&text).unwrap();
        assert_eq!(back.means(), w.means());
        assert_eq!(back.rewards, w.rewards);
    }
}
