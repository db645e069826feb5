//! Spec §7.4: greedy-ratio on `itest_seed1000_field.csv` reproduces the reference trace.

use std::path::Path;

use adr::baselines::{Greedy, Score};
use adr::env::{AdrEnv, DebrisField, EnvConfig, Scenario};
use adr::planner::run_episode;

fn data(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

#[test]
fn greedy_ratio_replays_the_reference_trace() {
    let cfg = EnvConfig::for_scenario(Scenario::Nominal);
    let field = DebrisField::read_csv(&data("itest_seed1000_field.csv"), cfg.re_km).unwrap();
    assert_eq!(field.len(), 50);
    let mut env = AdrEnv::new(cfg.clone(), 0).unwrap();
    env.reset_with(&field, cfg.mission());
    let mut trace = Vec::new();
    let out = run_episode(&mut env, &mut Greedy(Score::Ratio), Some(&mut trace));

    let mut rdr = csv::Reader::from_path(data("itest_seed1000_greedy_ratio_trace.csv")).unwrap();
    let rows: Vec<csv::StringRecord> = rdr.records().map(|r| r.unwrap()).collect();
    assert_eq!(trace.len(), rows.len(), "number of steps");
    let rel = |a: f64, b: f64| (a - b).abs() / b.abs().max(1e-12);
    for (s, r) in trace.iter().zip(&rows) {
        let f = |i: usize| r[i].parse::<f64>().unwrap();
        assert_eq!(
            s.action,
            r[1].parse::<usize>().unwrap(),
            "action at step {}",
            s.step
        );
        assert!(
            rel(s.dv_m_s, f(2)) < 1e-6,
            "dv at step {}: {} vs {}",
            s.step,
            s.dv_m_s,
            f(2)
        );
        assert!(
            rel(s.dt_s, f(3)) < 1e-6,
            "dt at step {}: {} vs {}",
            s.step,
            s.dt_s,
            f(3)
        );
        assert!(rel(s.t_s, f(4)) < 1e-6, "t at step {}", s.step);
        assert!(
            rel(s.dv_left_m_s, f(5)) < 1e-6,
            "dv left at step {}",
            s.step
        );
        assert!((s.h_coe_km - f(6)).abs() < 1e-6, "h_coe at step {}", s.step);
        assert_eq!(
            s.plane_mode.as_str(),
            &r[7],
            "plane mode at step {}",
            s.step
        );
        assert_eq!(s.reward, f(8));
    }
    assert_eq!(out.visits, 19);
    assert_eq!(out.refuels, 0);
    assert!((env.t_s() / 3600.0 - 161.822).abs() < 5e-4);
    // first steps as quoted in the spec
    assert_eq!(trace[0].action, 28);
    assert!((trace[0].dv_m_s - 66.039754).abs() < 5e-6 && (trace[0].dt_s - 46637.497).abs() < 5e-4);
    assert_eq!((trace[1].action, trace[2].action), (40, 7));
}
