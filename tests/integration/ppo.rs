//! MaskablePPO end to end: learning on a small task, checkpoints, exact resume.

use adr::baselines::RandomValid;
use adr::env::{AdrEnv, EnvConfig, Scenario};
use adr::planner::run_episode;
use adr::ppo::agent::PpoPlanner;
use adr::ppo::train::{TrainOptions, evaluate_policy, train};
use adr::ppo::{TrainConfig, checkpoint};
use burn::module::Module;

fn tiny(dir: &std::path::Path) -> TrainConfig {
    let mut c = TrainConfig {
        env: EnvConfig {
            n_debris: 10,
            scenario: Scenario::ReducedTime,
            ..Default::default()
        },
        total_steps: 2048,
        run_dir: dir.to_path_buf(),
        checkpoint_every: 1_000_000,
        eval_every: 0,
        eval_episodes: 8,
        eval_scenarios: vec![Scenario::ReducedTime],
        seed: 3,
        ..Default::default()
    };
    c.ppo.n_envs = 4;
    c.ppo.n_steps = 64;
    c.ppo.batch_size = 64;
    c.ppo.n_epochs = 4;
    c.ppo.learning_rate = 1e-3;
    c.ppo.ent_coef = 0.01;
    c.policy.hidden = vec![64, 64];
    c
}

fn params(m: &adr::ppo::ActorCritic) -> Vec<f32> {
    struct V(Vec<f32>);
    impl burn::module::ModuleVisitor for V {
        fn visit_float<const D: usize>(
            &mut self,
            p: &burn::module::Param<burn::tensor::Tensor<D>>,
        ) {
            self.0
                .extend(p.val().into_data().try_to_vec::<f32>().unwrap());
        }
    }
    let mut v = V(Vec::new());
    m.visit(&mut v);
    v.0
}

#[test]
fn short_training_beats_a_uniform_random_policy() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = tiny(dir.path());
    cfg.total_steps = 24_576;
    let s = train(&cfg, &TrainOptions::default()).unwrap();
    let device = adr::ppo::default_device();
    let trained = evaluate_policy(
        &s.model.valid(),
        &cfg,
        &[Scenario::ReducedTime],
        16,
        &device,
    );
    // uniform random valid actions on the same held-out fields
    let mut rnd = 0.0;
    for k in 0..16u64 {
        let ec = cfg.env.clone();
        let mut e = AdrEnv::new(ec.clone(), 0).unwrap();
        e.reset_with(
            &adr::env::DebrisField::from_seed(adr::ppo::config::EVAL_SEED_BASE + k, &ec),
            ec.mission(),
        );
        rnd += run_episode(&mut e, &mut RandomValid::new(k), None).visits as f64;
    }
    rnd /= 16.0;
    assert!(
        trained > rnd + 1.5,
        "trained {trained:.2} vs random {rnd:.2}"
    );
    // the run wrote its files
    for f in [
        "config.toml",
        "metrics.csv",
        "latest/model.bpk",
        "latest/optim.bpk",
        "latest/state.json",
        "best/model.bpk",
        "best/meta.json",
    ] {
        assert!(dir.path().join(f).exists(), "missing {f}");
    }
    let csv = std::fs::read_to_string(dir.path().join("metrics.csv")).unwrap();
    assert!(csv.lines().next().unwrap().contains("rollout/ep_rew_mean"));
    assert!(std::fs::read_dir(dir.path().join("tb")).unwrap().count() > 0);
}

#[test]
fn resume_equals_an_uninterrupted_run() {
    let a = tempfile::tempdir().unwrap();
    let b = tempfile::tempdir().unwrap();
    let full = train(&tiny(a.path()), &TrainOptions::default()).unwrap();
    let cb = tiny(b.path());
    let first = train(
        &cb,
        &TrainOptions {
            max_iterations: Some(3),
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(first.global_step, 768);
    let cfg = adr::ppo::train::read_run_config(b.path()).unwrap();
    let rest = train(
        &cfg,
        &TrainOptions {
            resume: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert_eq!(rest.global_step, full.global_step);
    assert_eq!(
        params(&rest.model),
        params(&full.model),
        "resumed weights differ"
    );
}

#[test]
fn checkpoints_round_trip_bitwise_and_bad_ones_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = tiny(dir.path());
    cfg.total_steps = 256;
    let s = train(&cfg, &TrainOptions::default()).unwrap();
    let device = adr::ppo::default_device();
    let (m, meta) = checkpoint::load_model(&dir.path().join("latest"), &device).unwrap();
    assert_eq!(meta.obs_size, 14 + 12 * 11);
    assert_eq!(params(&m), params(&s.model.valid()));
    let mut env = AdrEnv::new(cfg.env.clone(), 4).unwrap();
    let mut p1 = PpoPlanner::new(m, device.clone());
    let mut p2 = PpoPlanner::new(s.model.valid(), device.clone());
    assert_eq!(p1.logits(&env), p2.logits(&env));
    let out = run_episode(&mut env, &mut p1, None);
    assert!(!out.invalid_action);

    // missing
    let e = adr::ppo::agent::checkpoint_planner(&dir.path().join("nope"), None)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("no checkpoint"), "{e}");
    // corrupt weights
    let bad = dir.path().join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::copy(dir.path().join("latest/meta.json"), bad.join("meta.json")).unwrap();
    std::fs::write(bad.join("model.bpk"), b"not a burnpack").unwrap();
    let e = adr::ppo::agent::checkpoint_planner(&bad, None)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("weights"), "{e}");
    // corrupt metadata
    std::fs::write(bad.join("meta.json"), b"{").unwrap();
    let e = adr::ppo::agent::checkpoint_planner(&bad, None)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("corrupt metadata"), "{e}");
    // an MLP on a field of another size
    let f = adr::ppo::agent::checkpoint_planner(dir.path(), None).unwrap();
    let e = f
        .check(&EnvConfig {
            n_debris: 20,
            ..Default::default()
        })
        .unwrap_err()
        .to_string();
    assert!(e.contains("10 debris") && e.contains("20 debris"), "{e}");
    assert!(f.check(&cfg.env).is_ok());
}
