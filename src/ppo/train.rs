//! The training loop: anneal LR, collect, GAE, epochs over shuffled
//! minibatches, KL early stop, log, checkpoint, evaluate.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use burn::module::Module;
use burn::optim::AdamConfig;
use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::env::{AdrEnv, DebrisField, RngState, Scenario, VecEnv, VecEnvSnapshot, case_seed};
use crate::error::{Error, Result, write_atomic};
use crate::ppo::checkpoint::{self, Meta};
use crate::ppo::config::{EVAL_SEED_BASE, GradShards, LrSchedule, TrainConfig};
use crate::ppo::dist::{argmax_row, sample_row};
use crate::ppo::gae::compute_gae;
use crate::ppo::model::ActorCritic;
use crate::ppo::run_dir;
use crate::ppo::update::{
    LossStats, Minibatch, clip_global_norm, normalize, param_ids, sharded_grads,
};

/// Trainer state saved in `latest/state.json` for exact resumption.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainerState {
    /// Environment steps done.
    pub global_step: u64,
    /// Iterations done.
    pub iteration: u64,
    /// Sampling/shuffling RNG.
    pub rng: RngState,
    /// The vectorized env.
    pub venv: VecEnvSnapshot,
    /// Rewards of the last 100 episodes.
    pub ep_rewards: Vec<f64>,
    /// Lengths of the last 100 episodes.
    pub ep_lengths: Vec<usize>,
    /// Visits of the last 100 episodes.
    pub ep_visits: Vec<usize>,
    /// Best held-out mean visits so far.
    pub best_eval: Option<f64>,
    /// Step of the last `latest` write.
    pub last_checkpoint_step: u64,
    /// Step of the last evaluation.
    pub last_eval_step: u64,
}

/// One iteration's metrics (SB3's names).
#[derive(Clone, Debug, Default, Serialize)]
pub struct IterationLog {
    /// time/total_timesteps.
    pub step: u64,
    /// rollout/ep_rew_mean.
    pub ep_rew_mean: f64,
    /// rollout/ep_len_mean.
    pub ep_len_mean: f64,
    /// rollout/visits_mean.
    pub visits_mean: f64,
    /// eval/visits_mean (empty when not evaluated this iteration).
    pub eval_visits_mean: Option<f64>,
    /// train/approx_kl.
    pub approx_kl: f64,
    /// train/clip_fraction.
    pub clip_fraction: f64,
    /// train/entropy_loss.
    pub entropy_loss: f64,
    /// train/policy_gradient_loss.
    pub policy_gradient_loss: f64,
    /// train/value_loss.
    pub value_loss: f64,
    /// train/explained_variance.
    pub explained_variance: f64,
    /// train/learning_rate.
    pub learning_rate: f64,
    /// train/loss.
    pub loss: f64,
    /// time/fps.
    pub fps: f64,
}

impl IterationLog {
    /// Every logged metric with its name, in `metrics.csv`'s column order: the one table the
    /// CSV header, the CSV rows and the TensorBoard scalars are all written from. NaN means
    /// "not measured this iteration" (an empty CSV cell, no TensorBoard point).
    pub fn fields(&self) -> [(&'static str, f64); 14] {
        [
            ("step", self.step as f64),
            ("rollout/ep_rew_mean", self.ep_rew_mean),
            ("rollout/ep_len_mean", self.ep_len_mean),
            ("rollout/visits_mean", self.visits_mean),
            (
                "eval/visits_mean",
                self.eval_visits_mean.unwrap_or(f64::NAN),
            ),
            ("train/approx_kl", self.approx_kl),
            ("train/clip_fraction", self.clip_fraction),
            ("train/entropy_loss", self.entropy_loss),
            ("train/policy_gradient_loss", self.policy_gradient_loss),
            ("train/value_loss", self.value_loss),
            ("train/explained_variance", self.explained_variance),
            ("train/learning_rate", self.learning_rate),
            ("train/loss", self.loss),
            ("time/fps", self.fps),
        ]
    }

    /// The column names of [`Self::fields`].
    pub fn columns() -> [&'static str; 14] {
        IterationLog::default().fields().map(|(name, _)| name)
    }
}

/// One `metrics.csv` row of `fields`' values, comma-separated; NaN (not measured) is an empty
/// cell.
pub(crate) fn csv_row(fields: &[(&str, f64)]) -> String {
    fields
        .iter()
        .map(|(_, v)| {
            if v.is_nan() {
                String::new()
            } else {
                v.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join(",")
}

/// Options of a training call beside the config.
#[derive(Clone, Debug, Default)]
pub struct TrainOptions {
    /// Continue from `run_dir/latest`.
    pub resume: bool,
    /// Show a progress bar.
    pub progress: bool,
    /// Set to stop after the current iteration (Ctrl-C): a checkpoint is written first.
    pub stop: Option<Arc<AtomicBool>>,
    /// Stop after this many iterations (benchmarks, tests); the run can be resumed.
    pub max_iterations: Option<u64>,
    /// Write no files at all (benchmarks).
    pub dry: bool,
    /// Delete what a non-empty run directory holds before a fresh run (else it is refused).
    pub overwrite: bool,
}

/// What a training call did.
#[derive(Clone, Debug)]
pub struct TrainSummary {
    /// Environment steps done.
    pub global_step: u64,
    /// Iterations done.
    pub iterations: u64,
    /// Last iteration's log.
    pub last: IterationLog,
    /// Wall seconds of this call.
    pub seconds: f64,
    /// Seconds spent collecting rollouts.
    pub rollout_seconds: f64,
    /// Seconds spent in updates.
    pub update_seconds: f64,
    /// Minibatch gradient steps done.
    pub gradient_steps: u64,
    /// Best held-out mean visits.
    pub best_eval: Option<f64>,
    /// The final network.
    pub model: ActorCritic,
}

struct Buffer {
    obs: Vec<f32>,
    actions: Vec<i64>,
    masks: Vec<bool>,
    log_probs: Vec<f32>,
    values: Vec<f32>,
    rewards: Vec<f32>,
    starts: Vec<bool>,
    adv: Vec<f32>,
    ret: Vec<f32>,
}

impl Buffer {
    fn new(n: usize, os: usize, na: usize) -> Self {
        Buffer {
            obs: vec![0.0; n * os],
            actions: vec![0; n],
            masks: vec![false; n * na],
            log_probs: vec![0.0; n],
            values: vec![0.0; n],
            rewards: vec![0.0; n],
            starts: vec![false; n],
            adv: vec![0.0; n],
            ret: vec![0.0; n],
        }
    }
}

/// One forward pass of the non-autodiff `model` on `rows` observations: (logits, values).
pub(crate) fn forward_cpu(
    model: &ActorCritic,
    obs: &[f32],
    rows: usize,
    device: &Device,
) -> (Vec<f32>, Vec<f32>) {
    let os = obs.len() / rows;
    let x = Tensor::<2>::from_data(TensorData::new(obs.to_vec(), [rows, os]), device);
    let (logits, values) = model.forward(x);
    (
        logits.into_data().try_to_vec::<f32>().expect("f32 logits"),
        values.into_data().try_to_vec::<f32>().expect("f32 values"),
    )
}

/// Mean debris visited by the deterministic masked policy on the fixed held-out fields
/// (seeds [`EVAL_SEED_BASE`] + k) of each scenario, episodes stepped in lockstep.
pub fn evaluate_policy(
    model: &ActorCritic,
    cfg: &TrainConfig,
    scenarios: &[Scenario],
    episodes: usize,
    device: &Device,
) -> f64 {
    let mut total = 0.0;
    let mut count = 0usize;
    for &sc in scenarios {
        let mut ec = cfg.env.clone();
        ec.scenario = sc;
        ec.randomize = false;
        ec.dv_max_km_s = None;
        ec.duration_days = None;
        let mut envs: Vec<AdrEnv> = (0..episodes)
            .map(|k| {
                let mut e = AdrEnv::new(ec.clone(), 0).expect("validated");
                e.reset_with(
                    &DebrisField::from_seed(case_seed(EVAL_SEED_BASE, k as u64), &ec),
                    ec.mission(),
                );
                e
            })
            .collect();
        let os = envs[0].obs_size();
        let na = envs[0].n_actions();
        loop {
            let live: Vec<usize> = (0..episodes).filter(|&i| !envs[i].is_done()).collect();
            if live.is_empty() {
                break;
            }
            let mut obs = vec![0.0f32; live.len() * os];
            for (j, &i) in live.iter().enumerate() {
                envs[i].write_observation(&mut obs[j * os..(j + 1) * os]);
            }
            let (logits, _) = forward_cpu(model, &obs, live.len(), device);
            for (j, &i) in live.iter().enumerate() {
                let a = argmax_row(&logits[j * na..(j + 1) * na], envs[i].action_masks());
                envs[i].step(a);
            }
        }
        total += envs.iter().map(|e| e.visited_count() as f64).sum::<f64>();
        count += episodes;
    }
    total / count as f64
}

fn mean(v: impl ExactSizeIterator<Item = f64>) -> f64 {
    let n = v.len();
    if n == 0 {
        f64::NAN
    } else {
        v.sum::<f64>() / n as f64
    }
}

fn explained_variance(pred: &[f32], target: &[f32]) -> f64 {
    let n = target.len() as f64;
    let m = target.iter().map(|&x| x as f64).sum::<f64>() / n;
    let var_y = target.iter().map(|&x| (x as f64 - m).powi(2)).sum::<f64>() / n;
    let d: Vec<f64> = target
        .iter()
        .zip(pred)
        .map(|(&y, &p)| y as f64 - p as f64)
        .collect();
    let md = d.iter().sum::<f64>() / n;
    let var_d = d.iter().map(|x| (x - md).powi(2)).sum::<f64>() / n;
    if var_y == 0.0 {
        f64::NAN
    } else {
        1.0 - var_d / var_y
    }
}

fn meta_of(cfg: &TrainConfig, step: u64, eval: Option<f64>) -> Meta {
    Meta::new(cfg.env.clone(), cfg.policy.clone(), step, eval)
}

/// Read the resolved config of a run directory (`config.toml`).
///
/// # Errors
/// I/O or parse errors naming the file.
pub fn read_run_config(run_dir: &Path) -> Result<TrainConfig> {
    let p = run_dir.join("config.toml");
    let text = std::fs::read_to_string(&p).map_err(|e| Error::io(&p, e))?;
    TrainConfig::from_toml(&text, &p)
}

/// `cfg` with `ppo.grad_shards = "auto"` replaced by the count [`GradShards::resolve`] gives for
/// `model` on this machine's threads (said on stderr when `tell`), and that count.
pub fn with_shards_resolved(
    cfg: &TrainConfig,
    model: &ActorCritic,
    tell: bool,
) -> (TrainConfig, usize) {
    let mut c = cfg.clone();
    let threads = rayon::current_num_threads();
    let (macs, params) = (model.macs(), model.parameters());
    let n = c
        .ppo
        .grad_shards
        .resolve(c.ppo.batch_size, macs, params, threads);
    if c.ppo.grad_shards == GradShards::Auto {
        if tell {
            eprintln!(
                "adr-train: grad_shards \"auto\" = {n} (minibatch {} rows × {:.2} MMAC per row \
                 over {params} parameters, {threads} threads)",
                c.ppo.batch_size,
                macs as f64 / 1e6
            );
        }
        c.ppo.grad_shards = GradShards::Fixed(n);
    }
    (c, n)
}

/// Write `cfg` as the resolved config of its run directory (`config.toml`, atomically).
///
/// # Errors
/// I/O errors naming the file.
pub fn write_run_config(cfg: &TrainConfig) -> Result<()> {
    let text = toml::to_string_pretty(cfg).map_err(|e| Error::Other(e.to_string()))?;
    write_atomic(&cfg.run_dir.join("config.toml"), text.as_bytes())
}

/// The Adam state saved at `path` into `optim`.
fn load_optim(
    optim: burn::optim::ModuleOptimizer,
    path: &Path,
) -> Result<burn::optim::ModuleOptimizer> {
    optim.load(path).map_err(|e| Error::Checkpoint {
        path: path.to_path_buf(),
        message: e.to_string(),
    })
}

/// Train (or resume) the run of `cfg`.
///
/// # Errors
/// Invalid config, I/O, a corrupt checkpoint on resume, or [`Error::NonFinite`] when the loss or
/// the parameters stop being finite (the last good checkpoint is kept).
pub fn train(cfg: &TrainConfig, opts: &TrainOptions) -> Result<TrainSummary> {
    let derived = cfg.validate()?;
    let device = crate::ppo::device(cfg.backend)?;
    let ad = device.clone().autodiff();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut model = ActorCritic::new(&cfg.policy, cfg.env.n_debris, &mut rng, &ad)?;
    // `grad_shards = "auto"` becomes a count now, and the run's config.toml records the count
    let (resolved, shards) = with_shards_resolved(cfg, &model, opts.progress);
    let cfg = &resolved;
    let p = &cfg.ppo;
    let run_dir: PathBuf = cfg.run_dir.clone();
    let (os, na, ne, ns) = (
        cfg.env.obs_size(),
        cfg.env.n_debris + 1,
        p.n_envs,
        p.n_steps,
    );
    let mut optim = AdamConfig::new().with_epsilon(p.adam_eps as f32).init();
    let mut venv = VecEnv::new(&cfg.env, ne, cfg.seed.wrapping_add(1))?;
    let mut state = TrainerState {
        global_step: 0,
        iteration: 0,
        rng: RngState::capture(&rng),
        venv: venv.snapshot(),
        ep_rewards: vec![],
        ep_lengths: vec![],
        ep_visits: vec![],
        best_eval: None,
        last_checkpoint_step: 0,
        last_eval_step: 0,
    };
    // held until this call returns: a second trainer on the directory is refused
    let _lock = if opts.dry {
        None
    } else {
        Some(run_dir::RunLock::acquire(&run_dir)?)
    };
    if opts.resume {
        let run_cfg = read_run_config(&run_dir)?;
        run_dir::check_resume(&run_cfg, cfg)?;
        let dir = run_dir.join("latest");
        if !dir.join("meta.json").is_file() {
            return Err(Error::Checkpoint {
                path: dir,
                message: "the run has no checkpoint to resume from yet (it stopped before its \
                          first one); start it again with --overwrite"
                    .into(),
            });
        }
        let (m, meta) = checkpoint::load_model(&dir, &ad)?;
        if meta.policy != cfg.policy || meta.env != cfg.env {
            return Err(Error::Checkpoint {
                path: dir.join("meta.json"),
                message: format!(
                    "its {} differs from the run's config.toml; the checkpoint belongs to \
                     another run",
                    if meta.policy != cfg.policy {
                        "policy"
                    } else {
                        "env"
                    }
                ),
            });
        }
        model = m;
        optim = load_optim(optim, &dir.join("optim.bpk"))?;
        let sp = dir.join("state.json");
        let text = std::fs::read_to_string(&sp).map_err(|e| Error::io(&sp, e))?;
        state = serde_json::from_str(&text).map_err(|e| Error::Checkpoint {
            path: sp.clone(),
            message: format!("corrupt state: {e}"),
        })?;
        rng = state.rng.restore()?;
        venv.restore(&state.venv)?;
        run_dir::repair_for_resume(&run_dir, state.global_step, &IterationLog::columns())?;
        if run_cfg.total_steps != cfg.total_steps {
            write_run_config(cfg)?;
        }
    } else if let Some(init) = &cfg.init {
        // warm start: the weights (and optionally the Adam state) of a compatible checkpoint
        let dir = checkpoint::resolve(&init.checkpoint)?;
        let (m, meta) = checkpoint::load_model(&dir, &ad)?;
        if meta.policy != cfg.policy || meta.env.n_debris != cfg.env.n_debris {
            return Err(Error::Checkpoint {
                path: dir.join("meta.json"),
                message: format!(
                    "--init needs a network of this run's shape: the checkpoint has {:?} policy \
                     on {} debris, the config {:?} on {}",
                    meta.policy, meta.env.n_debris, cfg.policy, cfg.env.n_debris
                ),
            });
        }
        model = m;
        if init.optimizer == crate::ppo::config::InitOptimizer::Carried {
            let op = dir.join("optim.bpk");
            if !op.is_file() {
                return Err(Error::Checkpoint {
                    path: op,
                    message: "init.optimizer = \"carried\" needs the checkpoint's Adam state \
                              (a run's latest/ has one; best/ and distilled checkpoints do not)"
                        .into(),
                });
            }
            optim = load_optim(optim, &op)?;
        }
    }
    if !opts.resume && !opts.dry {
        run_dir::check_fresh(&run_dir, opts.overwrite)?;
        write_run_config(cfg)?;
    }
    let ids = param_ids(&model);
    let mut ep_r: VecDeque<f64> = state.ep_rewards.iter().copied().collect();
    let mut ep_l: VecDeque<usize> = state.ep_lengths.iter().copied().collect();
    let mut ep_v: VecDeque<usize> = state.ep_visits.iter().copied().collect();
    let mut tb =
        (!opts.dry).then(|| tensorboard_rs::summary_writer::SummaryWriter::new(run_dir.join("tb")));
    let csv_path = run_dir.join("metrics.csv");
    if !opts.dry && !csv_path.exists() {
        write_atomic(
            &csv_path,
            format!("{}\n", IterationLog::columns().join(",")).as_bytes(),
        )?;
    }
    let bar = if opts.progress {
        let b = indicatif::ProgressBar::new(cfg.total_steps);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} steps {per_sec} [{elapsed_precise} < {eta_precise}] {msg}",
            )
            .expect("template"),
        );
        b.set_position(state.global_step);
        Some(b)
    } else {
        None
    };
    let save_latest = |model: &ActorCritic,
                       optim: &burn::optim::ModuleOptimizer,
                       st: &TrainerState|
     -> Result<()> {
        checkpoint::write_dir(&run_dir.join("latest"), |d| {
            checkpoint::save_model(d, model, &meta_of(cfg, st.global_step, st.best_eval))?;
            let op = d.join("optim.bpk");
            optim.save(&op).map_err(|e| Error::Checkpoint {
                path: op.clone(),
                message: e.to_string(),
            })?;
            let text = serde_json::to_string(st).map_err(|e| Error::Other(e.to_string()))?;
            write_atomic(&d.join("state.json"), text.as_bytes())
        })
    };

    let n = derived.rollout_size;
    let mut buf = Buffer::new(n, os, na);
    let mut last_starts = vec![true; ne];
    if opts.resume {
        // episode-start flags at the rollout boundary: env at step 0 of its episode
        for (i, e) in venv.envs().iter().enumerate() {
            last_starts[i] = e.steps() == 0;
        }
    }
    let t_call = Instant::now();
    let (mut t_roll, mut t_upd) = (0.0f64, 0.0f64);
    let mut grad_steps = 0u64;
    let mut last = IterationLog::default();
    let mut iters_this_call = 0u64;
    while state.global_step < cfg.total_steps {
        if opts.max_iterations.is_some_and(|m| iters_this_call >= m) {
            break;
        }
        let t_iter = Instant::now();
        // 1. learning rate
        let progress_remaining = 1.0 - state.global_step as f64 / cfg.total_steps as f64;
        let lr = match p.lr_schedule {
            LrSchedule::Constant => p.learning_rate,
            LrSchedule::Linear => p.learning_rate * progress_remaining,
        };
        // 2. collect a rollout with the non-autodiff copy
        let t0 = Instant::now();
        let infer = model.valid();
        for s in 0..ns {
            let (logits, values) = forward_cpu(&infer, &venv.obs, ne, &device);
            let base = s * ne;
            buf.obs[base * os..(base + ne) * os].copy_from_slice(&venv.obs);
            buf.masks[base * na..(base + ne) * na].copy_from_slice(&venv.masks);
            let mut actions = vec![0usize; ne];
            for e in 0..ne {
                let (a, lp) = sample_row(
                    &logits[e * na..(e + 1) * na],
                    &venv.masks[e * na..(e + 1) * na],
                    &mut rng,
                );
                actions[e] = a;
                buf.actions[base + e] = a as i64;
                buf.log_probs[base + e] = lp;
                buf.values[base + e] = values[e];
                buf.starts[base + e] = last_starts[e];
            }
            venv.step(&actions);
            // bootstrap truncated episodes with γ·V(final observation)
            let trunc: Vec<usize> = (0..ne)
                .filter(|&e| venv.truncated[e] && !venv.terminated[e])
                .collect();
            let mut trunc_v = vec![0.0f32; ne];
            if !trunc.is_empty() {
                let fo: Vec<f32> = trunc
                    .iter()
                    .flat_map(|&e| venv.final_obs[e * os..(e + 1) * os].iter().copied())
                    .collect();
                let (_, v) = forward_cpu(&infer, &fo, trunc.len(), &device);
                for (j, &e) in trunc.iter().enumerate() {
                    trunc_v[e] = v[j];
                }
            }
            for e in 0..ne {
                buf.rewards[base + e] = venv.rewards[e]
                    + if venv.truncated[e] {
                        p.gamma as f32 * trunc_v[e]
                    } else {
                        0.0
                    };
                last_starts[e] = venv.terminated[e] || venv.truncated[e];
            }
            for st in venv.drain_finished() {
                ep_r.push_back(st.reward);
                ep_l.push_back(st.length);
                ep_v.push_back(st.visits);
                if ep_r.len() > 100 {
                    ep_r.pop_front();
                    ep_l.pop_front();
                    ep_v.pop_front();
                }
            }
        }
        let (_, last_values) = forward_cpu(&infer, &venv.obs, ne, &device);
        compute_gae(
            &buf.rewards,
            &buf.values,
            &buf.starts,
            &last_values,
            &last_starts,
            ne,
            p.gamma as f32,
            p.gae_lambda as f32,
            &mut buf.adv,
            &mut buf.ret,
        );
        state.global_step += n as u64;
        t_roll += t0.elapsed().as_secs_f64();

        // 3. update: epochs over shuffled minibatches
        let t1 = Instant::now();
        let mut stats_sum = LossStats::default();
        let mut n_stats = 0usize;
        let mut kls = Vec::new();
        let mut idx: Vec<usize> = (0..n).collect();
        'epochs: for _ in 0..p.n_epochs {
            idx.shuffle(&mut rng);
            for chunk in idx.chunks(p.batch_size) {
                let mut mb = Minibatch {
                    obs: Vec::with_capacity(chunk.len() * os),
                    actions: Vec::with_capacity(chunk.len()),
                    masks: Vec::with_capacity(chunk.len() * na),
                    old_log_probs: Vec::with_capacity(chunk.len()),
                    old_values: Vec::with_capacity(chunk.len()),
                    advantages: Vec::with_capacity(chunk.len()),
                    returns: Vec::with_capacity(chunk.len()),
                };
                for &i in chunk {
                    mb.obs.extend_from_slice(&buf.obs[i * os..(i + 1) * os]);
                    mb.masks.extend_from_slice(&buf.masks[i * na..(i + 1) * na]);
                    mb.actions.push(buf.actions[i]);
                    mb.old_log_probs.push(buf.log_probs[i]);
                    mb.old_values.push(buf.values[i]);
                    mb.advantages.push(buf.adv[i]);
                    mb.returns.push(buf.ret[i]);
                }
                if p.normalize_advantage && mb.len() > 1 {
                    normalize(&mut mb.advantages);
                }
                let (st, mut gp) = sharded_grads(&model, &mb, shards, &ids, p, p.clip_range, &ad);
                if !st.loss.is_finite() {
                    return Err(Error::NonFinite {
                        step: state.global_step,
                        message: format!("loss = {}", st.loss),
                    });
                }
                kls.push(st.approx_kl);
                if let Some(tk) = p.target_kl
                    && st.approx_kl > 1.5 * tk
                {
                    break 'epochs;
                }
                clip_global_norm(&mut gp, &ids, p.max_grad_norm);
                model = optim.step(lr, model, gp);
                grad_steps += 1;
                stats_sum.add_scaled(&st, 1.0);
                n_stats += 1;
            }
        }
        if model.first_non_finite().is_some() {
            return Err(Error::NonFinite {
                step: state.global_step,
                message: "a network parameter is NaN or infinite".into(),
            });
        }
        t_upd += t1.elapsed().as_secs_f64();
        state.iteration += 1;
        iters_this_call += 1;

        // 4. log
        let k = n_stats.max(1) as f64;
        last = IterationLog {
            step: state.global_step,
            ep_rew_mean: mean(ep_r.iter().copied()),
            ep_len_mean: mean(ep_l.iter().map(|&x| x as f64)),
            visits_mean: mean(ep_v.iter().map(|&x| x as f64)),
            eval_visits_mean: None,
            approx_kl: kls.iter().sum::<f64>() / kls.len().max(1) as f64,
            clip_fraction: stats_sum.clip_fraction / k,
            entropy_loss: stats_sum.entropy_loss / k,
            policy_gradient_loss: stats_sum.policy_gradient_loss / k,
            value_loss: stats_sum.value_loss / k,
            explained_variance: explained_variance(&buf.values, &buf.ret),
            learning_rate: lr,
            loss: stats_sum.loss / k,
            fps: n as f64 / t_iter.elapsed().as_secs_f64(),
        };
        let done = state.global_step >= cfg.total_steps;
        let eval_due =
            cfg.eval_every > 0 && state.global_step - state.last_eval_step >= cfg.eval_every;
        if !opts.dry && (eval_due || done) {
            let v = evaluate_policy(
                &model.valid(),
                cfg,
                &cfg.eval_scenarios,
                cfg.eval_episodes,
                &device,
            );
            last.eval_visits_mean = Some(v);
            state.last_eval_step = state.global_step;
            if state.best_eval.is_none_or(|b| v > b) {
                state.best_eval = Some(v);
                checkpoint::write_dir(&run_dir.join("best"), |d| {
                    checkpoint::save_model(
                        d,
                        &model.valid(),
                        &meta_of(cfg, state.global_step, Some(v)),
                    )
                })?;
            }
        }
        if let Some(w) = tb.as_mut() {
            let s = state.global_step as usize;
            let fields = last.fields();
            for (tag, v) in &fields[1..] {
                if v.is_finite() {
                    w.add_scalar(tag, *v as f32, s);
                }
            }
            w.flush();
            let row = csv_row(&fields);
            use std::io::Write;
            let mut f = std::fs::OpenOptions::new()
                .append(true)
                .open(&csv_path)
                .map_err(|e| Error::io(&csv_path, e))?;
            writeln!(f, "{row}").map_err(|e| Error::io(&csv_path, e))?;
        }
        if let Some(b) = &bar {
            b.set_position(state.global_step);
            b.set_message(format!(
                "visits {:.2}{}",
                last.visits_mean,
                last.eval_visits_mean
                    .map_or(String::new(), |v| format!(" eval {v:.2}"))
            ));
        }
        // 5. checkpoint
        let stop = opts.stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst));
        let ck_due = state.global_step - state.last_checkpoint_step >= cfg.checkpoint_every;
        let last_of_call = opts.max_iterations.is_some_and(|m| iters_this_call >= m);
        if !opts.dry && (ck_due || done || stop || last_of_call) {
            state.last_checkpoint_step = state.global_step;
            state.rng = RngState::capture(&rng);
            state.venv = venv.snapshot();
            state.ep_rewards = ep_r.iter().copied().collect();
            state.ep_lengths = ep_l.iter().copied().collect();
            state.ep_visits = ep_v.iter().copied().collect();
            save_latest(&model, &optim, &state)?;
        }
        if stop {
            break;
        }
    }
    if let Some(b) = &bar {
        b.finish();
    }
    Ok(TrainSummary {
        global_step: state.global_step,
        iterations: state.iteration,
        last,
        seconds: t_call.elapsed().as_secs_f64(),
        rollout_seconds: t_roll,
        update_seconds: t_upd,
        gradient_steps: grad_steps,
        best_eval: state.best_eval,
        model,
    })
}
