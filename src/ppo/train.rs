//! The training loop: anneal LR, collect, GAE, epochs over shuffled
//! minibatches, KL early stop, log, checkpoint, evaluate.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use crate::ppo::adam;
use burn::module::Module;
use burn::tensor::Device;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::env::{AdrEnv, DebrisField, RngState, Scenario, VecEnv, VecEnvSnapshot, case_seed};
use crate::error::{Error, Result, write_atomic};
use crate::planner::PlannerFactory;
use crate::ppo::checkpoint::{self, Meta};
use crate::ppo::config::{
    AUTO_REUSE_PER_SHARD, AUTO_REUSE_PER_SPLIT_SHARD, EVAL_SEED_BASE, GradShards, TrainConfig,
};
use crate::ppo::dist::argmax_row;
use crate::ppo::kickstart::Labeller;
use crate::ppo::metrics::{MetricsWriter, progress_message};
use crate::ppo::model::ActorCritic;
use crate::ppo::rollout::{EpisodeWindow, RolloutBuffer};
use crate::ppo::run_dir;
use crate::ppo::update::{UpdateStats, param_ids, ppo_update};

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
    /// The last 100 episodes (`ep_rewards`, `ep_lengths`, `ep_visits` in `state.json`).
    #[serde(flatten)]
    pub episodes: EpisodeWindow,
    /// Best held-out mean visits so far.
    pub best_eval: Option<f64>,
    /// Step of the last `latest` write.
    pub last_checkpoint_step: u64,
    /// Step of the last evaluation.
    pub last_eval_step: u64,
}

impl TrainerState {
    /// The state of a run that has not started: step 0, `rng` and `venv` as they are.
    pub fn fresh(rng: &ChaCha8Rng, venv: &VecEnv) -> Self {
        TrainerState {
            global_step: 0,
            iteration: 0,
            rng: RngState::capture(rng),
            venv: venv.snapshot(),
            episodes: EpisodeWindow::default(),
            best_eval: None,
            last_checkpoint_step: 0,
            last_eval_step: 0,
        }
    }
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
    /// The kickstarting figures, when the run has a `[kickstart]` section.
    pub kickstart: Option<KickstartLog>,
}

/// One iteration's kickstarting figures ([`crate::ppo::kickstart`]).
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct KickstartLog {
    /// train/kickstart_coef: the cross-entropy's weight this iteration.
    pub coef: f64,
    /// train/kickstart_loss: the mean cross-entropy toward the expert's labels.
    pub loss: f64,
    /// rollout/expert_agreement: share of the rollout's rows whose sampled action was the
    /// expert's.
    pub agreement: f64,
}

impl IterationLog {
    /// Every logged metric with its name, in `metrics.csv`'s column order: the one table the
    /// CSV header, the CSV rows and the TensorBoard scalars are all written from. NaN means
    /// "not measured this iteration" (an empty CSV cell, no TensorBoard point).
    pub fn fields(&self) -> Vec<(&'static str, f64)> {
        let mut f = vec![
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
        ];
        // a kickstarted run's three columns come last, so a plain run's table is SB3's
        if let Some(k) = &self.kickstart {
            f.extend([
                ("train/kickstart_coef", k.coef),
                ("train/kickstart_loss", k.loss),
                ("rollout/expert_agreement", k.agreement),
            ]);
        }
        f
    }

    /// The column names of [`Self::fields`], for a run with or without kickstarting.
    pub fn columns(kickstart: bool) -> Vec<&'static str> {
        let log = IterationLog {
            kickstart: kickstart.then(KickstartLog::default),
            ..IterationLog::default()
        };
        log.fields().into_iter().map(|(name, _)| name).collect()
    }

    /// The fields the progress line shows, with their labels.
    /// (The expert's agreement shows only in a kickstarted run, whose table has it.)
    pub const PROGRESS: [(&'static str, &'static str); 3] = [
        ("rollout/visits_mean", "visits"),
        ("eval/visits_mean", "eval"),
        ("rollout/expert_agreement", "expert"),
    ];

    /// The log of the iteration that ended at `step` (not evaluated): the episode window's
    /// means, the update's statistics, the rollout's explained variance, the learning rate, and
    /// the steps per second since `started`.
    pub fn new(
        step: u64,
        episodes: &EpisodeWindow,
        upd: &UpdateStats,
        buf: &RolloutBuffer,
        learning_rate: f64,
        started: Instant,
    ) -> Self {
        let (ep_rew_mean, ep_len_mean, visits_mean) = episodes.means();
        let m = &upd.mean;
        IterationLog {
            step,
            ep_rew_mean,
            ep_len_mean,
            visits_mean,
            eval_visits_mean: None,
            approx_kl: upd.approx_kl,
            clip_fraction: m.clip_fraction,
            entropy_loss: m.entropy_loss,
            policy_gradient_loss: m.policy_gradient_loss,
            value_loss: m.value_loss,
            explained_variance: explained_variance(&buf.values, &buf.returns),
            learning_rate,
            loss: m.loss,
            fps: buf.len() as f64 / started.elapsed().as_secs_f64(),
            kickstart: None,
        }
    }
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

/// One forward pass of the non-autodiff `model` on `rows` observations: (logits, values).
pub(crate) fn forward_cpu(
    model: &ActorCritic,
    obs: &[f32],
    rows: usize,
    device: &Device,
) -> (Vec<f32>, Vec<f32>) {
    model.forward_host(obs, rows, device)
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
        let layout = model.layout();
        let os = envs[0].obs_size_as(layout);
        let na = envs[0].n_actions();
        loop {
            let live: Vec<usize> = (0..episodes).filter(|&i| !envs[i].is_done()).collect();
            if live.is_empty() {
                break;
            }
            let mut obs = vec![0.0f32; live.len() * os];
            for (j, &i) in live.iter().enumerate() {
                envs[i].write_observation_as(layout, &mut obs[j * os..(j + 1) * os]);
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

/// The row-block count `shards` gives for minibatches of `batch_size` rows of `model` on this
/// machine's threads. A model whose networks already run on tasks of their own (the MLP's policy
/// and value networks, [`ActorCritic::concurrent_networks`]) splits its rows only from
/// [`AUTO_REUSE_PER_SPLIT_SHARD`] of weight reuse per block, others from [`AUTO_REUSE_PER_SHARD`].
pub fn shard_count(shards: GradShards, batch_size: usize, model: &ActorCritic) -> usize {
    let per_shard = if model.concurrent_networks() > 1 {
        AUTO_REUSE_PER_SPLIT_SHARD
    } else {
        AUTO_REUSE_PER_SHARD
    };
    shards.resolve(
        batch_size,
        (model.macs(), model.parameters()),
        rayon::current_num_threads(),
        per_shard,
    )
}

/// The count `shards` (the setting named `field`, for minibatches of `batch_size` rows) gives
/// for `model` on this machine's threads, as [`shard_count`]; what `"auto"` resolved to is said
/// on stderr when `tell`.
pub fn announce_shards(
    field: &str,
    shards: GradShards,
    batch_size: usize,
    model: &ActorCritic,
    tell: bool,
) -> usize {
    let n = shard_count(shards, batch_size, model);
    if shards == GradShards::Auto && tell {
        eprintln!(
            "adr-train: {field} \"auto\" = {n} (minibatch {batch_size} rows × {:.2} MMAC per row \
             over {} parameters, {} threads, {} network(s) stepped at once)",
            model.macs() as f64 / 1e6,
            model.parameters(),
            rayon::current_num_threads(),
            model.concurrent_networks()
        );
    }
    n
}

/// `cfg` with `ppo.grad_shards = "auto"` replaced by the count [`GradShards::resolve`] gives for
/// `model` on this machine's threads (said on stderr when `tell`), and that count.
pub fn with_shards_resolved(
    cfg: &TrainConfig,
    model: &ActorCritic,
    tell: bool,
) -> (TrainConfig, usize) {
    let mut c = cfg.clone();
    let n = announce_shards(
        "ppo.grad_shards",
        c.ppo.grad_shards,
        c.ppo.batch_size,
        model,
        tell,
    );
    c.ppo.grad_shards = GradShards::Fixed(n);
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

/// Train (or resume) the run of `cfg`: the loop of sb3-contrib's `ppo_mask.py`, one named step
/// per line. Per iteration: the learning rate of the schedule, a rollout
/// ([`RolloutBuffer::collect`]), the update ([`ppo_update`]), the logged table
/// ([`IterationLog`]), a held-out evaluation when due (a new best is written to `best/`), and a
/// resumable checkpoint in `latest/` when due ([`checkpoint::save_resumable`]).
///
/// # Errors
/// Invalid config, I/O, a corrupt checkpoint on resume, or [`Error::NonFinite`] when the loss or
/// the parameters stop being finite (the last good checkpoint is kept).
pub fn train(cfg: &TrainConfig, opts: &TrainOptions) -> Result<TrainSummary> {
    train_kickstarted(cfg, opts, None)
}

/// [`train`], with the expert planner of the config's `[kickstart]` section (built by the
/// caller from `kickstart.expert`, e.g. with `adr-eval`'s registry as `adr-train` does).
///
/// # Errors
/// As [`train`]; also a `[kickstart]` section without an expert, or an expert that cannot act
/// on the env.
pub fn train_kickstarted(
    cfg: &TrainConfig,
    opts: &TrainOptions,
    expert: Option<&dyn PlannerFactory>,
) -> Result<TrainSummary> {
    let derived = cfg.validate()?;
    let mut labeller = match (&cfg.kickstart, expert) {
        (None, _) => None,
        (Some(_), None) => {
            return Err(Error::config(
                "kickstart.expert",
                "a kickstarted run needs its expert planner built (adr-train builds it)",
            ));
        }
        (Some(_), Some(x)) => {
            x.check(&cfg.env)?;
            Some(Labeller::new(x, cfg.ppo.n_envs))
        }
    };
    let device = crate::ppo::device(cfg.backend)?;
    let ad = device.clone().autodiff();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let mut model = ActorCritic::new(&cfg.policy, cfg.env.n_debris, &mut rng, &ad)?;
    // `grad_shards = "auto"` becomes a count now, and the run's config.toml records the count
    let (resolved, shards) = with_shards_resolved(cfg, &model, opts.progress);
    let cfg = &resolved;
    let p = &cfg.ppo;
    let run_dir: PathBuf = cfg.run_dir.clone();
    let mut optim = adam::optimizer(p.adam_eps, cfg.backend);
    let mut venv = VecEnv::with_layout(
        &cfg.env,
        p.n_envs,
        cfg.seed.wrapping_add(1),
        cfg.policy.observation,
    )?;
    let mut state = TrainerState::fresh(&rng, &venv);
    let columns = IterationLog::columns(labeller.is_some());
    // held until this call returns: a second trainer on the directory is refused
    let _lock = if opts.dry {
        None
    } else {
        Some(run_dir::RunLock::acquire(&run_dir)?)
    };
    if opts.resume {
        let run_cfg = read_run_config(&run_dir)?;
        run_dir::check_resume(&run_cfg, cfg)?;
        (model, optim, state) =
            checkpoint::load_resumable(&run_dir.join("latest"), &cfg.policy, &cfg.env, &ad, optim)?;
        rng = state.rng.restore()?;
        venv.restore(&state.venv)?;
        run_dir::repair_for_resume(&run_dir, state.global_step, &columns)?;
        if run_cfg.total_steps != cfg.total_steps {
            write_run_config(cfg)?;
        }
    } else if let Some(init) = &cfg.init {
        // warm start: the weights (and optionally the Adam state) of a compatible checkpoint
        (model, optim) = checkpoint::load_init(init, &cfg.policy, cfg.env.n_debris, &ad, optim)?;
    }
    if !opts.resume && !opts.dry {
        run_dir::check_fresh(&run_dir, opts.overwrite)?;
        write_run_config(cfg)?;
    }
    let ids = param_ids(&model);
    let mut metrics = if opts.dry {
        None
    } else {
        Some(MetricsWriter::open(&run_dir, &columns)?)
    };
    let bar = opts
        .progress
        .then(|| progress_bar(cfg.total_steps, state.global_step));
    let n = derived.rollout_size;
    let mut buf = RolloutBuffer::new(
        p.n_envs,
        p.n_steps,
        cfg.policy.observation.obs_size(cfg.env.n_debris),
        cfg.env.n_debris + 1,
    );
    if opts.resume {
        buf.sync_starts(&venv);
    }
    let t_call = Instant::now();
    let (mut t_roll, mut t_upd) = (0.0f64, 0.0f64);
    let mut grad_steps = 0u64;
    let mut last = IterationLog::default();
    let mut iters_this_call = 0u64;
    while state.global_step < cfg.total_steps
        && opts.max_iterations.is_none_or(|m| iters_this_call < m)
    {
        let t_iter = Instant::now();
        // 1. learning rate
        let progress_remaining = 1.0 - state.global_step as f64 / cfg.total_steps as f64;
        let lr = p.lr_schedule.at(p.learning_rate, progress_remaining);
        // 2. collect a rollout with the non-autodiff copy (its states labelled by the
        // kickstarting expert, whose loss weighs `coef` this iteration)
        let t0 = Instant::now();
        let gl = (p.gamma as f32, p.gae_lambda as f32);
        let kick_coef = cfg
            .kickstart
            .as_ref()
            .map(|k| k.coef_at(progress_remaining));
        buf.label_coef = kick_coef.unwrap_or(0.0) as f32;
        buf.collect(
            &mut venv,
            &model.valid(),
            &mut rng,
            gl,
            &device,
            &mut state.episodes,
            labeller.as_mut().map(|l| (l, state.global_step)),
        );
        state.global_step += n as u64;
        t_roll += t0.elapsed().as_secs_f64();
        // 3. update: epochs over shuffled minibatches
        let t1 = Instant::now();
        let upd;
        (model, upd) = ppo_update(
            model,
            &mut optim,
            &buf,
            &mut rng,
            (p, shards, lr),
            &ids,
            &ad,
            state.global_step,
        )?;
        grad_steps += upd.gradient_steps;
        t_upd += t1.elapsed().as_secs_f64();
        state.iteration += 1;
        iters_this_call += 1;
        // 4. log
        last = IterationLog::new(state.global_step, &state.episodes, &upd, &buf, lr, t_iter);
        last.kickstart = kick_coef.map(|coef| KickstartLog {
            coef,
            loss: upd.mean.kickstart_loss,
            agreement: buf.agreement,
        });
        let done = state.global_step >= cfg.total_steps;
        // 5. evaluate on the held-out fields; a new best is written to best/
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
        let fields = last.fields();
        if let Some(m) = metrics.as_mut() {
            m.write(&fields)?;
        }
        if let Some(b) = &bar {
            b.set_position(state.global_step);
            b.set_message(progress_message(&fields, &IterationLog::PROGRESS));
        }
        // 6. checkpoint
        let stop = opts.stop.as_ref().is_some_and(|s| s.load(Ordering::SeqCst));
        let ck_due = state.global_step - state.last_checkpoint_step >= cfg.checkpoint_every;
        let last_of_call = opts.max_iterations.is_some_and(|m| iters_this_call >= m);
        if !opts.dry && (ck_due || done || stop || last_of_call) {
            state.last_checkpoint_step = state.global_step;
            state.rng = RngState::capture(&rng);
            state.venv = venv.snapshot();
            let meta = meta_of(cfg, state.global_step, state.best_eval);
            checkpoint::save_resumable(&run_dir.join("latest"), &model, &meta, &optim, &state)?;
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

/// The progress bar of a run of `total` steps, at `position`.
pub(crate) fn progress_bar(total: u64, position: u64) -> indicatif::ProgressBar {
    let b = indicatif::ProgressBar::new(total);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} steps {per_sec} [{elapsed_precise} < {eta_precise}] {msg}",
        )
        .expect("template"),
    );
    b.set_position(position);
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ppo::config::{PolicyConfig, PolicyKind};
    use rand::SeedableRng;

    /// On 2 threads the MLP (its two networks already on two tasks) keeps one row block up to
    /// 512 rows and splits at 2048; the object-wise network splits from SB3's 64 rows; a fixed
    /// count is kept as it is.
    #[test]
    fn auto_shards_follow_the_network_and_the_minibatch() {
        let d = crate::ppo::default_device();
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mlp = ActorCritic::new(&PolicyConfig::default(), 50, &mut rng, &d).unwrap();
        let ow = PolicyConfig {
            kind: PolicyKind::Objectwise,
            ..Default::default()
        };
        let ow = ActorCritic::new(&ow, 50, &mut rng, &d).unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        pool.install(|| {
            let auto = |b, m: &ActorCritic| shard_count(GradShards::Auto, b, m);
            assert_eq!(
                [64, 256, 512, 2048].map(|b| auto(b, &mlp)),
                [1, 1, 1, 2],
                "MLP"
            );
            assert_eq!([64, 2048].map(|b| auto(b, &ow)), [2, 2], "object-wise");
            assert_eq!(shard_count(GradShards::Fixed(3), 64, &mlp), 3);
        });
    }
}
