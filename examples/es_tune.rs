//! Evolution strategies on an object-wise policy's weights (trial; `adr::ppo::es`).
//!
//! ```text
//! cargo run --release --example es_tune -- --init checkpoints/objectwise-randomized
//! ```

use std::path::PathBuf;
use std::time::Instant;

use adr::env::{AdrEnv, EnvConfig, Scenario};
use adr::planner::run_episode;
use adr::ppo::agent::PpoPlanner;
use adr::ppo::checkpoint;
use adr::ppo::es::{centred_ranks, policy_vector, with_policy_vector};
use adr::ppo::model::ActorCritic;
use clap::Parser;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

#[derive(Parser)]
struct Args {
    #[arg(long, default_value = "checkpoints/objectwise-randomized")]
    init: PathBuf,
    #[arg(long, default_value_t = 200)]
    generations: usize,
    /// Antithetic pairs per generation.
    #[arg(long, default_value_t = 24)]
    pairs: usize,
    #[arg(long, default_value_t = 0.02)]
    sigma: f64,
    #[arg(long, default_value_t = 0.003)]
    lr: f64,
    /// Training fields per scenario and generation (seeds `train_seed + g * fields + k`).
    #[arg(long, default_value_t = 16)]
    fields: u64,
    #[arg(long, default_value_t = 300_000)]
    train_seed: u64,
    #[arg(long, default_value_t = 5000)]
    heldout_seed: u64,
    #[arg(long, default_value_t = 40)]
    heldout: u64,
    #[arg(long, default_value_t = 10)]
    eval_every: usize,
    #[arg(long, default_value = "runs/es")]
    out: PathBuf,
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// Mean visits per scenario of the argmax policy of `model` on fields `seed0 .. seed0 + n`.
fn visits(model: &ActorCritic, seed0: u64, n: u64) -> [f64; 3] {
    let mut out = [0.0; 3];
    let mut planner = PpoPlanner::new(model);
    for (s, sc) in Scenario::ALL.iter().enumerate() {
        let mut total = 0usize;
        for k in 0..n {
            let mut env = AdrEnv::new(EnvConfig::for_scenario(*sc), seed0 + k).expect("env");
            total += run_episode(&mut env, &mut planner, None).visits;
        }
        out[s] = total as f64 / n as f64;
    }
    out
}

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn main() -> adr::Result<()> {
    let args = Args::parse();
    let dir = checkpoint::resolve(&args.init)?;
    let device = adr::ppo::default_device();
    let (model, meta) = checkpoint::load_model(&dir, &device)?;
    let mut theta: Vec<f64> = policy_vector(&model)?.iter().map(|&x| x as f64).collect();
    let n = theta.len();
    eprintln!("{n} policy weights");
    let (mut m1, mut m2) = (vec![0.0f64; n], vec![0.0f64; n]);
    let (b1, b2, eps_adam) = (0.9f64, 0.999f64, 1e-8f64);
    let as_model = |t: &[f64]| {
        let t32: Vec<f32> = t.iter().map(|&x| x as f32).collect();
        with_policy_vector(&model, &t32).expect("same layout")
    };
    let h0 = visits(&model, args.heldout_seed, args.heldout);
    let mut best = (h0.iter().sum::<f64>() / 3.0, 0usize);
    println!(
        "gen 0 held-out {:.2} / {:.2} / {:.2} mean {:.3}",
        h0[0], h0[1], h0[2], best.0
    );
    for g in 1..=args.generations {
        let t0 = Instant::now();
        let seed0 = args.train_seed + g as u64 * args.fields;
        let noise: Vec<Vec<f64>> = (0..args.pairs)
            .map(|i| {
                let mut rng = ChaCha8Rng::seed_from_u64(args.seed ^ ((g as u64) << 20) ^ i as u64);
                (0..n).map(|_| normal(&mut rng)).collect()
            })
            .collect();
        let fit: Vec<f64> = (0..2 * args.pairs)
            .into_par_iter()
            .map(|j| {
                let e = &noise[j / 2];
                let sign = if j % 2 == 0 { 1.0 } else { -1.0 };
                let t: Vec<f64> = theta
                    .iter()
                    .zip(e)
                    .map(|(&x, &z)| x + sign * args.sigma * z)
                    .collect();
                let v = visits(&as_model(&t), seed0, args.fields);
                v.iter().sum::<f64>() / 3.0
            })
            .collect();
        let u = centred_ranks(&fit);
        let mut grad = vec![0.0f64; n];
        for i in 0..args.pairs {
            let w = u[2 * i] - u[2 * i + 1];
            for (gv, &z) in grad.iter_mut().zip(&noise[i]) {
                *gv += w * z;
            }
        }
        let scale = 1.0 / (2.0 * args.pairs as f64 * args.sigma);
        for k in 0..n {
            let gk = grad[k] * scale;
            m1[k] = b1 * m1[k] + (1.0 - b1) * gk;
            m2[k] = b2 * m2[k] + (1.0 - b2) * gk * gk;
            let mh = m1[k] / (1.0 - b1.powi(g as i32));
            let vh = m2[k] / (1.0 - b2.powi(g as i32));
            theta[k] += args.lr * mh / (vh.sqrt() + eps_adam);
        }
        let mean_fit = fit.iter().sum::<f64>() / fit.len() as f64;
        eprintln!(
            "gen {g} fitness mean {mean_fit:.3} max {:.3} ({:.1} s)",
            fit.iter().cloned().fold(f64::MIN, f64::max),
            t0.elapsed().as_secs_f64()
        );
        if g % args.eval_every == 0 {
            let m = as_model(&theta);
            let h = visits(&m, args.heldout_seed, args.heldout);
            let mean = h.iter().sum::<f64>() / 3.0;
            println!(
                "gen {g} held-out {:.2} / {:.2} / {:.2} mean {mean:.3}",
                h[0], h[1], h[2]
            );
            if mean > best.0 {
                best = (mean, g);
                let dir = args.out.join("best");
                std::fs::create_dir_all(&dir).map_err(|e| adr::Error::Other(e.to_string()))?;
                checkpoint::save_model(&dir, &m, &meta)?;
            }
        }
    }
    println!("best held-out mean {:.3} at generation {}", best.0, best.1);
    Ok(())
}
