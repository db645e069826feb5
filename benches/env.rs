//! Environment and planner benchmarks (criterion): one step including mask and
//! observation, reset, vectorized stepping with random valid actions, and
//! seconds per case of the heuristic planners, MCTS and the search planners (single thread),
//! and the shipped networks' forward pass on the host against burn's.

use std::hint::black_box;
use std::time::Duration;

use adr::baselines::{Greedy, Rollout, Score};
use adr::env::{AdrEnv, DebrisField, EnvConfig, VecEnv};
use adr::mcts::{Mcts, MctsConfig};
use adr::planner::{Planner, run_episode, valid_actions};
use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main};
use rand::{Rng, SeedableRng};

fn env_step(c: &mut Criterion) {
    let cfg = EnvConfig::default();
    let mut g = c.benchmark_group("env");
    // an env that reads every observation (as the vectorized env runs it), stepping onto an
    // object whose transfer row a clone has already built (as in search)
    let mut base = AdrEnv::new(cfg.clone(), 1).unwrap();
    base.set_eager_transfers(true);
    let a0 = valid_actions(base.action_masks()).next().unwrap();
    let mut obs = vec![0f32; base.obs_size()];
    // one step from a fresh copy of `setup()`'s state, then the observation
    let mut step_obs =
        |g: &mut BenchmarkGroup<'_, WallTime>, name: &str, setup: &dyn Fn() -> AdrEnv| {
            g.bench_function(name, |b| {
                b.iter_batched(
                    setup,
                    |mut e| {
                        let s = e.step(a0);
                        e.write_observation(&mut obs);
                        black_box((s, e.action_masks()[0]));
                    },
                    criterion::BatchSize::SmallInput,
                )
            });
        };
    // a clone (sharing the field tables) builds the row of a0's object
    let mut warm = base.clone();
    warm.set_eager_transfers(false);
    warm.step(a0);
    let _ = warm.transfers();
    step_obs(&mut g, "step+mask+obs (row cached)", &|| base.clone());
    // onto an object no clone has visited: the fused sweep (what training does), and a search
    // env (lazy: mask by early exit) building the row, then reading the whole table
    let field = DebrisField::from_seed(9, &cfg);
    let fresh = |eager: bool| {
        let mut e = AdrEnv::new(cfg.clone(), 0).unwrap();
        e.set_eager_transfers(eager);
        e.reset_with(&field, cfg.mission());
        e
    };
    step_obs(&mut g, "step+mask+obs (row cold: sweep)", &|| fresh(true));
    step_obs(&mut g, "step+mask+obs (search env, row cold)", &|| {
        fresh(false)
    });
    let mut e = AdrEnv::new(cfg.clone(), 2).unwrap();
    g.bench_function("reset (new field)", |b| b.iter(|| e.reset()));
    g.finish();

    let mut g = c.benchmark_group("vec_env");
    let n = 16;
    let mut v = VecEnv::new(&cfg, n, 3).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
    let na = v.n_actions();
    g.throughput(Throughput::Elements(n as u64));
    g.bench_function("16 envs, random valid actions", |b| {
        b.iter(|| {
            let acts: Vec<usize> = (0..n)
                .map(|i| {
                    let m = &v.masks[i * na..(i + 1) * na];
                    let k = m.iter().filter(|&&x| x).count();
                    valid_actions(m).nth(rng.random_range(0..k)).unwrap()
                })
                .collect();
            v.step(&acts);
        })
    });
    g.finish();
}

fn planners(c: &mut Criterion) {
    let cfg = EnvConfig::default();
    let field = DebrisField::from_seed(1000, &cfg);
    let mut g = c.benchmark_group("planner per nominal case");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    let mut case = |name: &str, make: &dyn Fn() -> Box<dyn Planner>| {
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut e = AdrEnv::new(cfg.clone(), 0).unwrap();
                e.reset_with(&field, cfg.mission());
                let mut p = make();
                p.begin_episode(1000);
                black_box(run_episode(&mut e, p.as_mut(), None))
            })
        });
    };
    case("greedy-ratio", &|| Box::new(Greedy(Score::Ratio)));
    case("rollout", &|| Box::new(Rollout::default()));
    case("mcts (200 sims, depth 15)", &|| {
        Box::new(Mcts::new(MctsConfig::default()))
    });
    // the search planners through the registry, as adr-eval builds them
    let ck = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/checkpoints/objectwise-randomized"
    );
    let mut reg =
        adr::agents::Registry::new(MctsConfig::default(), adr::ppo::agent::checkpoint_net);
    for spec in [
        "beam:width=16,top_k=8".to_string(),
        // mostly the local search's plan replays (the row kernel)
        "beam:width=4,top_k=8,polish=50000,near=5".to_string(),
        format!("policy-rollout:policy={ck},top_k=8"),
        format!("puct:policy={ck},sims=100"),
        format!("puct:policy={ck},sims=100,batch=8"),
    ] {
        let items: Vec<&str> = spec.split(',').collect();
        let specs = adr::agents::parse_planners(&items).expect("spec");
        let f = reg.build(&specs[0]).expect("planner");
        case(&f.label(), &|| f.build());
    }
    g.finish();
}

/// One MCTS decision (200 simulations) from the start of the nominal case.
fn mcts_decision(c: &mut Criterion) {
    let cfg = EnvConfig::default();
    let field = DebrisField::from_seed(1000, &cfg);
    let mut g = c.benchmark_group("mcts decision");
    g.sample_size(20).throughput(Throughput::Elements(200));
    let mut e = AdrEnv::new(cfg.clone(), 0).unwrap();
    e.reset_with(&field, cfg.mission());
    g.bench_function("200 simulations at reset", |b| {
        b.iter(|| {
            let mut m = Mcts::new(MctsConfig::default());
            m.begin_episode(1000);
            black_box(m.act(&e))
        })
    });
    g.finish();
}

/// One forward pass of the shipped networks on nominal observations, batch 1 (acting) and 16
/// (PUCT's leaf batch): the host inference that planners use against burn's forward.
fn network_forward(c: &mut Criterion) {
    let cfg = EnvConfig::default();
    let mut e = AdrEnv::new(cfg.clone(), 0).unwrap();
    let mut obs = Vec::new();
    for seed in 0..16u64 {
        e.reset_with(&DebrisField::from_seed(1000 + seed, &cfg), cfg.mission());
        obs.extend(e.observation());
    }
    let device = adr::ppo::default_device();
    let mut g = c.benchmark_group("network forward");
    for name in ["nominal", "objectwise-randomized", "objectwise-attention"] {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("checkpoints")
            .join(name);
        let (model, _) = adr::ppo::checkpoint::load_model(&dir, &device).expect("checkpoint");
        let mut host = adr::ppo::host::HostNet::new(&model);
        for batch in [1usize, 16] {
            let x = &obs[..batch * e.obs_size()];
            g.throughput(Throughput::Elements(batch as u64));
            g.bench_function(format!("{name}, batch {batch}, host"), |b| {
                let (mut l, mut v) = (Vec::new(), Vec::new());
                b.iter(|| {
                    host.forward(black_box(x), batch, &mut l, &mut v);
                    black_box(l[0])
                })
            });
            g.bench_function(format!("{name}, batch {batch}, burn"), |b| {
                b.iter(|| black_box(model.forward_host(black_box(x), batch, &device)))
            });
        }
    }
    g.finish();
}

criterion_group!(benches, env_step, planners, mcts_decision, network_forward);
criterion_main!(benches);
