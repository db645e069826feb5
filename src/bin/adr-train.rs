//! `adr-train`: train a MaskablePPO policy on the ADR environment.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::{Context, Result, bail};
use clap::Parser;

use adr::ppo::train::{self, TrainOptions};
use adr::ppo::{PolicyKind, TrainConfig};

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
    /// Domain randomisation of Δv (1–3.5 km/s) and duration (1–7 d) at every reset.
    #[arg(long)]
    randomize: bool,
    /// Continue the run in this directory from its `latest` checkpoint.
    #[arg(long, conflicts_with_all = ["config", "randomize"])]
    resume: Option<PathBuf>,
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
}

fn find_config(p: &Path) -> PathBuf {
    if p.exists() || p.components().count() > 1 {
        return p.to_path_buf();
    }
    let c = Path::new("configs").join(p);
    if c.exists() { c } else { p.to_path_buf() }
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
    // n_steps 2048 with one env; we collect the same 2048 steps as 16 envs × 128 steps.
    for kind in [PolicyKind::Mlp, PolicyKind::Objectwise] {
        for batch in [64usize, 2048] {
            let mut cfg = TrainConfig::default();
            cfg.policy.kind = kind;
            cfg.ppo.n_envs = 16;
            cfg.ppo.n_steps = 128;
            cfg.ppo.batch_size = batch;
            let iters = 2;
            let s = dry_run(&cfg, iters)?;
            // 2·MACs per row forward, ×3 for forward + backward, every row of every epoch
            let steps = cfg.ppo.n_steps * cfg.ppo.n_envs;
            let rows = (steps * cfg.ppo.n_epochs) as f64 * iters as f64;
            let flop = 2.0 * s.model.macs() as f64 * 3.0 * rows;
            println!(
                "{kind:?} batch {batch:4}: {:6.0} steps/s ({iters} iterations × {steps} steps, {} epochs); rollout {:.2} s, update {:.2} s = {:.1} GFLOP/s",
                s.global_step as f64 / s.seconds,
                cfg.ppo.n_epochs,
                s.rollout_seconds,
                s.update_seconds,
                flop / s.update_seconds / 1e9
            );
        }
    }
    // The shipped nominal config as it trains (its own batch, epochs and shards), no files.
    let path = find_config(Path::new("nominal.toml"));
    if let Ok(text) = std::fs::read_to_string(&path) {
        let cfg = TrainConfig::from_toml(&text, &path)?;
        let iters = 3;
        let s = dry_run(&cfg, iters)?;
        let sps = s.global_step as f64 / s.seconds;
        println!(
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
    } else {
        let mut c = TrainConfig::default();
        if cli.randomize {
            c.run_dir = "runs/randomized".into();
            c.eval_scenarios = adr::env::Scenario::ALL.to_vec();
        }
        (c, false)
    };
    if cli.randomize {
        cfg.env.randomize = true;
    }
    if let Some(v) = cli.total_steps {
        cfg.total_steps = v;
    }
    if let Some(v) = cli.seed {
        if resume {
            bail!("--seed cannot change a resumed run");
        }
        cfg.seed = v;
    }
    if let Some(v) = cli.n_envs {
        if resume {
            bail!("--n-envs cannot change a resumed run");
        }
        cfg.ppo.n_envs = v;
    }
    if let Some(v) = cli.run_dir {
        cfg.run_dir = v;
    }
    if let Some(dir) = &cli.resume {
        cfg.run_dir = dir.clone();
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
    let stop = Arc::new(AtomicBool::new(false));
    {
        let s = stop.clone();
        ctrlc::set_handler(move || {
            if s.swap(true, Ordering::SeqCst) {
                std::process::exit(130);
            }
            eprintln!("\nadr-train: stopping after this iteration and writing a checkpoint (Ctrl-C again to abort)");
        })
        .context("installing the Ctrl-C handler")?;
    }
    eprintln!("adr-train: run directory {}", cfg.run_dir.display());
    let opts = TrainOptions {
        resume,
        progress: !cli.quiet,
        stop: Some(stop),
        ..Default::default()
    };
    let s = train::train(&cfg, &opts)?;
    println!(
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
