//! `adr-train`: train a MaskablePPO policy on the ADR environment.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};
use clap::Parser;

use adr::ppo::train::{self, TrainOptions};
use adr::ppo::{GradShards, PolicyKind, TrainConfig};

#[derive(Parser, Debug)]
#[command(
    name = "adr-train",
    version,
    about = "Train a masked PPO mission planner"
)]
struct Cli {
    /// TOML config (a bare name is also looked up in configs/).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Domain randomisation of Δv (1–3.5 km/s) and duration (1–7 d) at every reset. Alone, it
    /// trains `configs/randomized.toml`; with `--config`, that config with randomisation on.
    #[arg(long)]
    randomize: bool,
    /// Continue the run in this directory from its `latest` checkpoint. Only --total-steps and
    /// --quiet may be given with it: anything else would change what the checkpoint holds.
    #[arg(long, conflicts_with_all = ["config", "randomize", "run_dir", "overwrite", "init"])]
    resume: Option<PathBuf>,
    /// Delete what the run directory holds before a fresh run (else a non-empty one is refused).
    #[arg(long)]
    overwrite: bool,
    /// Warm start PPO or a distillation from this checkpoint's weights (a distilled one
    /// included); recorded as the config's `[init]` section.
    #[arg(long, value_name = "CHECKPOINT")]
    init: Option<PathBuf>,
    /// With --init: `fresh` (default) or `carried` optimizer state.
    #[arg(long, value_name = "fresh|carried", requires = "init")]
    init_optimizer: Option<String>,
    /// Override total_steps.
    #[arg(long)]
    total_steps: Option<u64>,
    /// Override seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Override ppo.n_envs.
    #[arg(long)]
    n_envs: Option<usize>,
    /// Override run_dir.
    #[arg(long)]
    run_dir: Option<PathBuf>,
    /// Override ppo.learning_rate.
    #[arg(long)]
    lr: Option<f64>,
    /// Override policy.kind (mlp or objectwise).
    #[arg(long)]
    policy: Option<String>,
    /// Print training throughput at SB3's defaults (batch 64) and at batch 2048, then exit.
    #[arg(long)]
    bench: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Print the resolved config (file, flags and defaults) as TOML, validate it, and exit.
    #[arg(long)]
    print_config: bool,
    /// Check checkpoints of the older format (their weights load and are finite) and re-write
    /// their meta.json with the weights' hash and architecture, then exit.
    #[arg(long, value_name = "DIR", num_args = 1.., exclusive = true)]
    upgrade_checkpoint: Vec<PathBuf>,
}

/// A config path as given, else a bare name looked up in `configs/` by
/// [`adr::shipped_places`] (`./configs`, then the source tree this binary was built from).
fn find_config(p: &Path) -> PathBuf {
    adr::shipped_places("configs", p)
        .and_then(|places| places.into_iter().find(|c| c.exists()))
        .unwrap_or_else(|| p.to_path_buf())
}

/// The one planner of `text` (registry syntax); errors name `field`.
fn expert_spec(text: &str, field: &str) -> Result<adr::agents::PlannerSpec> {
    let mut specs = adr::agents::parse_planner_texts(&[text]).context(field.to_string())?;
    if specs.len() != 1 {
        bail!("{field}: one planner expected, got {}", specs.len());
    }
    Ok(specs.remove(0))
}

/// The planner of `spec`, built by the registry; errors name `field`.
fn build_expert(
    spec: &adr::agents::PlannerSpec,
    field: &str,
) -> Result<Box<dyn adr::planner::PlannerFactory>> {
    let mut registry = adr::agents::Registry::new(
        adr::mcts::MctsConfig::default(),
        adr::ppo::agent::checkpoint_net,
    );
    registry.build(spec).context(field.to_string())
}

/// The checkpoint directory the `policy=` of `spec` names, with the SHA-256 of its weights as
/// its `meta.json` records it (`None`: no checkpoint, or one without a hash); errors name
/// `field`.
fn expert_weights_sha256(
    spec: &adr::agents::PlannerSpec,
    field: &str,
) -> Result<Option<(PathBuf, String)>> {
    let Some((_, path)) = spec.params.iter().find(|(k, _)| k == "policy") else {
        return Ok(None);
    };
    let dir = adr::ppo::checkpoint::resolve(Path::new(path)).context(field.to_string())?;
    let meta = adr::ppo::checkpoint::read_meta(&dir).context(field.to_string())?;
    Ok((!meta.model_sha256.is_empty()).then_some((dir, meta.model_sha256)))
}

/// `iters` whole training iterations (rollout + update) of `cfg`, writing no files.
fn dry_run(cfg: &TrainConfig, iters: u64) -> Result<train::TrainSummary> {
    let opts = TrainOptions {
        max_iterations: Some(iters),
        dry: true,
        ..Default::default()
    };
    Ok(train::train(cfg, &opts)?)
}

fn bench() -> Result<()> {
    // Whole training iterations (rollout + update), no files written. SB3's defaults are
    // n_steps 2048 with one env; we collect the same 2048 steps as 16 envs × 128 steps. Each
    // minibatch size runs with the default `grad_shards = "auto"` and with every fixed count up
    // to the thread count, interleaved, so the chosen setting can be compared with the best.
    let threads = rayon::current_num_threads();
    let mut shard_settings = vec![GradShards::Auto];
    shard_settings.extend((1..=threads.max(2)).map(GradShards::Fixed));
    for kind in [PolicyKind::Mlp, PolicyKind::Objectwise] {
        for batch in [64usize, 256, 512, 2048] {
            for &shards in &shard_settings {
                let mut cfg = TrainConfig::default();
                cfg.policy.kind = kind;
                cfg.ppo.n_envs = 16;
                cfg.ppo.n_steps = 128;
                cfg.ppo.batch_size = batch;
                cfg.ppo.grad_shards = shards;
                let iters = 2;
                let s = dry_run(&cfg, iters)?;
                let macs = s.model.macs();
                let chosen = train::shard_count(shards, batch, &s.model);
                // 2·MACs per row forward, ×3 for forward + backward, every row of every epoch
                let steps = cfg.ppo.n_steps * cfg.ppo.n_envs;
                let rows = (steps * cfg.ppo.n_epochs) as f64 * iters as f64;
                let flop = 2.0 * macs as f64 * 3.0 * rows;
                adr::outln!(
                    "{kind:?} ({:.2} MMAC/row) batch {batch:4} grad_shards {:>4} (= {chosen}): {:6.0} steps/s ({iters} iterations × {steps} steps, {} epochs); rollout {:.2} s, update {:.2} s = {:.1} GFLOP/s",
                    macs as f64 / 1e6,
                    shards.to_string(),
                    s.global_step as f64 / s.seconds,
                    cfg.ppo.n_epochs,
                    s.rollout_seconds,
                    s.update_seconds,
                    flop / s.update_seconds / 1e9
                );
            }
        }
    }
    // The shipped nominal config as it trains (its own batch, epochs and shards), no files.
    let path = find_config(Path::new("nominal.toml"));
    if let Ok(text) = std::fs::read_to_string(&path) {
        let cfg = TrainConfig::from_toml(&text, &path)?;
        let iters = 3;
        let s = dry_run(&cfg, iters)?;
        let sps = s.global_step as f64 / s.seconds;
        adr::outln!(
            "{}: {sps:6.0} steps/s ({iters} iterations, batch {}, {} epochs, {} grad shards); 1 M steps ≈ {:.1} min",
            path.display(),
            cfg.ppo.batch_size,
            cfg.ppo.n_epochs,
            cfg.ppo.grad_shards,
            1e6 / sps / 60.0
        );
    }
    Ok(())
}

fn run(cli: Cli) -> Result<()> {
    if cli.bench {
        return bench();
    }
    if !cli.upgrade_checkpoint.is_empty() {
        let device = adr::ppo::default_device();
        for dir in &cli.upgrade_checkpoint {
            let dir = adr::ppo::checkpoint::resolve(dir)?;
            let m = adr::ppo::checkpoint::upgrade(&dir, &device)?;
            adr::outln!(
                "{}: {} (sha256 {})",
                dir.display(),
                adr::ppo::checkpoint::FORMAT,
                m.model_sha256
            );
        }
        return Ok(());
    }
    let (mut cfg, resume) = if let Some(dir) = &cli.resume {
        (
            train::read_run_config(dir).with_context(|| format!("resuming {}", dir.display()))?,
            true,
        )
    } else if let Some(c) = &cli.config {
        let path = find_config(c);
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading config {}", path.display()))?;
        (TrainConfig::from_toml(&text, &path)?, false)
    } else if cli.randomize {
        // the shipped randomized config, so its settings are written once
        let path = find_config(Path::new("randomized.toml"));
        let text = std::fs::read_to_string(&path).with_context(|| {
            let [here, built] = adr::shipped_locations(Path::new("configs/randomized.toml"));
            format!(
                "--randomize without --config trains configs/randomized.toml, found neither \
                 in {} nor in {} (give --config)",
                here.display(),
                built.display()
            )
        })?;
        (TrainConfig::from_toml(&text, &path)?, false)
    } else {
        (TrainConfig::default(), false)
    };
    if cli.randomize {
        cfg.env.randomize = true;
    }
    if let Some(v) = cli.total_steps {
        cfg.total_steps = v;
    }
    // on --resume, any of these that changes a setting is refused by the trainer, naming it
    if let Some(v) = cli.seed {
        cfg.seed = v;
    }
    if let Some(v) = cli.n_envs {
        cfg.ppo.n_envs = v;
    }
    if let Some(v) = cli.run_dir {
        cfg.run_dir = v;
    }
    if let Some(dir) = &cli.resume {
        cfg.run_dir = dir.clone();
    }
    if let Some(ck) = &cli.init {
        let optimizer = match cli.init_optimizer.as_deref() {
            None | Some("fresh") => adr::ppo::InitOptimizer::Fresh,
            Some("carried") => adr::ppo::InitOptimizer::Carried,
            Some(o) => bail!("--init-optimizer {o}: expected fresh or carried"),
        };
        cfg.init = Some(adr::ppo::InitConfig {
            checkpoint: ck.clone(),
            optimizer,
        });
    }
    if let Some(v) = cli.lr {
        cfg.ppo.learning_rate = v;
    }
    if let Some(p) = &cli.policy {
        cfg.policy.kind = match p.as_str() {
            "mlp" => PolicyKind::Mlp,
            "objectwise" => PolicyKind::Objectwise,
            other => bail!("--policy {other}: expected mlp or objectwise"),
        };
    }
    cfg.validate().context("invalid config")?;
    if cli.print_config {
        print!(
            "{}",
            toml::to_string_pretty(&cfg).context("printing the config")?
        );
        return Ok(());
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let s = stop.clone();
        ctrlc::set_handler(move || {
            if s.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
            eprintln!("\nadr-train: stopping after this iteration and writing a checkpoint (Ctrl-C again to abort)");
        })
        .context("installing the Ctrl-C / SIGTERM handler")?;
    }
    if let Some(dc) = &cfg.distill {
        if resume {
            bail!(
                "{}: a distillation cannot be resumed; start it again with --config ... --overwrite",
                cfg.run_dir.display()
            );
        }
        let expert = build_expert(
            &expert_spec(&dc.expert, "distill.expert")?,
            "distill.expert",
        )?;
        eprintln!(
            "adr-train: distilling {} into {}",
            expert.label(),
            cfg.run_dir.display()
        );
        let s = adr::ppo::distill::distill(&cfg, &*expert, cli.overwrite, !cli.quiet, Some(&stop))?;
        let last = s.rounds.last();
        adr::outln!(
            "distilled {} rounds ({} labelled states); last agreement {:.3}; best eval/visits_mean {:.2}",
            s.rounds.len(),
            last.map_or(0, |l| l.step),
            last.map_or(f64::NAN, |l| l.agreement),
            s.best_eval
        );
        return Ok(());
    }
    eprintln!("adr-train: run directory {}", cfg.run_dir.display());
    let mut expert = None;
    if let Some(k) = cfg.kickstart.as_mut() {
        let spec = expert_spec(&k.expert, "kickstart.expert")?;
        // the expert's weights: recorded when the run starts, the same ones on resume
        match (
            &k.expert_sha256,
            expert_weights_sha256(&spec, "kickstart.expert")?,
        ) {
            (Some(want), Some((dir, got))) if *want != got => bail!(
                "kickstart.expert_sha256: the expert's checkpoint {} holds weights {got}, this \
                 run {} with {want}: restore that checkpoint, or start a new run",
                dir.display(),
                if resume { "was started" } else { "is pinned" }
            ),
            (None, Some((_, got))) if !resume => k.expert_sha256 = Some(got),
            _ => {}
        }
        let x = build_expert(&spec, "kickstart.expert")?;
        eprintln!(
            "adr-train: kickstarting PPO with {} (weight {}, {})",
            x.label(),
            k.coef,
            match k.coef_schedule {
                adr::ppo::LrSchedule::Constant => "constant",
                adr::ppo::LrSchedule::Linear => "decayed linearly to 0",
            }
        );
        expert = Some(x);
    }
    let opts = TrainOptions {
        resume,
        overwrite: cli.overwrite,
        progress: !cli.quiet,
        stop: Some(stop),
        ..Default::default()
    };
    let s = train::train_kickstarted(&cfg, &opts, expert.as_deref())?;
    adr::outln!(
        "trained {} steps in {:.1} s ({:.0} steps/s this call); last rollout/visits_mean {:.2}; best eval/visits_mean {}",
        s.global_step,
        s.seconds,
        if s.seconds > 0.0 {
            (s.global_step as f64).min(cfg.total_steps as f64) / s.seconds
        } else {
            0.0
        },
        s.last.visits_mean,
        s.best_eval.map_or("-".into(), |v| format!("{v:.2}"))
    );
    Ok(())
}

fn main() {
    if let Err(e) = run(Cli::parse()) {
        eprintln!("adr-train: error: {e:#}");
        std::process::exit(2);
    }
}
