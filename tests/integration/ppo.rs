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
    m.flat_params()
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

/// Every way a checkpoint can lie is refused with the file and what differs: a flipped byte,
/// another run's weights of the same shape, an edited activation, NaN weights, the old format
/// (until upgraded, which re-checks it).
#[test]
fn checkpoint_integrity_is_verified_on_load() {
    use burn::module::{ModuleMapper, Param};
    use burn::tensor::Tensor;
    let root = tempfile::tempdir().unwrap();
    let run = |name: &str, seed: u64| {
        let mut cfg = tiny(&root.path().join(name));
        cfg.total_steps = 256;
        cfg.seed = seed;
        train(&cfg, &TrainOptions::default()).unwrap();
        root.path().join(name).join("latest")
    };
    let a = run("a", 1);
    let b = run("b", 2);
    let device = adr::ppo::default_device();
    let load_err = |dir: &std::path::Path| {
        checkpoint::load_model(dir, &device)
            .expect_err("refused")
            .to_string()
    };
    let copy = |name: &str| {
        let d = root.path().join(name);
        std::fs::create_dir_all(&d).unwrap();
        for f in ["meta.json", "model.bpk"] {
            std::fs::copy(a.join(f), d.join(f)).unwrap();
        }
        d
    };
    let meta_a = checkpoint::read_meta(&a).unwrap();
    assert_eq!(meta_a.model_sha256.len(), 64);
    let arch = meta_a.architecture.clone().unwrap();
    assert_eq!(
        arch.shapes.len(),
        12,
        "two 3-layer MLPs: weight and bias each"
    );
    assert_eq!(arch.shapes[0], vec![14 + 12 * 11, 64]);

    // one byte flipped in the middle of the weights
    let d = copy("flipped");
    let mut bytes = std::fs::read(d.join("model.bpk")).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    std::fs::write(d.join("model.bpk"), bytes).unwrap();
    let e = load_err(&d);
    assert!(e.contains("model.bpk") && e.contains("SHA-256"), "{e}");

    // another run's weights, same shapes
    let d = copy("swapped");
    std::fs::copy(b.join("model.bpk"), d.join("model.bpk")).unwrap();
    let e = load_err(&d);
    assert!(e.contains("another checkpoint"), "{e}");

    // meta.json's activation edited
    let d = copy("edited");
    let text = std::fs::read_to_string(d.join("meta.json")).unwrap();
    assert!(text.contains("\"activation\": \"tanh\""));
    std::fs::write(
        d.join("meta.json"),
        text.replacen("\"activation\": \"tanh\"", "\"activation\": \"relu\"", 1),
    )
    .unwrap();
    let e = load_err(&d);
    assert!(e.contains("meta.json") && e.contains("activation"), "{e}");

    // NaN weights, saved with a correct hash
    struct Nan;
    impl ModuleMapper for Nan {
        fn map_float<const D: usize>(&mut self, p: Param<Tensor<D>>) -> Param<Tensor<D>> {
            p.map(|t| t.mul_scalar(f32::NAN))
        }
    }
    let (m, meta) = checkpoint::load_model(&a, &device).unwrap();
    let d = root.path().join("nan");
    checkpoint::write_dir(&d, |dir| {
        checkpoint::save_model(dir, &m.map(&mut Nan), &meta)
    })
    .unwrap();
    let e = load_err(&d);
    assert!(e.contains("NaN"), "{e}");
    let e = adr::ppo::agent::checkpoint_planner(&d, None)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("NaN"), "{e}");

    // the old format: refused with the upgrade command, which checks and re-writes it
    let d = copy("old");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("meta.json")).unwrap()).unwrap();
    let o = v.as_object_mut().unwrap();
    o.insert("format".into(), checkpoint::OLD_FORMAT.into());
    o.remove("model_sha256");
    o.remove("architecture");
    std::fs::write(d.join("meta.json"), v.to_string()).unwrap();
    let e = load_err(&d);
    assert!(e.contains("--upgrade-checkpoint"), "{e}");
    let up = checkpoint::upgrade(&d, &device).unwrap();
    assert_eq!(up.model_sha256, meta_a.model_sha256);
    assert_eq!(up.architecture, meta_a.architecture);
    checkpoint::load_model(&d, &device).unwrap();
}
