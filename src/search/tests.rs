use super::*;
use crate::baselines::{Greedy, greedy_action, greedy_return};
use crate::env::{EnvConfig, Scenario};
use crate::error::Result;
use crate::planner::{Planner, run_episode};
use proptest::prelude::*;

/// A stand-in network without burn: logits from the observation's per-object resource ratios
/// (so its argmax resembles greedy-ratio without the reserve test), and a pessimistic value:
/// a quarter of the Δv fraction left, far below what the rest of a mission earns.
struct RatioNet;

impl PolicyNet for RatioNet {
    fn evaluate(
        &mut self,
        obs: &[f32],
        batch: usize,
        logits: &mut Vec<f32>,
        values: &mut Vec<f32>,
    ) {
        let os = obs.len() / batch;
        let na = (os - 14) / 12;
        logits.clear();
        values.clear();
        for o in obs.chunks(os) {
            for k in 0..na {
                let row = &o[14 + 12 * k..][..12];
                logits.push(-5.0 * (row[4] + row[5]));
            }
            values.push(0.25 * o[1]);
        }
    }
}

struct RatioSource;

impl NetSource for RatioSource {
    fn name(&self) -> String {
        "ratio-net".into()
    }
    fn instance(&self) -> Box<dyn PolicyNet> {
        Box::new(RatioNet)
    }
    fn check(&self, _cfg: &EnvConfig) -> Result<()> {
        Ok(())
    }
}

fn net() -> Arc<dyn NetSource> {
    Arc::new(RatioSource)
}

fn env_of(scenario: Scenario, n_debris: usize, seed: u64) -> AdrEnv {
    let cfg = EnvConfig {
        n_debris,
        ..EnvConfig::for_scenario(scenario)
    };
    AdrEnv::new(cfg, seed).unwrap()
}

const SCENARIOS: [Scenario; 3] = [
    Scenario::Nominal,
    Scenario::ReducedTime,
    Scenario::ReducedFuel,
];

fn planners() -> Vec<(&'static str, Box<dyn Planner>)> {
    vec![
        (
            "beam",
            Box::new(Beam::new(BeamConfig {
                width: 2,
                ..Default::default()
            })),
        ),
        (
            "beam-net-topk",
            Box::new(Beam::new(BeamConfig {
                width: 2,
                top_k: 3,
                dedup: false,
                base: BaseSpec::Net(net()),
                ..Default::default()
            })),
        ),
        (
            "beam-polished",
            Box::new(Beam::new(BeamConfig {
                width: 1,
                top_k: 3,
                polish: 300,
                ..Default::default()
            })),
        ),
        (
            "beam-polished-near",
            Box::new(Beam::new(BeamConfig {
                width: 1,
                top_k: 3,
                polish: 300,
                near: 2,
                ..Default::default()
            })),
        ),
        (
            "beam-net-two-starts-refuel-pairs",
            Box::new(Beam::new(BeamConfig {
                width: 1,
                top_k: 3,
                base: BaseSpec::Net(net()),
                polish: 300,
                near: 2,
                refuel_pairs: true,
                greedy_width: 2,
                greedy_top_k: 3,
                ..Default::default()
            })),
        ),
        (
            "beam-net-alt-starts",
            Box::new(Beam::new(BeamConfig {
                width: 2,
                top_k: 3,
                base: BaseSpec::Net(net()),
                polish: 300,
                near: 2,
                alt_starts: 2,
                ..Default::default()
            })),
        ),
        (
            "beam-net-relink",
            Box::new(Beam::new(BeamConfig {
                width: 1,
                top_k: 3,
                base: BaseSpec::Net(net()),
                polish: 300,
                near: 2,
                greedy_width: 2,
                greedy_top_k: 3,
                relink: 150,
                ..Default::default()
            })),
        ),
        (
            "beam-lagged",
            Box::new(Beam::new(BeamConfig {
                width: 1,
                top_k: 3,
                polish: 300,
                near: 2,
                lag: 1.0,
                ..Default::default()
            })),
        ),
        (
            "policy-rollout",
            Box::new(PolicyRollout::new(RolloutConfig {
                top_k: 0,
                base: BaseSpec::Greedy(Score::Ratio),
            })),
        ),
        (
            "policy-rollout-net",
            Box::new(PolicyRollout::new(RolloutConfig {
                top_k: 4,
                base: BaseSpec::Net(net()),
            })),
        ),
        (
            "puct-net",
            Box::new(Puct::new(PuctConfig {
                simulations: 12,
                lambda: 0.5,
                net: Some(net()),
                ..Default::default()
            })),
        ),
        (
            "puct-net-batch",
            Box::new(Puct::new(PuctConfig {
                simulations: 12,
                batch: 4,
                net: Some(net()),
                ..Default::default()
            })),
        ),
        (
            "gumbel-net-mean",
            Box::new(Puct::new(PuctConfig {
                simulations: 12,
                root: RootRule::Gumbel,
                backup: Backup::Mean,
                considered: 4,
                net: Some(net()),
                ..Default::default()
            })),
        ),
        (
            "puct-greedy-noreuse",
            Box::new(Puct::new(PuctConfig {
                simulations: 6,
                reuse: false,
                ..Default::default()
            })),
        ),
    ]
}

fn play(p: &mut dyn Planner, env: &AdrEnv, seed: u64) -> crate::planner::EpisodeOutcome {
    let mut e = env.clone();
    p.begin_episode(seed);
    let out = run_episode(&mut e, p, None);
    // an episode ends done, on an invalid action, or (only at reset, where the env does not
    // terminate, as the reference) with nothing valid to do
    let stuck = !e.action_masks().iter().any(|&m| m);
    assert!(e.is_done() || out.invalid_action || stuck);
    assert!(!stuck || e.is_done() || out.actions.is_empty());
    out
}

/// A drawn mission whose mask is empty at reset (the DR sampler's 1 km/s and about a day on 7
/// debris; found by the property test below): every planner plays nothing and says so cleanly.
#[test]
fn planners_play_nothing_when_nothing_is_valid_at_reset() {
    let cfg = EnvConfig {
        n_debris: 7,
        randomize: true,
        ..Default::default()
    };
    let env = AdrEnv::new(cfg, 771146943349806056).unwrap();
    assert!(!env.is_done());
    assert!(
        !env.action_masks().iter().any(|&m| m),
        "the case's mask is empty"
    );
    for (name, mut p) in planners() {
        let out = play(p.as_mut(), &env, 3);
        assert!(out.actions.is_empty() && !out.invalid_action, "{name}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 10, ..ProptestConfig::default() })]

    /// Every new planner plays only valid actions, on random fields of every scenario and on
    /// missions drawn by the domain-randomisation sampler.
    #[test]
    fn new_planners_never_play_masked_actions(sc in 0usize..4, n in 6usize..14, seed in any::<u64>()) {
        let env = if sc < 3 {
            env_of(SCENARIOS[sc], n, seed)
        } else {
            let cfg = EnvConfig { n_debris: n, randomize: true, ..Default::default() };
            AdrEnv::new(cfg, seed).unwrap()
        };
        for (name, mut p) in planners() {
            let out = play(p.as_mut(), &env, seed);
            prop_assert!(!out.invalid_action, "{name} played a masked action");
        }
    }
}

#[test]
fn planners_are_deterministic_for_a_seed() {
    let env = env_of(Scenario::ReducedFuel, 12, 4);
    for ((name, mut a), (_, mut b)) in planners().into_iter().zip(planners()) {
        let (x, y) = (play(a.as_mut(), &env, 9), play(b.as_mut(), &env, 9));
        assert_eq!(x.actions, y.actions, "{name}");
        assert!(!x.actions.is_empty(), "{name}");
    }
}

/// The chain beam search describes for width 1: from the root, complete every valid action's
/// child greedily, remember the best complete plan, and move to the non-terminal child of best
/// completion (ties: more slack, then the lower action).
fn greedy_completion_chain(root: &AdrEnv) -> Plan {
    let complete = |e: &AdrEnv| {
        let mut e = e.clone();
        let mut acts = Vec::new();
        let mut r = 0.0;
        while let Some(a) = (!e.is_done())
            .then(|| greedy_action(&e, Score::Ratio))
            .flatten()
        {
            r += e.step(a).reward;
            acts.push(a);
        }
        (r, acts)
    };
    let (r0, a0) = complete(root);
    let mut best = Plan {
        actions: a0,
        reward: r0,
    };
    let (mut node, mut prefix, mut got) = (root.clone(), Vec::new(), 0.0);
    loop {
        let mut pick: Option<(f64, f64, AdrEnv, usize, f64)> = None;
        for a in valid_actions(node.action_masks()) {
            let mut c = node.clone();
            let r = c.step(a).reward;
            let (rest, tail) = complete(&c);
            let total = got + r + rest;
            if total > best.reward + 1e-9 {
                let mut actions = prefix.clone();
                actions.push(a);
                actions.extend(tail);
                best = Plan {
                    actions,
                    reward: total,
                };
            }
            if !c.is_done() {
                let s = slack(&c);
                if pick
                    .as_ref()
                    .is_none_or(|p| total > p.0 || (total == p.0 && s > p.1))
                {
                    pick = Some((total, s, c, a, r));
                }
            }
        }
        let Some((_, _, c, a, r)) = pick else { break };
        node = c;
        prefix.push(a);
        got += r;
    }
    best
}

#[test]
fn beam_of_width_one_is_the_greedy_completion_chain() {
    for (i, sc) in SCENARIOS.into_iter().enumerate() {
        for seed in 0..2 {
            let env = env_of(sc, 20, seed + 10 * i as u64);
            let mut beam = Beam::new(BeamConfig {
                width: 1,
                dedup: false,
                ..Default::default()
            });
            assert_eq!(
                beam.search(&env),
                greedy_completion_chain(&env),
                "{sc:?} {seed}"
            );
        }
    }
}

/// A child that follows its parent's completion takes the rest of it (`reuse`): with the
/// greedy base, the same search to the bit, with fewer completions; with a stand-in network,
/// the same plan (its forward pass does not depend on the batch).
#[test]
fn beam_reuses_the_parents_completion_and_finds_the_same_plans() {
    for (i, sc) in SCENARIOS.into_iter().enumerate() {
        for seed in 0..2 {
            let env = env_of(sc, 30, seed + 10 * i as u64);
            let bases = [BaseSpec::Greedy(Score::Ratio), BaseSpec::Net(net())];
            for base in bases {
                let run = |reuse: bool, top_k: usize| {
                    let mut beam = Beam::new(BeamConfig {
                        width: 4,
                        top_k,
                        base: base.clone(),
                        reuse,
                        ..Default::default()
                    });
                    let plan = beam.search(&env);
                    (plan, beam.last)
                };
                for top_k in [0, 4] {
                    let (p0, s0) = run(false, top_k);
                    let (p1, s1) = run(true, top_k);
                    assert_eq!(p1, p0, "{sc:?} {seed} top_k {top_k}");
                    assert_eq!(s0.reused, 0);
                    assert!(s1.reused > 0, "{sc:?} {seed}: nothing reused");
                    assert_eq!(s1.completions + s1.reused, s0.completions);
                    assert_eq!(s1.levels, s0.levels);
                }
            }
        }
    }
}

#[test]
fn beam_and_rollout_never_end_below_their_base_policy() {
    for sc in SCENARIOS {
        for seed in 0..4 {
            let env = env_of(sc, 30, seed);
            let greedy = play(&mut Greedy(Score::Ratio), &env, seed).reward;
            let net_return =
                Base::Net(NetBatch::new(Box::new(RatioNet))).complete(&mut [env.clone()], None)[0];
            let cases: [(&str, Box<dyn Planner>, f64); 4] = [
                (
                    "beam",
                    Box::new(Beam::new(BeamConfig {
                        width: 2,
                        ..Default::default()
                    })),
                    greedy,
                ),
                (
                    "policy-rollout greedy",
                    Box::new(PolicyRollout::new(RolloutConfig {
                        top_k: 0,
                        base: BaseSpec::Greedy(Score::Ratio),
                    })),
                    greedy,
                ),
                (
                    "policy-rollout net",
                    Box::new(PolicyRollout::new(RolloutConfig {
                        top_k: 0,
                        base: BaseSpec::Net(net()),
                    })),
                    net_return,
                ),
                (
                    "policy-rollout net top_k=2",
                    Box::new(PolicyRollout::new(RolloutConfig {
                        top_k: 2,
                        base: BaseSpec::Net(net()),
                    })),
                    net_return,
                ),
            ];
            for (name, mut p, base) in cases {
                let got = play(p.as_mut(), &env, seed).reward;
                assert!(
                    got >= base - 1e-9,
                    "{sc:?} {seed} {name}: {got} < base {base}"
                );
            }
        }
    }
}

#[test]
fn batched_network_completions_equal_one_by_one() {
    let envs: Vec<AdrEnv> = (0..5).map(|s| env_of(Scenario::Nominal, 15, s)).collect();
    let mut base = Base::Net(NetBatch::new(Box::new(RatioNet)));
    let mut batch = envs.clone();
    let mut plans = vec![Vec::new(); 5];
    let rets = base.complete(&mut batch, Some(&mut plans));
    for (i, e) in envs.iter().enumerate() {
        let mut one = [e.clone()];
        let mut p = [Vec::new()];
        let r = base.complete(&mut one, Some(&mut p));
        assert_eq!((r[0], &p[0]), (rets[i], &plans[i]));
        assert!(one[0].is_done());
    }
    // the greedy base's completion return is greedy_return
    let mut g = Base::Greedy(Score::Ratio);
    let r = g.complete(&mut envs.clone(), None);
    for (i, e) in envs.iter().enumerate() {
        assert_eq!(r[i], greedy_return(e, Score::Ratio));
    }
}

/// Best return by exhaustive search over all valid action sequences.
fn exhaustive(env: &AdrEnv) -> f64 {
    let mut best = 0.0f64;
    for a in valid_actions(env.action_masks()) {
        let mut e = env.clone();
        let s = e.step(a);
        best = best.max(s.reward + if e.is_done() { 0.0 } else { exhaustive(&e) });
    }
    best
}

#[test]
fn puct_finds_the_exhaustive_optimum_on_small_fields() {
    let mut misses = Vec::new();
    for n in [5, 6] {
        for seed in 0..3 {
            let env = env_of(Scenario::Nominal, n, seed);
            let opt = exhaustive(&env);
            let configs = [
                (
                    "puct net λ=0.5",
                    PuctConfig {
                        simulations: 300,
                        lambda: 0.5,
                        net: Some(net()),
                        ..Default::default()
                    },
                ),
                (
                    "puct net λ=0",
                    PuctConfig {
                        simulations: 300,
                        net: Some(net()),
                        ..Default::default()
                    },
                ),
                (
                    "gumbel net λ=0.5",
                    PuctConfig {
                        simulations: 300,
                        lambda: 0.5,
                        root: RootRule::Gumbel,
                        net: Some(net()),
                        ..Default::default()
                    },
                ),
                (
                    "puct greedy values",
                    PuctConfig {
                        simulations: 300,
                        ..Default::default()
                    },
                ),
                (
                    "puct greedy values, mean",
                    PuctConfig {
                        simulations: 300,
                        backup: Backup::Mean,
                        ..Default::default()
                    },
                ),
            ];
            for (name, cfg) in configs {
                let out = play(&mut Puct::new(cfg), &env, seed);
                assert!(!out.invalid_action);
                if (out.reward - opt).abs() > 1e-9 {
                    misses.push(format!(
                        "{name}, {n} debris, seed {seed}: {} vs optimum {opt}",
                        out.reward
                    ));
                }
            }
        }
    }
    assert!(misses.is_empty(), "{misses:#?}");
}

#[test]
fn sequential_halving_schedule_by_hand() {
    // 4 actions, 8 simulations: ⌈log2 4⌉ = 2 phases; phase 1 gives each of 4 one visit
    // (8 / (2·4) = 1), phase 2 gives each of the best 2 two visits (8 / (2·2) = 2)
    assert_eq!(puct::considered_visits(4, 8), [0, 0, 0, 0, 1, 1, 2, 2]);
    // one action: every simulation goes to it
    assert_eq!(puct::considered_visits(1, 3), [0, 1, 2]);
    // 3 actions, 4 simulations: phase 1 (⌈log2 3⌉ = 2, 4 / 6 → 1) then 2 actions
    assert_eq!(puct::considered_visits(3, 4), [0, 0, 0, 1]);
}

#[test]
fn dominated_duplicates_are_dropped_and_the_rest_kept() {
    // two orders of the same two debris end on different objects: no duplicates
    let env = env_of(Scenario::Nominal, 10, 3);
    let valid: Vec<usize> = valid_actions(env.action_masks()).take(2).collect();
    let (a, b) = (valid[0], valid[1]);
    let node = |acts: &[usize]| {
        let mut e = env.clone();
        let mut r = 0.0;
        for &x in acts {
            r += e.step(x).reward;
        }
        beam::tests_support::node(e, acts.to_vec(), r)
    };
    let kept = beam::tests_support::dedup(vec![node(&[a, b]), node(&[b, a]), node(&[a, b])]);
    assert_eq!(kept, vec![vec![a, b], vec![b, a]]);
}

/// A planner that is overruled (the episode plays another valid action than the one it chose,
/// as a DAgger student does to its expert) answers the state it is led into as a fresh planner
/// of the same kind would from there: a stored plan is followed only while the episode is on
/// it, even when the step count still matches the plan's. (On its own plan it may answer
/// otherwise than a fresh search: it keeps the best plan it found earlier.)
#[test]
fn overruled_planners_answer_as_fresh_ones() {
    let deterministic = [
        "beam",
        "beam-net-topk",
        "policy-rollout",
        "policy-rollout-net",
    ];
    for sc in SCENARIOS {
        let env0 = env_of(sc, 10, 21);
        for (name, mut used) in planners() {
            if !deterministic.contains(&name) {
                continue;
            }
            let mut env = env0.clone();
            used.begin_episode(5);
            let mut k = 0;
            while !env.is_done() {
                let Some(a) = used.act(&env) else { break };
                if k % 2 == 0 {
                    // the first state, or one the last step's overrule led to
                    let mut fresh = planners()
                        .into_iter()
                        .find(|(n, _)| *n == name)
                        .expect("listed")
                        .1;
                    fresh.begin_episode(5);
                    assert_eq!(Some(a), fresh.act(&env), "{name} {sc:?}, step {k}");
                }
                // every other step, overrule it with the last other valid action
                let other = crate::planner::valid_actions(env.action_masks())
                    .filter(|&b| b != a)
                    .last();
                env.step(if k % 2 == 1 { other.unwrap_or(a) } else { a });
                k += 1;
            }
            assert!(k > 2, "{name} {sc:?}: the episode ended at once");
        }
    }
}

/// The cursor offers the plan's action only in the plan's own states.
#[test]
fn plan_cursor_refuses_a_state_off_the_plan() {
    let env = env_of(Scenario::Nominal, 10, 3);
    let valid: Vec<usize> = crate::planner::valid_actions(env.action_masks()).collect();
    let (a, b) = (valid[0], valid[1]);
    let mut on = env.clone();
    on.step(a);
    let next = crate::planner::valid_actions(on.action_masks())
        .next()
        .unwrap();
    let cursor = PlanCursor::new(
        Plan {
            actions: vec![a, next],
            reward: 0.0,
        },
        &env,
    );
    assert_eq!(cursor.next(&env), Some(a));
    assert_eq!(cursor.next(&on), Some(next));
    let mut off = env.clone();
    off.step(b);
    assert_eq!(off.steps(), on.steps());
    assert_eq!(cursor.next(&off), None, "same step count, another state");
}

/// `p` is a probability vector over the actions of `mask`, zero on the masked ones.
fn assert_distribution(name: &str, p: &[f32], mask: &[bool]) {
    assert_eq!(p.len(), mask.len(), "{name}");
    let total: f32 = p.iter().sum();
    assert!((total - 1.0).abs() < 1e-5, "{name}: sums to {total}");
    for (k, &x) in p.iter().enumerate() {
        assert!(x >= 0.0, "{name}: {k} has {x}");
        assert!(mask[k] || x == 0.0, "{name}: mass on masked {k}");
    }
}

/// PUCT reports its root visit distribution after each decision (the beam its equally good
/// first actions): a probability vector over the actions, zero on masked ones, with mass on
/// the played action; planners without one report none.
#[test]
fn puct_reports_its_root_visits() {
    let env = env_of(Scenario::Nominal, 10, 8);
    for (name, mut p) in planners() {
        p.begin_episode(1);
        let a = p.act(&env).unwrap();
        let policy = p.last_policy();
        if !["puct", "gumbel", "beam"]
            .iter()
            .any(|f| name.starts_with(f))
        {
            assert!(policy.is_none(), "{name}");
            continue;
        }
        let policy = policy.unwrap_or_else(|| panic!("{name} reports no visits"));
        assert_distribution(name, &policy, env.action_masks());
        assert!(
            policy[a] > 0.0,
            "{name}: the played action was never visited"
        );
    }
}

/// A beam of width 4 over the 6 candidates of best greedy-ratio score (the rest as `cfg`), and
/// its first decision on `env` in an episode of seed `seed`.
fn first_decision(env: &AdrEnv, seed: u64, cfg: BeamConfig) -> (Beam, usize) {
    let mut beam = Beam::new(BeamConfig {
        width: 4,
        top_k: 6,
        ..cfg
    });
    beam.begin_episode(seed);
    let a = beam.act(env).expect("a field with a valid action");
    (beam, a)
}

/// At a decision that searched, the beam's `last_policy` is uniform over exactly the first
/// actions whose best complete plan its beams saw is as good as the plan it plays; each such
/// plan replays to its reward. At a decision that replayed the plan it reports none.
#[test]
fn beam_reports_its_equally_good_first_actions() {
    let mut tied = 0;
    for (k, sc) in SCENARIOS.into_iter().enumerate() {
        for seed in 0..4u64 {
            let env = env_of(sc, 20, 40 + 4 * k as u64 + seed);
            for greedy_width in [0, 4] {
                let (mut beam, a) = first_decision(
                    &env,
                    seed,
                    BeamConfig {
                        greedy_width,
                        ..Default::default()
                    },
                );
                let p = beam.last_policy().expect("a decision that searched");
                assert_distribution("beam", &p, env.action_masks());
                let best = beam.first_plans()[&a].reward;
                let support: Vec<usize> = (0..p.len()).filter(|&b| p[b] > 0.0).collect();
                assert!(support.contains(&a), "{sc:?} {seed}");
                for (&b, plan) in beam.first_plans() {
                    assert_eq!(plan.actions[0], b);
                    let r = env.play(&plan.actions).expect("valid in the env");
                    assert!((r - plan.reward).abs() < 1e-9, "{sc:?} {seed} {b}");
                    assert!(
                        plan.reward <= best + 1e-9,
                        "{sc:?} {seed}: {b} beats the plan"
                    );
                    let equal = plan.reward >= best - 1e-9;
                    assert_eq!(p[b] > 0.0, equal, "{sc:?} {seed} {b}");
                }
                let share = 1.0 / support.len() as f32;
                assert!(support.iter().all(|&b| (p[b] - share).abs() < 1e-6));
                tied += (support.len() > 1) as usize;
                // the next decision follows the plan without searching
                let mut next = env.clone();
                next.step(a);
                if beam.act(&next).is_some() {
                    assert!(beam.last_policy().is_none(), "{sc:?} {seed}");
                }
            }
        }
    }
    assert!(
        tied >= 3,
        "only {tied} searches had equally good first actions"
    );
}

/// The beam's value-weighted policy (its `last_improved_policy`) is the softmax at `temp` over
/// the first actions it tried, by the best complete plan its beams saw after each: the odds of
/// any two are exp(reward difference / temp), the played action has the largest share, the
/// actions it did not try none. With `replan` every decision searches and reports both
/// policies; without, a decision that follows the plan reports neither.
#[test]
fn beam_weighs_its_first_actions_by_their_plans() {
    let mut graded = 0;
    for (k, sc) in SCENARIOS.into_iter().enumerate() {
        for seed in 0..3u64 {
            let env = env_of(sc, 20, 70 + 3 * k as u64 + seed);
            for temp in [0.25, 1.0] {
                let (beam, a) = first_decision(
                    &env,
                    seed,
                    BeamConfig {
                        temp,
                        ..Default::default()
                    },
                );
                let pi = beam
                    .last_improved_policy()
                    .expect("a decision that searched");
                assert_distribution("beam", &pi, env.action_masks());
                let firsts = beam.first_plans();
                let best = firsts[&a].reward;
                for (b, &x) in pi.iter().enumerate() {
                    let Some(plan) = firsts.get(&b) else {
                        assert_eq!(x, 0.0, "{sc:?} {seed}: {b} was not tried");
                        continue;
                    };
                    assert!(x <= pi[a] + 1e-6, "{sc:?} {seed}: {b} above the played {a}");
                    let odds = ((plan.reward - best) / temp).exp();
                    assert!(
                        (f64::from(x) / f64::from(pi[a]) - odds).abs() < 1e-4,
                        "{sc:?} {seed} {b}: {x} against {} at odds {odds}",
                        pi[a]
                    );
                    graded += (plan.reward < best - 0.5) as usize;
                }
                for replan in [false, true] {
                    let (mut beam, a) = first_decision(
                        &env,
                        seed,
                        BeamConfig {
                            replan,
                            ..Default::default()
                        },
                    );
                    let mut next = env.clone();
                    next.step(a);
                    if beam.act(&next).is_some() {
                        let searched = beam.last_improved_policy().is_some();
                        assert_eq!(searched, replan, "{sc:?} {seed}");
                        assert_eq!(beam.last_policy().is_some(), replan, "{sc:?} {seed}");
                    }
                }
            }
        }
    }
    assert!(
        graded >= 3,
        "only {graded} first actions a half visit short"
    );
}

/// PUCT's improved policy (softmax of logit + σ(completed Q)) is a distribution over the valid
/// actions with mass on every one of them. With a uniform prior (no network) and max backup it
/// only reorders by searched value, so the action PUCT plays (the best Q) has the largest
/// probability, and it is sharper than the prior it shifts; planners without one report none.
#[test]
fn puct_reports_an_improved_policy_that_favours_the_searched_best() {
    for (seed, sc) in SCENARIOS.into_iter().enumerate() {
        let env = env_of(sc, 20, 8 + seed as u64);
        let n_valid = env.action_masks().iter().filter(|&&m| m).count();
        assert!(n_valid >= 3, "a field with a choice");
        for (name, mut p) in planners() {
            p.begin_episode(1);
            let a = p.act(&env).unwrap();
            let improved = p.last_improved_policy();
            if name.starts_with("beam") {
                // its value-weighted policy over the first actions it tried (the next test)
                assert!(improved.is_some(), "{name}");
                continue;
            }
            if !name.starts_with("puct") && !name.starts_with("gumbel") {
                assert!(improved.is_none(), "{name}");
                continue;
            }
            let pi = improved.unwrap_or_else(|| panic!("{name} reports no improved policy"));
            assert_distribution(name, &pi, env.action_masks());
            for (k, &x) in pi.iter().enumerate() {
                assert!(
                    !env.action_masks()[k] || x > 0.0,
                    "{name}: valid {k} has {x}"
                );
            }
            if name == "puct-greedy-noreuse" {
                let top = pi.iter().copied().fold(0.0f32, f32::max);
                assert!(
                    pi[a] >= top - 1e-6,
                    "{name}: played {a} at {} < {top}",
                    pi[a]
                );
                if sc != Scenario::Nominal {
                    // (a nominal mission visits all 20 debris from almost any start: ties)
                    assert!(top > 1.0 / n_valid as f32 + 1e-3, "{name}: still uniform");
                }
            }
        }
    }
}

#[test]
fn puct_with_every_root_action_evaluated_is_the_one_step_lookahead() {
    // without a network the leaf value is the greedy-ratio completion, so one simulation after
    // the root's expansion plays argmax over the valid actions of reward + greedy return, and
    // the improved policy (uniform prior: softmax of σ(Q)) ranks the actions as those returns do
    use crate::baselines::Score;
    for (seed, sc) in SCENARIOS.into_iter().enumerate() {
        let env = env_of(sc, 20, 30 + seed as u64);
        let mask = env.action_masks().to_vec();
        let q: Vec<Option<f64>> = (0..mask.len())
            .map(|a| {
                mask[a].then(|| {
                    let mut e = env.clone();
                    let s = e.step(a);
                    s.reward
                        + if s.terminated {
                            0.0
                        } else {
                            greedy_return(&e, Score::Ratio)
                        }
                })
            })
            .collect();
        let best = q
            .iter()
            .flatten()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let mut p = Puct::new(PuctConfig {
            simulations: 1,
            expand_root: true,
            reuse: false,
            ..Default::default()
        });
        p.begin_episode(1);
        let a = p.act(&env).unwrap();
        assert_eq!(q[a], Some(best), "{sc:?}: played {a}");
        assert_eq!(p.last.simulations, 1 + mask.iter().filter(|&&m| m).count());
        let pi = p.last_improved_policy().unwrap();
        assert_distribution("expand_root", &pi, &mask);
        for x in (0..mask.len()).filter(|&x| mask[x]) {
            for y in (0..mask.len()).filter(|&y| mask[y]) {
                let (qx, qy) = (q[x].unwrap(), q[y].unwrap());
                if qx > qy + 1e-9 {
                    assert!(
                        pi[x] > pi[y],
                        "{sc:?}: Q {qx} > {qy} but π {} <= {}",
                        pi[x],
                        pi[y]
                    );
                } else if (qx - qy).abs() < 1e-9 {
                    assert!((pi[x] - pi[y]).abs() < 1e-6, "{sc:?}: equal Q, π differs");
                }
            }
        }
        // without the expansion, one simulation leaves the root's children unvisited
        let mut plain = Puct::new(PuctConfig {
            simulations: 1,
            reuse: false,
            ..Default::default()
        });
        plain.begin_episode(1);
        plain.act(&env).unwrap();
        assert_eq!(plain.last.simulations, 1);
    }
}

#[test]
fn local_search_returns_a_valid_plan_never_worse_than_its_start() {
    use crate::search::local::{LocalConfig, improve};
    let (mut bounded, mut evals, mut lagged) = (0, 0, 0);
    for sc in SCENARIOS {
        for seed in 0..3 {
            let env = env_of(sc, 30, seed);
            let start = greedy_completion_chain(&env);
            let off = LocalConfig::default();
            assert_eq!(
                improve(&env, start.clone(), &off).0,
                start,
                "evals = 0 changes nothing"
            );
            // every unvisited debris, or only the 3 cheapest to reach, at each position; and
            // replays given up 2 hours behind the plan (all, or those with less Δv left)
            for (near, lag, lag_poorer) in [
                (0, 0.0, false),
                (3, 0.0, false),
                (3, 2.0, false),
                (3, 2.0, true),
            ] {
                let cfg = LocalConfig {
                    evals: 2000,
                    seed,
                    near,
                    lag,
                    lag_poorer,
                    ..Default::default()
                };
                let (plan, stats) = improve(&env, start.clone(), &cfg);
                assert!(stats.evals <= 2000, "{stats:?}");
                assert!(
                    plan.reward >= start.reward,
                    "{sc:?} {seed} near {near}: {plan:?} < {start:?}"
                );
                let r = env.play(&plan.actions).expect("valid in the env");
                assert!((r - plan.reward).abs() < 1e-9, "{sc:?} {seed}");
                assert!((stats.gain - (plan.reward - start.reward)).abs() < 1e-9);
                assert_eq!(improve(&env, start.clone(), &cfg).0, plan, "deterministic");
                assert!(stats.bounded + stats.lagged <= stats.evals, "{stats:?}");
                assert!(lag > 0.0 || stats.lagged == 0, "{stats:?}");
                (bounded, evals) = (bounded + stats.bounded, evals + stats.evals);
                lagged += stats.lagged;
            }
        }
    }
    // the bounds judged some changes without a replay, not all
    assert!(bounded > 0 && bounded < evals, "{bounded} of {evals}");
    assert!(lagged > 0, "a lag of 2 hours gave up no replay");
}

/// The transfer memo, the recalled scans and the recorded rejections change the local
/// search's speed and nothing else: with no memo, with 2 slots (mostly overwritten) and with
/// the default 2^14, each with and without recalled scans and recorded rejections, the same
/// plan and the same counts (but the counts of recalled and repeated replays, and with
/// recorded rejections that of the bound's: a rejection answered from its record may come
/// from the bound where the replay would have met a drop first), on full-size fields of each
/// mission, with and without refuel pairs, and with a budget that runs out inside a scan; the
/// recalled scans and the records do answer some of the replays.
#[test]
fn local_search_is_the_same_with_any_transfer_memo_recalled_scans_and_recorded_rejections() {
    use crate::search::local::{LocalConfig, improve_memo};
    let (mut recalled, mut repeated) = (0, 0);
    for sc in SCENARIOS {
        for seed in 0..2 {
            let env = env_of(sc, 50, seed);
            let start = greedy_completion_chain(&env);
            for refuel_pairs in [false, true] {
                let cfg = LocalConfig {
                    evals: 20_000,
                    seed,
                    near: 5,
                    refuel_pairs,
                    ..Default::default()
                };
                let plain = improve_memo(&env, start.clone(), &cfg, 0, false, false);
                assert!(plain.1.evals > 0);
                assert_eq!((plain.1.recalled, plain.1.repeated), (0, 0));
                for bits in [0, 1, 14] {
                    for recall in [false, true] {
                        for tried in [false, true] {
                            let (plan, mut stats) =
                                improve_memo(&env, start.clone(), &cfg, bits, recall, tried);
                            assert!(stats.recalled + stats.repeated <= stats.evals);
                            assert!(recall || stats.recalled == 0);
                            assert!(tried || stats.repeated == 0);
                            recalled += stats.recalled;
                            repeated += stats.repeated;
                            (stats.recalled, stats.repeated) = (0, 0);
                            let mut want = plain.1;
                            if tried {
                                want.bounded = stats.bounded;
                            }
                            assert_eq!(
                                (plan, stats),
                                (plain.0.clone(), want),
                                "{sc:?} seed {seed}, refuel pairs {refuel_pairs}, 2^{bits} \
                                 slots, recall {recall}, recorded rejections {tried}"
                            );
                        }
                    }
                }
            }
        }
    }
    assert!(recalled > 0, "no scan was recalled");
    assert!(repeated > 0, "no rejection was answered from its record");
}

#[test]
fn local_search_puts_back_a_debris_taken_out_of_a_plan() {
    use crate::search::local::{LocalConfig, improve};
    for seed in 0..4 {
        let env = env_of(Scenario::Nominal, 30, seed);
        let full = greedy_completion_chain(&env);
        let n = env.n_debris();
        // drop the middle debris: the rest stays valid (fewer resources used before each step
        // only where the triangle inequality holds, so check) and one visit short
        let k = full.actions.len() / 2;
        let mut cut = full.actions.clone();
        let removed = cut.remove(k);
        let Ok(r) = env.play(&cut) else {
            continue;
        };
        assert!(removed < n && r < full.reward);
        let start = Plan {
            actions: cut,
            reward: r,
        };
        // no kicks: the descent alone must find the insertion
        let cfg = LocalConfig {
            evals: 20_000,
            kick: 0,
            seed,
            near: 0,
            ..Default::default()
        };
        let (plan, _) = improve(&env, start, &cfg);
        assert!(
            plan.reward >= full.reward,
            "seed {seed}: {} < {}",
            plan.reward,
            full.reward
        );
    }
}

#[test]
fn polished_beam_finds_the_exhaustive_optimum_on_small_fields() {
    let mut misses = Vec::new();
    for n in [5, 6] {
        for seed in 0..3 {
            let env = env_of(Scenario::Nominal, n, seed);
            let opt = exhaustive(&env);
            let mut beam = Beam::new(BeamConfig {
                width: 1,
                polish: 3000,
                ..Default::default()
            });
            let out = play(&mut beam, &env, seed);
            assert!(!out.invalid_action);
            if (out.reward - opt).abs() > 1e-9 {
                misses.push(format!("{n} debris, seed {seed}: {} vs {opt}", out.reward));
            }
        }
    }
    assert!(misses.is_empty(), "{misses:#?}");
}

#[test]
fn beam_with_a_greedy_second_beam_plays_the_better_of_the_two() {
    for sc in SCENARIOS {
        for seed in 0..3 {
            let env = env_of(sc, 20, seed);
            let net_beam = BeamConfig {
                width: 2,
                top_k: 3,
                base: BaseSpec::Net(net()),
                ..Default::default()
            };
            let greedy_beam = BeamConfig {
                width: 3,
                top_k: 4,
                ..Default::default()
            };
            let a = Beam::new(net_beam.clone()).search(&env).reward;
            let b = Beam::new(greedy_beam).search(&env).reward;
            let mut both = Beam::new(BeamConfig {
                greedy_width: 3,
                greedy_top_k: 4,
                ..net_beam
            });
            let got = both.search(&env).reward;
            assert_eq!(got, a.max(b), "{sc:?} {seed}: {got} vs {a} and {b}");
        }
    }
}

#[test]
fn polish_splits_its_budget_over_two_starts_and_never_ends_below_either() {
    for sc in SCENARIOS {
        for seed in 0..3 {
            let env = env_of(sc, 20, seed);
            let cfg = BeamConfig {
                width: 1,
                top_k: 3,
                base: BaseSpec::Net(net()),
                greedy_width: 2,
                greedy_top_k: 3,
                ..Default::default()
            };
            let unpolished = Beam::new(cfg.clone()).search(&env).reward;
            // 500 replayed plans at most per start
            polish_1001_over_starts(&env, cfg, seed, 2, unpolished);
        }
    }
}

/// `cfg`'s beam polished with 1001 replayed plans (`near = 3`) from its `starts` starts on
/// `env`: an equal share of the budget at most per start, a valid plan never below
/// `unpolished`, and the gain it reports.
fn polish_1001_over_starts(
    env: &AdrEnv,
    cfg: BeamConfig,
    seed: u64,
    starts: usize,
    unpolished: f64,
) {
    let mut beam = Beam::new(BeamConfig {
        polish: 1001,
        near: 3,
        ..cfg
    });
    beam.begin_episode(seed);
    let plan = beam.search(env);
    let stats = beam.last.polish;
    assert!(stats.evals <= 1001 / starts * starts, "{stats:?}");
    assert!(plan.reward >= unpolished - 1e-9, "{seed}: {plan:?}");
    assert!((stats.gain - (plan.reward - unpolished)).abs() < 1e-9);
    let r = env.play(&plan.actions).expect("valid in the env");
    assert!((r - plan.reward).abs() < 1e-9, "{seed}");
}

/// Crossings by hand: at each debris of the first plan the second visits too, the first's
/// actions up to it and the second's after it less those already visited; refuels are kept.
#[test]
fn crossovers_join_one_plan_to_the_other_at_shared_debris() {
    let n = 10;
    let (a, b) = ([1, 2, 3, 4], [5, 3, 2, 6]);
    assert_eq!(
        local::crossovers(&a, &b, n),
        [vec![1, 2, 6], vec![1, 2, 3, 6]]
    );
    assert_eq!(
        local::crossovers(&b, &a, n),
        [vec![5, 3, 4], vec![5, 3, 2, 4]]
    );
    // the refuel (action n) is never a crossing point and never dropped
    assert_eq!(
        local::crossovers(&[1, n, 2], &[2, n, 3], n),
        [vec![1, n, 2, n, 3]]
    );
    // a crossing equal to a parent is left out: b after its last debris is a's tail
    assert!(local::crossovers(&[1, 2], &[2], n).is_empty());
    assert!(local::crossovers(&[1, 2], &[3, 4], n).is_empty());
}

/// The plan of a greedy beam of width 2 over 3 candidates: a quick complete plan to start from.
fn narrow_beam_plan(env: &AdrEnv) -> Plan {
    Beam::new(BeamConfig {
        width: 2,
        top_k: 3,
        ..Default::default()
    })
    .search(env)
}

/// `replayed` keeps a valid plan as it is, with the env's reward, and drops a debris that
/// comes again (visited, so invalid) without stopping the rest.
#[test]
fn replayed_drops_only_the_invalid_actions() {
    for sc in SCENARIOS {
        let env = env_of(sc, 20, 3);
        let plan = narrow_beam_plan(&env);
        let (same, v) = local::replayed(&env, &plan.actions);
        assert_eq!(
            (same, v.reward),
            (plan.actions.clone(), plan.reward),
            "{sc:?}"
        );
        let mut twice = plan.actions.clone();
        twice.insert(2, plan.actions[0]);
        let (fixed, v) = local::replayed(&env, &twice);
        assert_eq!(fixed, plan.actions, "{sc:?}");
        assert!((v.reward - plan.reward).abs() < 1e-9);
    }
}

/// `relink`: kept out of `polish`, it never ends below the same two starts polished with the
/// rest of the budget (the same kick seeds), stays within the budget, and plays a valid plan,
/// the same one every time; on some field it ends above them.
#[test]
fn relinking_never_ends_below_its_polished_starts() {
    let mut gained = 0;
    for sc in SCENARIOS {
        for seed in 0..4 {
            let env = env_of(sc, 20, seed);
            let cfg = BeamConfig {
                width: 1,
                top_k: 3,
                base: BaseSpec::Net(net()),
                greedy_width: 2,
                greedy_top_k: 3,
                polish: 600,
                near: 3,
                ..Default::default()
            };
            let run = |cfg: BeamConfig| {
                let mut beam = Beam::new(cfg);
                beam.begin_episode(seed);
                let plan = beam.search(&env);
                (plan, beam.last.polish)
            };
            let (without, _) = run(cfg.clone());
            let relinked = BeamConfig {
                polish: 1000,
                relink: 400,
                ..cfg
            };
            let (plan, stats) = run(relinked.clone());
            assert!(stats.evals <= 1000, "{sc:?} {seed}: {stats:?}");
            assert!(
                plan.reward >= without.reward - 1e-9,
                "{sc:?} {seed}: {plan:?} against {without:?}"
            );
            gained += usize::from(plan.reward > without.reward + 1e-9);
            let r = env.play(&plan.actions).expect("valid in the env");
            assert!((r - plan.reward).abs() < 1e-9, "{sc:?} {seed}");
            assert_eq!(run(relinked).0, plan, "{sc:?} {seed}: deterministic");
        }
    }
    // and it is not a no-op: on one of these fields (this version) a crossing's search ends
    // above both polished starts
    assert!(gained > 0, "relinking never ended above its starts");
}

/// `alt_starts`: the first beam's best plans that begin with other actions than its best
/// plan, each a valid complete plan of the reward it says, no better than the best, most
/// reward first, one per first action; the polish then splits its budget over all starts
/// and ends no lower than the unpolished beam.
#[test]
fn alt_starts_are_plans_with_other_first_actions() {
    let mut seen = 0;
    for sc in SCENARIOS {
        for seed in 0..3 {
            let env = env_of(sc, 20, seed);
            let cfg = BeamConfig {
                width: 2,
                top_k: 3,
                base: BaseSpec::Net(net()),
                alt_starts: 3,
                ..Default::default()
            };
            let (best, alts) = Beam::new(cfg.clone()).beam(&env, false, 2, 3);
            let plain = Beam::new(BeamConfig {
                alt_starts: 0,
                ..cfg.clone()
            })
            .search(&env);
            assert_eq!(best, plain, "{sc:?} {seed}: the same best plan");
            assert!(alts.len() <= 3);
            seen += alts.len();
            let mut firsts = vec![best.actions[0]];
            for p in &alts {
                assert!(!firsts.contains(&p.actions[0]), "{sc:?} {seed}: {firsts:?}");
                firsts.push(p.actions[0]);
                let r = env.play(&p.actions).expect("valid in the env");
                assert!((r - p.reward).abs() < 1e-9, "{sc:?} {seed}");
                assert!(p.reward <= best.reward + 1e-9);
            }
            assert!(alts.windows(2).all(|w| w[0].reward >= w[1].reward));
            // the greedy beam gives none
            assert!(Beam::new(cfg.clone()).beam(&env, true, 2, 3).1.is_empty());
            polish_1001_over_starts(&env, cfg, seed, 1 + alts.len(), best.reward);
        }
    }
    assert!(seen > 0, "some field gave alternative starts");
}

/// Without refuel pairs the local search can move and drop refuels but never add one (a refuel
/// alone costs reward, so no single change that inserts one is ever taken); with them it adds
/// refuels where a refuel and a debris after it pay.
#[test]
fn only_refuel_pairs_let_the_local_search_add_refuels() {
    let n_refuels = |p: &Plan, n: usize| p.actions.iter().filter(|&&a| a == n).count();
    let mut added = 0;
    for seed in 0..8 {
        let env = env_of(Scenario::ReducedFuel, 30, seed);
        let n = env.n_debris();
        let cfg = BeamConfig {
            width: 1,
            top_k: 3,
            ..Default::default()
        };
        let start = Beam::new(cfg.clone()).search(&env);
        for refuel_pairs in [false, true] {
            let mut beam = Beam::new(BeamConfig {
                polish: 3000,
                kick: 0,
                near: 5,
                refuel_pairs,
                ..cfg.clone()
            });
            beam.begin_episode(seed);
            let plan = beam.search(&env);
            assert!(plan.reward >= start.reward - 1e-9, "seed {seed}");
            let r = env.play(&plan.actions).expect("valid in the env");
            assert!((r - plan.reward).abs() < 1e-9, "seed {seed}");
            if refuel_pairs {
                added += usize::from(n_refuels(&plan, n) > n_refuels(&start, n));
            } else {
                assert!(n_refuels(&plan, n) <= n_refuels(&start, n), "seed {seed}");
            }
        }
    }
    assert!(added > 0, "no refuel pair was ever taken");
}

/// `BeamConfig::seed` restarts the local search: 0 is the local search seeded by the
/// episode's seed alone (as before the parameter existed), a seed repeats its own search
/// exactly, and other seeds kick differently (on these full-size fields, where 3000 replayed
/// plans reach several kicks, at least one of four other seeds ends with other counts than
/// seed 0), each still a valid plan never below the beam's.
#[test]
fn beam_seed_restarts_the_local_search() {
    use crate::search::local::improve;
    for sc in SCENARIOS {
        let env = env_of(sc, 50, 7);
        let cfg = BeamConfig {
            width: 2,
            top_k: 3,
            polish: 3000,
            near: 5,
            ..Default::default()
        };
        let start = Beam::new(BeamConfig {
            polish: 0,
            ..cfg.clone()
        })
        .search(&env);
        let unpolished = start.reward;
        let run = |seed: u64| {
            let mut beam = Beam::new(BeamConfig {
                seed,
                ..cfg.clone()
            });
            beam.begin_episode(7);
            let plan = beam.search(&env);
            (plan, beam.last.polish)
        };
        // seeded by the episode's seed (7) alone
        let (alone, alone_stats) = improve(&env, start, &cfg.local(cfg.polish, 7, None));
        let zero = run(0);
        assert_eq!(zero.0.actions, alone.actions, "{sc:?}");
        assert_eq!(zero.1.evals, alone_stats.evals, "{sc:?}");
        assert_eq!(zero.1.kicks, alone_stats.kicks, "{sc:?}");
        assert_eq!(zero.1.accepted, alone_stats.accepted, "{sc:?}");
        assert!(zero.1.kicks > 0, "{sc:?}: {:?}", zero.1);
        let mut differs = false;
        for seed in 1..5 {
            let (plan, stats) = run(seed);
            let again = run(seed);
            assert_eq!(plan.actions, again.0.actions, "{sc:?} seed {seed}");
            assert_eq!(stats, again.1, "{sc:?} seed {seed}");
            assert!(plan.reward >= unpolished - 1e-9, "{sc:?} seed {seed}");
            let r = env.play(&plan.actions).expect("valid in the env");
            assert!((r - plan.reward).abs() < 1e-9, "{sc:?} seed {seed}");
            differs |= stats != zero.1 || plan.actions != zero.0.actions;
        }
        assert!(differs, "{sc:?}: every seed searched as seed 0 did");
    }
}

/// A deadline changes nothing it does not reach: a local search or a polished beam given one
/// far off ends where the budget alone ends, with the same plan and counts. A stop already
/// past ends the local search at its first reading of the clock, before any replay, with the
/// start plan; a beam whose deadline passed during its beams plays the best start as it came
/// (relinking, which replays crossings, stopped too), which is a valid plan. A deadline the
/// clock cannot hold (infinite) is none.
#[test]
fn a_deadline_stops_only_the_searches_it_reaches() {
    use crate::search::local::{LocalConfig, improve};
    use std::time::{Duration, Instant};
    for sc in SCENARIOS {
        let env = env_of(sc, 50, 3);
        let start = narrow_beam_plan(&env);
        let cfg = LocalConfig {
            evals: 2000,
            near: 5,
            seed: 3,
            ..Default::default()
        };
        let (plan, stats) = improve(&env, start.clone(), &cfg);
        let far = Instant::now() + Duration::from_secs(3600);
        let (far_plan, far_stats) = improve(
            &env,
            start.clone(),
            &LocalConfig {
                stop: Some(far),
                ..cfg
            },
        );
        assert_eq!(far_plan.actions, plan.actions, "{sc:?}");
        assert_eq!(far_stats, stats, "{sc:?}");
        assert_eq!(stats.out_of_time, 0, "{sc:?}");
        assert!(stats.evals > 0, "{sc:?}");
        let past = LocalConfig {
            stop: Some(Instant::now()),
            ..cfg
        };
        let (kept, cut) = improve(&env, start.clone(), &past);
        assert_eq!(kept.actions, start.actions, "{sc:?}");
        assert_eq!((cut.evals, cut.out_of_time), (0, 1), "{sc:?}: {cut:?}");

        let beam = BeamConfig {
            width: 2,
            top_k: 3,
            polish: 2000,
            near: 5,
            greedy_width: 2,
            relink: 500,
            ..Default::default()
        };
        let run = |deadline: f64| {
            let mut b = Beam::new(BeamConfig {
                deadline,
                ..beam.clone()
            });
            b.begin_episode(5);
            (b.search(&env), b.last.polish)
        };
        let (p0, s0) = run(0.0);
        for far in [3600.0, f64::INFINITY] {
            let (p1, s1) = run(far);
            assert_eq!(p1.actions, p0.actions, "{sc:?} {far}");
            assert_eq!(s1, s0, "{sc:?} {far}");
        }
        let (p2, s2) = run(1e-9);
        assert_eq!(s2.evals, 0, "{sc:?}: {s2:?}");
        assert_eq!(s2.out_of_time, 2, "{sc:?}: both starts stopped: {s2:?}");
        let starts = Beam::new(BeamConfig {
            polish: 0,
            ..beam.clone()
        })
        .search(&env);
        assert_eq!(p2.actions, starts.actions, "{sc:?}");
        let r = env.play(&p2.actions).expect("valid in the env");
        assert!((r - p2.reward).abs() < 1e-9, "{sc:?}");
    }
}
