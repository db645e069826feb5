use super::*;
use crate::baselines::{Greedy, RandomValid, Score};
use crate::planner::{Planner, run_episode};
use proptest::prelude::*;

fn env(seed: u64) -> AdrEnv {
    AdrEnv::new(EnvConfig::default(), seed).unwrap()
}

#[test]
fn reset_state_and_observation_layout() {
    let e = env(1);
    assert_eq!(e.obs_size(), 626);
    assert_eq!(e.n_actions(), 51);
    assert_eq!(e.current_object(), 50);
    assert!(!e.action_masks()[50], "no refuel at reset");
    assert!(e.action_masks()[..50].iter().any(|&m| m));
    let o = e.observation();
    assert_eq!(o.len(), 626);
    assert!((o[0] - 3.0 / 3.5).abs() < 1e-6);
    assert_eq!(o[1], 1.0);
    assert_eq!(o[4], 0.0);
    assert_eq!(o[5], 0.0);
    assert_eq!(o[6], 1.0, "docked at the station");
    assert!((o[9] - (-1.0)).abs() < 1e-6, "(700-750)/50");
    // station row: refuel not allowed, mask bit 0, relative radius 0
    let st = &o[14 + 12 * 50..];
    assert_eq!(st[0], 0.0);
    assert_eq!(st[1], 0.0);
    assert_eq!(st[7], 0.0);
    // mask bit duplicated in the observation
    for k in 0..51 {
        assert_eq!(o[14 + 12 * k + 1] == 1.0, e.action_masks()[k]);
    }
    assert!(o.iter().all(|v| v.is_finite() && (-5.0..=5.0).contains(v)));
}

#[test]
fn env_is_deterministic_for_a_seed() {
    let run = |seed| {
        let mut e = env(seed);
        let mut p = Greedy(Score::Ratio);
        let mut trace = Vec::new();
        run_episode(&mut e, &mut p, Some(&mut trace));
        (trace, e.observation())
    };
    assert_eq!(run(9), run(9));
    assert_ne!(run(9).0, run(10).0);
}

#[test]
fn invalid_action_terminates_without_change_and_never_panics() {
    let mut e = env(2);
    let before = e.observation();
    let masked = (0..51).find(|&a| !e.action_masks()[a]).unwrap();
    let s = e.step(masked);
    assert!(s.terminated && s.info.invalid_action && s.reward == 0.0);
    assert_eq!(e.observation(), before);
    let mut e = env(2);
    let s = e.step(999);
    assert!(s.terminated && s.info.invalid_action);
    // stepping a finished env is also invalid
    let s = e.step(0);
    assert!(s.info.invalid_action);
}

#[test]
fn refuel_restores_the_tank_and_costs_dwell() {
    let mut e = env(4);
    let a = (0..50).find(|&a| e.action_masks()[a]).unwrap();
    e.step(a);
    assert!(e.action_masks()[50], "refuel allowed after a visit");
    let t0 = e.t_s();
    let dt = e.transfers()[50].dt_s;
    let s = e.step(50);
    assert_eq!(s.reward, -0.5);
    assert_eq!(e.dv_rem_km_s(), 3.0);
    assert!((e.t_s() - (t0 + dt + 43_200.0)).abs() < 1e-6);
    assert_eq!(e.current_object(), 50);
    assert!(!e.action_masks()[50], "no second refuel before a visit");
    let o = e.observation();
    assert_eq!(o[8], 0.1);
}

#[test]
fn domain_randomization_draws_within_ranges_each_reset() {
    let cfg = EnvConfig {
        randomize: true,
        ..Default::default()
    };
    let mut e = AdrEnv::new(cfg, 3).unwrap();
    let mut seen = Vec::new();
    for _ in 0..200 {
        e.reset();
        let m = e.mission();
        assert!((1.0..3.5).contains(&m.dv_max_km_s));
        assert!((DAY_S..7.0 * DAY_S).contains(&m.duration_s));
        seen.push(m.dv_max_km_s);
        let o = e.observation();
        assert!((o[2] as f64 - m.dv_max_km_s / 3.5).abs() < 1e-6);
    }
    let mean = seen.iter().sum::<f64>() / seen.len() as f64;
    assert!((mean - 2.25).abs() < 0.15, "mean dv_max {mean}");
}

#[test]
fn reserve_return_masks_debris_that_strand_the_chaser() {
    let cfg = EnvConfig {
        reserve_return: true,
        scenario: Scenario::ReducedFuel,
        ..Default::default()
    };
    let mut e = AdrEnv::new(cfg, 8).unwrap();
    let mut p = RandomValid::new(0);
    while !e.is_done() {
        for k in 0..50 {
            if e.action_masks()[k] {
                assert!(e.dv_rem_km_s() - e.transfers()[k].dv_km_s >= e.return_lower_bound(k));
            }
        }
        let Some(a) = p.act(&e) else { break };
        e.step(a);
    }
}

#[test]
fn smaller_fields_work() {
    let cfg = EnvConfig {
        n_debris: 5,
        ..Default::default()
    };
    let mut e = AdrEnv::new(cfg, 1).unwrap();
    assert_eq!(e.obs_size(), 14 + 12 * 6);
    let out = run_episode(&mut e, &mut Greedy(Score::Ratio), None);
    assert!(out.visits >= 1 && out.visits <= 5);
}

#[test]
fn vec_env_matches_envs_stepped_one_by_one() {
    let cfg = EnvConfig::default();
    let mut v = VecEnv::new(&cfg, 4, 77).unwrap();
    let mut singles: Vec<AdrEnv> = (0..4)
        .map(|i| AdrEnv::new(cfg.clone(), vec_env::env_seed(77, i)).unwrap())
        .collect();
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(5);
    let mut finished = 0;
    for _ in 0..60 {
        let actions: Vec<usize> = (0..4)
            .map(|i| {
                let valid: Vec<usize> =
                    crate::planner::valid_actions(&v.masks[i * 51..(i + 1) * 51]).collect();
                valid[rand::Rng::random_range(&mut rng, 0..valid.len())]
            })
            .collect();
        v.step(&actions);
        for (i, e) in singles.iter_mut().enumerate() {
            let s = e.step(actions[i]);
            assert_eq!(v.rewards[i], s.reward as f32);
            assert_eq!(v.terminated[i], s.terminated);
            if s.terminated || s.truncated {
                assert_eq!(&v.final_obs[i * 626..(i + 1) * 626], &e.observation()[..]);
                e.reset();
                finished += 1;
            }
            assert_eq!(&v.obs[i * 626..(i + 1) * 626], &e.observation()[..]);
            assert_eq!(&v.masks[i * 51..(i + 1) * 51], e.action_masks());
        }
    }
    assert!(finished > 4);
    assert_eq!(v.drain_finished().len(), finished);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// Invariants along random valid trajectories in every scenario (and with DR).
    #[test]
    fn random_trajectories_keep_the_invariants(seed in 0u64..1_000_000, scen in 0usize..4, policy_seed in 0u64..1000) {
        let cfg = match scen {
            3 => EnvConfig { randomize: true, ..Default::default() },
            s => EnvConfig::for_scenario(Scenario::ALL[s]),
        };
        let mut e = AdrEnv::new(cfg, seed).unwrap();
        let mut p = RandomValid::new(policy_seed);
        let dv_max = e.mission().dv_max_km_s;
        let duration = e.mission().duration_s;
        let mut steps = 0;
        let mut visited_before = [false; 50];
        while !e.is_done() {
            let Some(a) = p.act(&e) else { break };
            prop_assert!(e.action_masks()[a]);
            let mut clone = e.clone();
            let s = e.step(a);
            let s2 = clone.step(a);
            prop_assert_eq!(s, s2);
            prop_assert_eq!(clone.observation(), e.observation());
            prop_assert!(!s.info.invalid_action);
            steps += 1;
            prop_assert!(e.dv_rem_km_s() >= -1e-12);
            prop_assert!(e.t_s() <= duration + 1e-6);
            if a == 50 {
                prop_assert_eq!(e.dv_rem_km_s(), dv_max);
            }
            for (k, &was) in visited_before.iter().enumerate() {
                if was {
                    prop_assert!(e.visited()[k] && !e.action_masks()[k]);
                }
            }
            visited_before.copy_from_slice(e.visited());
            // the early-exit mask agrees with the full transfer table
            let tr = e.transfers();
            for (k, t) in tr.iter().enumerate().take(50) {
                prop_assert_eq!(e.action_masks()[k], !e.visited()[k] && t.feasible);
            }
            prop_assert_eq!(e.action_masks()[50], e.since_refuel() >= 1 && tr[50].feasible);
            prop_assert!(e.observation().iter().all(|v| v.is_finite()));
        }
        prop_assert!(steps <= 102);
        prop_assert!(!e.action_masks().iter().any(|&m| m) || e.visited_count() == 50);
    }

    /// Greedy heuristics also end within 102 steps and never take masked actions.
    #[test]
    fn greedy_episodes_end_within_the_cap(seed in 0u64..1_000_000, score in 0usize..3) {
        let mut e = env(seed);
        let sc = [Score::Dv, Score::Time, Score::Ratio][score];
        let out = run_episode(&mut e, &mut Greedy(sc), None);
        prop_assert!(!out.invalid_action);
        prop_assert!(out.steps <= 102);
        prop_assert!(e.is_done());
    }
}

/// The plain build of every AVX2 loop gives the same decisions and the same bits: greedy
/// episodes on fields of every scenario, with the AVX2 path (where the CPU has it) and then
/// with the plain path forced. `.ci/run` also runs the golden tests with `ADR_SIMD=plain`.
#[test]
fn plain_and_avx2_paths_agree_bit_for_bit() {
    let episodes = || {
        let mut out = Vec::new();
        for (k, sc) in Scenario::ALL.iter().enumerate() {
            for seed in 0..6u64 {
                let mut e =
                    AdrEnv::new(EnvConfig::for_scenario(*sc), 100 * k as u64 + seed).unwrap();
                let mut p = Greedy(Score::Ratio);
                let mut trace = Vec::new();
                run_episode(&mut e, &mut p, Some(&mut trace));
                let bits: Vec<u32> = e.observation().iter().map(|v| v.to_bits()).collect();
                out.push((format!("{trace:?}"), bits));
            }
        }
        out
    };
    let was_plain = crate::simd::plain_forced();
    crate::simd::force_plain(false);
    let fast = episodes();
    crate::simd::force_plain(true);
    assert_eq!(crate::simd::active_path(), "plain");
    let plain = episodes();
    crate::simd::force_plain(was_plain);
    assert_eq!(fast.len(), plain.len());
    for (i, (a, b)) in fast.iter().zip(&plain).enumerate() {
        assert_eq!(
            a, b,
            "episode {i} differs between the AVX2 and plain builds"
        );
    }
}
