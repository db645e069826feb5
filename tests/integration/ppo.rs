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
    // `grad_shards = "auto"` (the default) is recorded as the count it resolved to, so the
    // resumed run uses that count on any machine
    assert_eq!(cb.ppo.grad_shards, adr::ppo::GradShards::Auto);
    let m = &first.model;
    let n = adr::ppo::train::shard_count(adr::ppo::GradShards::Auto, 64, m);
    assert_eq!(cfg.ppo.grad_shards, adr::ppo::GradShards::Fixed(n));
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
    let mut p1 = PpoPlanner::new(&m);
    let mut p2 = PpoPlanner::new(&s.model.valid());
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

    // meta.json's `key` edited from `from` to `to`: refused, naming the file and the key
    let edited = |name: &str, key: &str, from: &str, to: &str| {
        let d = copy(name);
        let text = std::fs::read_to_string(d.join("meta.json")).unwrap();
        let (a, b) = (
            format!("\"{key}\": \"{from}\""),
            format!("\"{key}\": \"{to}\""),
        );
        assert!(text.contains(&a), "{a}");
        std::fs::write(d.join("meta.json"), text.replacen(&a, &b, 1)).unwrap();
        let e = load_err(&d);
        assert!(e.contains("meta.json") && e.contains(key), "{e}");
    };
    edited("edited", "activation", "tanh", "relu");
    // the same weights would read the rows in another order
    edited("reordered", "row_order", "given", "cost");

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

/// [`tiny`] with a one-layer MLP, distilling greedy-ratio for `rounds` rounds of `episodes`
/// episodes and `epochs` epochs.
fn distill_greedy(
    dir: &std::path::Path,
    rounds: usize,
    episodes: usize,
    epochs: usize,
) -> TrainConfig {
    let mut cfg = tiny(dir);
    cfg.policy.hidden = vec![64];
    cfg.distill = Some(adr::ppo::distill::DistillConfig {
        expert: "greedy-ratio".into(),
        rounds,
        episodes,
        epochs,
        batch_size: 64,
        learning_rate: 3e-3,
        ..Default::default()
    });
    cfg
}

/// DAgger distillation of greedy-ratio into a small MLP: the network comes to agree with its
/// expert on most states, ends near the expert's own held-out score, and the run writes its
/// checkpoints (verified on load) and metrics.
#[test]
fn distillation_learns_its_expert() {
    use adr::baselines::{Greedy, Score};
    use adr::planner::FnFactory;
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = distill_greedy(dir.path(), 4, 24, 20);
    cfg.eval_episodes = 16;
    let expert = FnFactory::new("greedy-ratio", || Box::new(Greedy(Score::Ratio)));
    let s = adr::ppo::distill::distill(&cfg, &expert, false, false, None).unwrap();
    assert_eq!(s.rounds.len(), 4);
    let last = s.rounds.last().unwrap();
    assert!(last.agreement > 0.6, "agreement {}", last.agreement);
    assert!(last.agreement > s.rounds[0].agreement + 0.3);
    // the expert's own held-out score on the same fields
    let mut total = 0.0;
    for k in 0..cfg.eval_episodes {
        let field = adr::env::DebrisField::from_seed(
            adr::env::case_seed(adr::ppo::config::EVAL_SEED_BASE, k as u64),
            &cfg.env,
        );
        let mut env = AdrEnv::new(cfg.env.clone(), 0).unwrap();
        env.reset_with(&field, cfg.env.mission());
        total += run_episode(&mut env, &mut Greedy(Score::Ratio), None).visits as f64;
    }
    let expert_eval = total / cfg.eval_episodes as f64;
    assert!(
        s.best_eval >= expert_eval - 0.5,
        "distilled {} vs expert {expert_eval}",
        s.best_eval
    );
    let device = adr::ppo::default_device();
    let (m, _) = checkpoint::load_model(&dir.path().join("best"), &device).unwrap();
    assert_eq!(m.flat_params().len(), s.model.flat_params().len());
    let csv = std::fs::read_to_string(dir.path().join("metrics.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 4);
    // each round's phases are timed: labelling, training, evaluation, in metrics.csv as in the
    // returned rounds
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let cols = ["time/collect_s", "time/train_s", "time/eval_s"]
        .map(|c| header.iter().position(|&h| h == c).expect(c));
    for (line, round) in csv.lines().skip(1).zip(&s.rounds) {
        let row: Vec<f64> = line.split(',').map(|x| x.parse().unwrap()).collect();
        for (k, &c) in cols.iter().enumerate() {
            assert!(row[c] > 0.0, "{line}");
            assert_eq!(row[c], round.seconds[k]);
        }
    }
    // a second distillation into the same directory is refused
    let e = adr::ppo::distill::distill(&cfg, &expert, false, false, None)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("--overwrite"), "{e}");
}

/// The checkpoint `dir/best` played on four fresh fields of [`tiny`]'s env: (steps where it
/// took `expert`'s action, steps), every action checked against the mask.
fn agreement_on_fresh_fields(
    dir: &std::path::Path,
    mut expert: impl FnMut(&AdrEnv) -> Option<usize>,
) -> (usize, usize) {
    let f = adr::ppo::agent::checkpoint_planner(&dir.join("best"), None).unwrap();
    let mut policy = f.build();
    let (mut same, mut steps) = (0, 0);
    for seed in 70..74 {
        let mut env = AdrEnv::new(tiny(dir).env, seed).unwrap();
        while let Some(a) = policy.act(&env) {
            assert!(env.action_masks()[a]);
            same += usize::from(Some(a) == expert(&env));
            steps += 1;
            if env.step(a).terminated {
                break;
            }
        }
    }
    (same, steps)
}

/// `policy.row_order = "cost"` puts greedy-ratio's choice in the network's first debris slot, so
/// the same small MLP learns greedy-ratio far faster in that order than in the env's: within two
/// short rounds it agrees with it on nearly every state, and its actions are those of the env's
/// action numbering (the checkpoint acts in the env like its expert).
#[test]
fn the_cost_ordered_mlp_learns_greedy_at_once() {
    use adr::baselines::{Greedy, Score};
    use adr::planner::FnFactory;
    let run = |row_order| {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = distill_greedy(dir.path(), 2, 16, 10);
        cfg.policy.row_order = row_order;
        cfg.distill.as_mut().unwrap().permute_debris = false;
        let expert = FnFactory::new("greedy-ratio", || Box::new(Greedy(Score::Ratio)));
        let s = adr::ppo::distill::distill(&cfg, &expert, false, false, None).unwrap();
        (s.rounds.last().unwrap().agreement, dir)
    };
    let (given, _) = run(adr::ppo::config::RowOrder::Given);
    let (sorted, dir) = run(adr::ppo::config::RowOrder::Cost);
    assert!(sorted > 0.95, "cost order: agreement {sorted}");
    assert!(
        sorted > given + 0.3,
        "cost order {sorted}, env order {given}"
    );
    // the checkpoint, acting in the env's numbering, takes greedy-ratio's action on the
    // states of its own episodes on fresh fields
    let (same, steps) = agreement_on_fresh_fields(dir.path(), |env| {
        adr::baselines::greedy_action(env, Score::Ratio)
    });
    assert!(steps >= 12 && same * 10 >= steps * 9, "{same} of {steps}");
}

/// A two-step rule: the valid debris of least greedy-ratio cost now plus three times the least
/// cost after it (each clipped as the observation clips it); the refuel when no debris is valid.
struct TwoStep;

impl adr::planner::Planner for TwoStep {
    fn act(&mut self, env: &AdrEnv) -> Option<usize> {
        let n = env.n_debris();
        let ratio = |e: &AdrEnv, k: usize| {
            let t = e.transfers()[k];
            (t.dv_km_s / e.dv_rem_km_s().max(1e-6)).clamp(0.0, 2.0)
                + (t.dt_s / e.t_rem_s().max(1.0)).clamp(0.0, 2.0)
        };
        let mut best: Option<(f64, usize)> = None;
        for a in (0..n).filter(|&a| env.action_masks()[a]) {
            let mut next = env.clone();
            next.step(a);
            // the lookahead row's least cost (f13): the unclipped ratio, clipped to [0, 2]
            let after = (0..n)
                .filter(|&j| next.action_masks()[j])
                .map(|j| {
                    next.transfers()[j]
                        .ratio(next.dv_rem_km_s(), next.t_rem_s())
                        .min(2.0)
                })
                .fold(2.0, f64::min);
            let s = ratio(env, a) + 3.0 * after;
            if best.is_none_or(|(b, _)| s < b) {
                best = Some((s, a));
            }
        }
        best.map(|(_, a)| a).or(env.action_masks()[n].then_some(n))
    }
}

/// `policy.observation = "lookahead"` shows each row what its action leaves reachable: an
/// object-wise network taught a rule that weighs the next step's least cost agrees with it
/// far more often reading the widened rows than the spec's, and the checkpoint acts through
/// the planner API on the widened observation (its layout read back from the checkpoint).
#[test]
fn the_lookahead_rows_let_a_network_learn_a_two_step_rule() {
    use adr::env::ObsLayout;
    use adr::planner::FnFactory;
    let run = |layout| {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = distill_greedy(dir.path(), 4, 48, 40);
        cfg.policy.kind = adr::ppo::config::PolicyKind::Objectwise;
        cfg.policy.observation = layout;
        cfg.distill.as_mut().unwrap().expert = "two-step".into();
        cfg.distill.as_mut().unwrap().permute_debris = false;
        let expert = FnFactory::new("two-step", || Box::new(TwoStep));
        let s = adr::ppo::distill::distill(&cfg, &expert, false, false, None).unwrap();
        (s.rounds.last().unwrap().agreement, dir)
    };
    let (spec, _) = run(ObsLayout::Spec);
    let (wide, dir) = run(ObsLayout::Lookahead);
    assert!(wide > spec + 0.1, "lookahead {wide}, spec {spec}");
    let (same, steps) = agreement_on_fresh_fields(dir.path(), |env| {
        adr::planner::Planner::act(&mut TwoStep, env)
    });
    assert!(steps >= 12 && same * 10 >= steps * 7, "{same} of {steps}");
}

/// PPO on the widened observation: the vectorised envs write it, a short run trains and its
/// checkpoint loads with the layout it was trained on.
#[test]
fn ppo_trains_on_the_lookahead_observation() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = tiny(dir.path());
    cfg.policy.kind = adr::ppo::config::PolicyKind::Objectwise;
    cfg.policy.observation = adr::env::ObsLayout::Lookahead;
    cfg.total_steps = 512;
    let s = train(&cfg, &TrainOptions::default()).unwrap();
    assert_eq!(s.global_step, 512);
    let meta = checkpoint::read_meta(&dir.path().join("latest")).unwrap();
    assert_eq!(meta.obs_size, 14 + 16 * 11);
    let (m, _) =
        checkpoint::load_model(&dir.path().join("latest"), &adr::ppo::default_device()).unwrap();
    assert_eq!(m.layout(), adr::env::ObsLayout::Lookahead);
}

/// `--init`: PPO starts from a compatible checkpoint's weights (with a fresh or the carried
/// Adam state); a checkpoint of another shape, or `carried` without an Adam state, is refused.
#[test]
fn warm_start_from_a_checkpoint() {
    let root = tempfile::tempdir().unwrap();
    let mut a = tiny(&root.path().join("a"));
    a.total_steps = 256;
    let first = train(&a, &TrainOptions::default()).unwrap();
    let start = |init: adr::ppo::InitConfig, policy: Option<Vec<usize>>| {
        let mut b = tiny(&root.path().join("b"));
        if let Some(h) = policy {
            b.policy.hidden = h;
        }
        b.init = Some(init);
        train(
            &b,
            &TrainOptions {
                dry: true,
                max_iterations: Some(0),
                ..Default::default()
            },
        )
    };
    for (dir, optimizer) in [
        ("a/latest", adr::ppo::InitOptimizer::Fresh),
        ("a/latest", adr::ppo::InitOptimizer::Carried),
        ("a/best", adr::ppo::InitOptimizer::Fresh),
    ] {
        let s = start(
            adr::ppo::InitConfig {
                checkpoint: root.path().join(dir),
                optimizer,
            },
            None,
        )
        .unwrap();
        let want = if dir.ends_with("latest") {
            params(&first.model)
        } else {
            let device = adr::ppo::default_device();
            checkpoint::load_model(&root.path().join(dir), &device)
                .unwrap()
                .0
                .flat_params()
        };
        assert_eq!(params(&s.model), want, "{dir}");
    }
    let e = start(
        adr::ppo::InitConfig {
            checkpoint: root.path().join("a/best"),
            optimizer: adr::ppo::InitOptimizer::Carried,
        },
        None,
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("optim.bpk"), "{e}");
    let e = start(
        adr::ppo::InitConfig {
            checkpoint: root.path().join("a/latest"),
            optimizer: adr::ppo::InitOptimizer::Fresh,
        },
        Some(vec![32]),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("--init") && e.contains("shape"), "{e}");
}

/// A distillation with `[init]` starts from the checkpoint's weights (at a negligible learning
/// rate it ends there), plays its episodes on the listed missions in turn, and refuses a
/// checkpoint of another shape.
#[test]
fn distillation_starts_from_init_and_plays_the_listed_missions() {
    use adr::baselines::{Greedy, Score};
    use adr::planner::FnFactory;
    let root = tempfile::tempdir().unwrap();
    let mut a = tiny(&root.path().join("a"));
    a.total_steps = 256;
    let first = train(&a, &TrainOptions::default()).unwrap();
    let expert = FnFactory::new("greedy-ratio", || Box::new(Greedy(Score::Ratio)));
    let distil = |hidden: Vec<usize>, scenarios: Vec<Scenario>| {
        let mut b = tiny(&root.path().join("b"));
        b.policy.hidden = hidden;
        b.init = Some(adr::ppo::InitConfig {
            checkpoint: root.path().join("a/latest"),
            optimizer: adr::ppo::InitOptimizer::Fresh,
        });
        b.distill = Some(adr::ppo::distill::DistillConfig {
            expert: "greedy-ratio".into(),
            rounds: 1,
            episodes: 4,
            epochs: 1,
            learning_rate: 1e-12,
            scenarios,
            ..Default::default()
        });
        adr::ppo::distill::distill(&b, &expert, true, false, None)
    };
    let s = distil(vec![64, 64], vec![Scenario::Nominal, Scenario::ReducedFuel]).unwrap();
    let (got, want) = (params(&s.model), params(&first.model));
    let worst = got
        .iter()
        .zip(&want)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-6, "moved by {worst}");
    // 4 greedy episodes on nominal and reduced-fuel fields, not the config's reduced-time
    // ones: greedy visits far more with 7 days than with 3 (seen through visits_mean)
    let time_only = distil(vec![64, 64], vec![]).unwrap();
    assert!(
        s.rounds[0].visits_mean > time_only.rounds[0].visits_mean + 1.0,
        "{} vs {}",
        s.rounds[0].visits_mean,
        time_only.rounds[0].visits_mean
    );
    let e = distil(vec![32], vec![]).err().unwrap().to_string();
    assert!(e.contains("--init") && e.contains("shape"), "{e}");
}

/// `distill.target = "visits"` / `"improved"` trains toward a PUCT search's root visits or its
/// improved policy, and each is refused, naming the field, for an expert that reports none.
#[test]
fn distillation_toward_search_distributions() {
    use adr::baselines::{Greedy, Score};
    use adr::planner::FnFactory;
    use adr::ppo::distill::{DistillConfig, DistillTarget};
    use adr::search::{Puct, PuctConfig};
    for target in [DistillTarget::Visits, DistillTarget::Improved] {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = tiny(dir.path());
        cfg.eval_episodes = 2;
        cfg.distill = Some(DistillConfig {
            expert: "puct".into(),
            rounds: 2,
            episodes: 4,
            epochs: 2,
            target,
            ..Default::default()
        });
        let puct = FnFactory::new("puct", || {
            Box::new(Puct::new(PuctConfig {
                simulations: 8,
                ..Default::default()
            }))
        });
        let s = adr::ppo::distill::distill(&cfg, &puct, false, false, None).unwrap();
        assert_eq!(s.rounds.len(), 2);
        for r in &s.rounds {
            // a cross-entropy toward a distribution over at most 11 actions
            assert!(
                r.ce_loss.is_finite() && r.ce_loss > 0.0 && r.ce_loss < 11f64.ln() + 0.5,
                "{target:?}: {}",
                r.ce_loss
            );
        }
        let greedy = FnFactory::new("greedy-ratio", || Box::new(Greedy(Score::Ratio)));
        let e = adr::ppo::distill::distill(&cfg, &greedy, true, false, None)
            .err()
            .unwrap()
            .to_string();
        assert!(
            e.contains("distill.target") && e.contains("greedy-ratio"),
            "{e}"
        );
    }
}

/// Every shipped checkpoint (`checkpoints/<name>/`) loads: its weights match the SHA-256 its
/// meta.json records, its recorded architecture is the one its config rebuilds, and it acts on
/// a field of its own size.
#[test]
fn every_shipped_checkpoint_loads_and_acts() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("checkpoints");
    let device = adr::ppo::default_device();
    let mut n = 0;
    for e in std::fs::read_dir(&root).unwrap() {
        let dir = e.unwrap().path();
        if !dir.join("meta.json").exists() {
            continue;
        }
        let (_, meta) = checkpoint::load_model(&dir, &device)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
        assert!(meta.architecture.is_some(), "{}", dir.display());
        let f = adr::ppo::agent::checkpoint_planner(&dir, None).unwrap();
        let mut env = AdrEnv::new(meta.env.clone(), 5).unwrap();
        let a = f.build().act(&env).unwrap();
        assert!(env.action_masks()[a], "{}", dir.display());
        env.step(a);
        n += 1;
    }
    assert!(n >= 11, "{n} checkpoints");
}

/// Kickstarting (`[kickstart]`): the cross-entropy toward the expert's labels, added to the PPO
/// loss, is what pulls the policy toward the expert (the same run with weight 0 labels the same
/// way and moves far less); a kickstarted run resumes bit for bit (its labels are fresh searches,
/// seeded by the row); metrics.csv gains the three kickstart columns; a kickstarted config
/// without its expert is refused by name.
#[test]
fn kickstarting_pulls_the_policy_toward_its_expert_and_resumes_exactly() {
    use adr::baselines::{Greedy, Score};
    use adr::planner::FnFactory;
    use adr::ppo::kickstart::KickstartConfig;
    use adr::ppo::train::train_kickstarted;
    let expert = FnFactory::new("greedy-ratio", || Box::new(Greedy(Score::Ratio)));
    let root = tempfile::tempdir().unwrap();
    let kicked = |dir: &str, coef: f64| {
        let mut c = tiny(&root.path().join(dir));
        c.ppo.ent_coef = 0.0;
        c.kickstart = Some(KickstartConfig {
            expert: "greedy-ratio".into(),
            coef,
            coef_schedule: adr::ppo::LrSchedule::Constant,
            expert_sha256: None,
        });
        c
    };
    let opts = TrainOptions::default();
    let csv_column = |dir: &str, name: &str| -> Vec<f64> {
        let text = std::fs::read_to_string(root.path().join(dir).join("metrics.csv")).unwrap();
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        let i = head.iter().position(|h| *h == name).expect(name);
        lines
            .map(|l| l.split(',').nth(i).unwrap().parse().unwrap())
            .collect()
    };
    train_kickstarted(&kicked("on", 5.0), &opts, Some(&expert)).unwrap();
    train_kickstarted(&kicked("off", 0.0), &opts, Some(&expert)).unwrap();
    let (on, off) = (
        csv_column("on", "train/kickstart_loss"),
        csv_column("off", "train/kickstart_loss"),
    );
    assert_eq!(on.len(), 8);
    // both start from the same weights, so their first rollouts are labelled alike
    assert!((on[0] - off[0]).abs() < 0.5, "{on:?} {off:?}");
    let drop = |v: &[f64]| v[0] - v[v.len() - 1];
    assert!(
        drop(&on) > 0.3 && drop(&on) > 3.0 * drop(&off).max(0.0),
        "cross-entropy toward the expert, weight 5: {on:?}; weight 0: {off:?}"
    );
    let agree = csv_column("on", "rollout/expert_agreement");
    assert!(agree[7] > agree[0] + 0.1, "{agree:?}");
    assert_eq!(csv_column("on", "train/kickstart_coef"), vec![5.0; 8]);

    // exact resume
    let full = train_kickstarted(&kicked("full", 2.0), &opts, Some(&expert)).unwrap();
    let part = kicked("part", 2.0);
    train_kickstarted(
        &part,
        &TrainOptions {
            max_iterations: Some(3),
            ..Default::default()
        },
        Some(&expert),
    )
    .unwrap();
    let cfg = adr::ppo::train::read_run_config(&part.run_dir).unwrap();
    assert_eq!(cfg.kickstart, part.kickstart);
    let rest = train_kickstarted(
        &cfg,
        &TrainOptions {
            resume: true,
            ..Default::default()
        },
        Some(&expert),
    )
    .unwrap();
    assert_eq!(
        params(&rest.model),
        params(&full.model),
        "resumed weights differ"
    );
    assert_eq!(
        csv_column("part", "train/kickstart_loss"),
        csv_column("full", "train/kickstart_loss")
    );

    let e = train(&kicked("none", 1.0), &opts)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("kickstart.expert"), "{e}");
}
