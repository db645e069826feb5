//! Smoke runs of both binaries with tiny budgets in temp dirs, and their error messages.

use std::process::Command;

fn eval_bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_adr-eval"))
}

/// `adr-eval --planners greedy-ratio --scenarios SCENARIOS --cases CASES`, for more arguments.
fn greedy_eval(scenarios: &str, cases: &str) -> Command {
    let mut c = eval_bin();
    c.args([
        "--planners",
        "greedy-ratio",
        "--scenarios",
        scenarios,
        "--cases",
        cases,
    ]);
    c
}

fn train_bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_adr-train"))
}

#[test]
fn adr_eval_writes_table_csv_json_plots_and_trace() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("out");
    let trace = d.path().join("trace.csv");
    let o = eval_bin()
        .args([
            "--planners",
            "greedy-ratio,mcts",
            "--scenarios",
            "nominal,fuel",
            "--cases",
            "3",
            "--mcts-simulations",
            "20",
            "--seed",
            "5",
        ])
        .arg("--out")
        .arg(&out)
        .arg("--trace")
        .arg(&trace)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("| nominal | greedy-ratio | 3 |"),
        "{stdout}"
    );
    let cases = std::fs::read_to_string(out.join("cases.csv")).unwrap();
    assert_eq!(
        cases.lines().next().unwrap(),
        adr::eval::report::CASE_COLUMNS.join(",")
    );
    assert_eq!(cases.lines().count(), 1 + 2 * 2 * 3);
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(json["summary"].as_array().unwrap().len(), 4);
    assert!(json["summary"][0]["visits_mean"].as_f64().unwrap() > 5.0);
    let t = std::fs::read_to_string(&trace).unwrap();
    assert_eq!(
        t.lines().next().unwrap(),
        adr::eval::report::TRACE_COLUMNS.join(",")
    );
    for f in [
        "visits_nominal.png",
        "visits_fuel.svg",
        "seconds_per_case.png",
        "timeline_nominal_case-0000.png",
    ] {
        let p = out.join("plots").join(f);
        let bytes = std::fs::read(&p).unwrap();
        if f.ends_with(".png") {
            assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f}");
        } else {
            assert!(
                bytes.len() > 500 && String::from_utf8_lossy(&bytes).contains("<svg"),
                "{f}"
            );
        }
    }
}

#[test]
fn sharded_then_merged_equals_unsharded() {
    let d = tempfile::tempdir().unwrap();
    let run = |extra: &[&str], out: &str| {
        let o = eval_bin()
            .args([
                "--planners",
                "greedy-ratio,rollout",
                "--scenarios",
                "time,fuel",
                "--cases",
                "5",
                "--no-plots",
                "--out",
            ])
            .arg(d.path().join(out))
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    run(&[], "full");
    run(&["--shard", "0/2"], "s0");
    run(&["--shard", "1/2"], "s1");
    let o = eval_bin()
        .arg("merge")
        .arg(d.path().join("s1"))
        .arg(d.path().join("s0"))
        .arg("--no-plots")
        .arg("--out")
        .arg(d.path().join("merged"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // shards that are not one run, each once, are refused by name
    run(&["--shard", "1/2", "--seed", "1001"], "s1-other-seed");
    run(&["--shard", "1/3"], "s1-of-3");
    let o = greedy_eval("time,fuel", "5")
        .args(["--no-plots", "--shard", "1/2", "--out"])
        .arg(d.path().join("s1-one-planner"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (dirs, want) in [
        (&["s0", "s0"][..], "given twice"),
        (&["s0"][..], "shard 1/2 missing"),
        (&["s0", "s1-other-seed"][..], "seed"),
        (&["s0", "s1-of-3"][..], "shard count"),
        (&["s0", "s1-one-planner"][..], "planners"),
        (&["s0", "full"][..], "shard count"),
    ] {
        let o = eval_bin()
            .arg("merge")
            .args(dirs.iter().map(|x| d.path().join(x)))
            .arg("--no-plots")
            .arg("--out")
            .arg(d.path().join("refused"))
            .output()
            .unwrap();
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && e.contains(want), "{dirs:?}: {e}");
    }
    assert!(!d.path().join("refused/cases.csv").exists());
    let rec: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.path().join("merged/summary.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(
        rec["run"]["planners"],
        serde_json::json!(["greedy-ratio", "rollout"])
    );
    assert_eq!(rec["run"]["cases"], 5);
    assert!(rec["run"]["shard"].is_null());
    let strip = |dir: &str| {
        let mut r =
            adr::eval::report::read_cases_csv(&d.path().join(dir).join("cases.csv")).unwrap();
        for x in &mut r {
            x.seconds = 0.0;
        }
        r
    };
    let full = strip("full");
    assert_eq!(full.len(), 2 * 2 * 5);
    // shard 1 was given first: the merge still restores the unsharded order
    let merged = strip("merged");
    assert_eq!(
        merged
            .iter()
            .map(|r| (&r.scenario, &r.planner, r.case_index))
            .collect::<Vec<_>>(),
        full.iter()
            .map(|r| (&r.scenario, &r.planner, r.case_index))
            .collect::<Vec<_>>()
    );
    assert_eq!(merged, full);
    // whole runs: the same run split by scenario (one scenario each) and by planner (one
    // planner each), and one that covers only part of what another misses
    for (p, s, out) in [
        ("greedy-ratio,rollout", "time", "only-time"),
        ("greedy-ratio,rollout", "fuel", "only-fuel"),
        ("greedy-ratio", "time,fuel", "only-greedy"),
        ("rollout", "time,fuel", "only-rollout"),
        ("rollout", "time", "rollout-time"),
    ] {
        let o = eval_bin()
            .args(["--planners", p, "--scenarios", s])
            .args(["--cases", "5", "--no-plots", "--out"])
            .arg(d.path().join(out))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let merge = |dirs: &[&str], out: &str| {
        eval_bin()
            .arg("merge")
            .args(dirs.iter().map(|x| d.path().join(x)))
            .arg("--no-plots")
            .arg("--out")
            .arg(d.path().join(out))
            .output()
            .unwrap()
    };
    // split by scenario or by planner: merged, the same table
    for (dirs, out) in [
        (["only-time", "only-fuel"], "by-scenario"),
        (["only-greedy", "only-rollout"], "by-planner"),
    ] {
        let o = merge(&dirs, out);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(strip(out), full, "{dirs:?}");
    }
    // a planner on a scenario in two of them, or in none, is refused by name
    for (dirs, want) in [
        (
            ["full", "only-fuel"],
            "both have planner `greedy-ratio` on scenario fuel",
        ),
        (
            ["only-greedy", "rollout-time"],
            "no run has planner `rollout` on scenario fuel",
        ),
    ] {
        let o = merge(&dirs, "refused-2");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && e.contains(want), "{dirs:?}: {e}");
    }
}

#[test]
fn adr_eval_rejects_bad_input_clearly() {
    let cases: [(&[&str], &str); 5] = [
        (&["--planners", "nope"], "unknown planner `nope`"),
        (&["--scenarios", "mars"], "unknown scenario `mars`"),
        (&["--shard", "3/2"], "--shard 3/2"),
        (&["/definitely/missing/ckpt"], "no checkpoint"),
        (&["--fields", "/definitely/missing/dir"], "missing"),
    ];
    for (args, want) in cases {
        let o = eval_bin()
            .args(args)
            .args(["--cases", "1", "--no-plots", "--out", "/tmp/adr-eval-bad"])
            .output()
            .unwrap();
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(err.contains(want), "{args:?}: {err}");
    }
}

#[test]
fn adr_eval_on_csv_fields_names_cases_by_file() {
    let d = tempfile::tempdir().unwrap();
    let fields = d.path().join("fields");
    std::fs::create_dir_all(&fields).unwrap();
    let src = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/itest_seed1000_field.csv");
    std::fs::copy(&src, fields.join("alpha.csv")).unwrap();
    let o = eval_bin()
        .args([
            "--planners",
            "greedy-ratio",
            "--scenarios",
            "nominal",
            "--no-plots",
            "--out",
        ])
        .arg(d.path().join("o"))
        .arg("--fields")
        .arg(&fields)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let cases = std::fs::read_to_string(d.path().join("o/cases.csv")).unwrap();
    // the replay field gives the reference's 19 visits
    assert!(
        cases
            .lines()
            .nth(1)
            .unwrap()
            .starts_with("nominal,greedy-ratio,0,alpha,19,0,"),
        "{cases}"
    );
    std::fs::write(
        fields.join("broken.csv"),
        "index,altitude_km,inclination_deg,raan_deg,u0_deg\n0,750,x,0,0\n",
    )
    .unwrap();
    let o = eval_bin()
        .args(["--planners", "greedy-ratio", "--no-plots", "--out"])
        .arg(d.path().join("o2"))
        .arg("--fields")
        .arg(&fields)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("broken.csv") && err.contains("line 2"),
        "{err}"
    );
}

#[test]
fn adr_train_smoke_run_resume_and_eval_of_its_checkpoint() {
    let d = tempfile::tempdir().unwrap();
    let cfg = d.path().join("tiny.toml");
    let run_dir = d.path().join("run");
    std::fs::write(
        &cfg,
        format!(
            "total_steps = 256\nrun_dir = {:?}\neval_episodes = 2\ncheckpoint_every = 128\n[env]\nn_debris = 8\n[ppo]\nn_envs = 2\nn_steps = 64\nbatch_size = 32\nn_epochs = 1\n[policy]\nhidden = [16]\n",
            run_dir.display().to_string()
        ),
    )
    .unwrap();
    let o = train_bin()
        .arg("--config")
        .arg(&cfg)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(run_dir.join("latest/model.bpk").exists() && run_dir.join("config.toml").exists());
    let o = train_bin()
        .arg("--resume")
        .arg(&run_dir)
        .args(["--total-steps", "384", "--quiet"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("trained 384 steps"));
    let o = eval_bin()
        .arg(&run_dir)
        .args([
            "--label",
            "tiny",
            "--planners",
            "greedy-ratio",
            "--debris",
            "8",
            "--cases",
            "2",
            "--no-plots",
            "--out",
        ])
        .arg(d.path().join("e"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("| tiny |"));
    // an MLP checkpoint on another field size is refused with both sizes named
    let o = eval_bin()
        .arg(&run_dir)
        .args(["--debris", "20", "--cases", "1", "--no-plots", "--out"])
        .arg(d.path().join("e2"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("8 debris") && err.contains("20 debris"),
        "{err}"
    );
    // a bad config key names the key
    std::fs::write(&cfg, "[ppo]\nlearning_rat = 1.0\n").unwrap();
    let o = train_bin().arg("--config").arg(&cfg).output().unwrap();
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("learning_rat"));
}

/// Keys of `stated` whose value equals the default's.
fn restated_defaults(stated: &toml::Value, defaults: &toml::Value, at: &str) -> Vec<String> {
    let mut out = Vec::new();
    if let (Some(s), Some(d)) = (stated.as_table(), defaults.as_table()) {
        for (k, v) in s {
            let path = if at.is_empty() {
                k.clone()
            } else {
                format!("{at}.{k}")
            };
            match d.get(k) {
                Some(dv) if v.is_table() => out.extend(restated_defaults(v, dv, &path)),
                Some(dv)
                    if dv == v || (v.as_float().is_some() && v.as_float() == dv.as_float()) =>
                {
                    out.push(path)
                }
                _ => {}
            }
        }
    }
    out
}

#[test]
fn shipped_configs_parse_and_validate() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("configs");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let planners = p
            .file_stem()
            .is_some_and(|s| s.to_string_lossy().starts_with("planners"));
        if planners {
            // a planners file: every planner builds (checkpoints load, parameters are known)
            let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
            let mut reg =
                adr::agents::Registry::new(Default::default(), move |ck: &std::path::Path| {
                    adr::ppo::agent::checkpoint_net(&root.join(ck))
                });
            let specs = adr::agents::read_planners_file(&p).unwrap();
            assert!(!specs.is_empty());
            let labels: Vec<String> = specs
                .iter()
                .map(|s| reg.build(s).unwrap().label())
                .collect();
            for (i, l) in labels.iter().enumerate() {
                assert!(!labels[..i].contains(l), "{}: label {l} twice", p.display());
            }
        } else if p.extension().is_some_and(|x| x == "toml") {
            let text = std::fs::read_to_string(&p).unwrap();
            let c = adr::ppo::TrainConfig::from_toml(&text, &p).unwrap();
            // settings are written once: a shipped config states only what differs
            let defaults = toml::Value::try_from(adr::ppo::TrainConfig::default()).unwrap();
            let stated: toml::Value = text.parse::<toml::Table>().unwrap().into();
            let restated = restated_defaults(&stated, &defaults, "");
            assert!(
                restated.is_empty(),
                "{}: {restated:?} restate their defaults",
                p.display()
            );
            c.validate()
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            n += 1;
        }
    }
    assert!(n >= 4);
    let nominal = adr::ppo::TrainConfig::from_toml(
        &std::fs::read_to_string(dir.join("nominal.toml")).unwrap(),
        &dir,
    )
    .unwrap();
    assert_eq!(nominal.total_steps, 1_000_000);
    let rand = adr::ppo::TrainConfig::from_toml(
        &std::fs::read_to_string(dir.join("randomized.toml")).unwrap(),
        &dir,
    )
    .unwrap();
    assert!(rand.env.randomize && rand.total_steps == 5_500_000);
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let d = tempfile::tempdir().unwrap();
    let run = |threads: &str, out: &str| {
        let o = eval_bin()
            .args([
                "--planners",
                "greedy-ratio,mcts",
                "--scenarios",
                "fuel",
                "--cases",
                "4",
                "--mcts-simulations",
                "30",
                "--no-plots",
                "--threads",
                threads,
                "--out",
            ])
            .arg(d.path().join(out))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let mut r =
            adr::eval::report::read_cases_csv(&d.path().join(out).join("cases.csv")).unwrap();
        for x in &mut r {
            x.seconds = 0.0;
        }
        r
    };
    assert_eq!(run("1", "one"), run("2", "two"));
}

/// The committed results table is reproducible: the shipped checkpoints on the first cases, and
/// the MLP, greedy-ratio and the one-step rollout on all 100 cases of every scenario, give the
/// committed numbers (all but wall seconds) exactly. `.ci/run` runs this with the plain build
/// forced too, so both builds are held to every one of these golden cases.
#[test]
fn committed_results_reproduce() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let committed = adr::eval::report::read_cases_csv(&root.join("results/cases.csv")).unwrap();
    let d = tempfile::tempdir().unwrap();
    let run = |args: &[&str], out: &str| {
        let o = eval_bin()
            .current_dir(root)
            .args(args)
            .args(["--no-plots", "--out"])
            .arg(d.path().join(out))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        adr::eval::report::read_cases_csv(&d.path().join(out).join("cases.csv")).unwrap()
    };
    let mut fresh = run(
        &[
            "checkpoints/objectwise-nominal",
            "--planners",
            "greedy-ratio",
            "--scenarios",
            "nominal,fuel",
            "--cases",
            "3",
        ],
        "first",
    );
    assert_eq!(fresh.len(), 2 * 3 * 2);
    let all = run(
        &[
            "checkpoints/nominal",
            "--planners",
            "greedy-ratio,rollout",
            "--cases",
            "100",
        ],
        "all",
    );
    assert_eq!(all.len(), 3 * 3 * 100);
    fresh.extend(all);
    for r in &fresh {
        let c = committed
            .iter()
            .find(|c| {
                c.scenario == r.scenario && c.planner == r.planner && c.case_index == r.case_index
            })
            .unwrap_or_else(|| {
                panic!(
                    "no committed row for {} {} {}",
                    r.scenario, r.planner, r.case_index
                )
            });
        // decisions exactly; sums of Δv and time to rounding (libm and summation order)
        let mut a = r.clone();
        let mut b = c.clone();
        let close = |x: f64, y: f64| (x - y).abs() <= 1e-9 * y.abs().max(1.0);
        assert!(
            close(a.dv_used_m_s, b.dv_used_m_s) && close(a.time_used_h, b.time_used_h),
            "{} {} {}: Δv {} vs {}, time {} vs {}",
            r.scenario,
            r.planner,
            r.case_index,
            a.dv_used_m_s,
            b.dv_used_m_s,
            a.time_used_h,
            b.time_used_h
        );
        for x in [&mut a, &mut b] {
            x.seconds = 0.0;
            x.dv_used_m_s = 0.0;
            x.time_used_h = 0.0;
        }
        assert_eq!(a, b);
    }
}

/// The search planners through the registry: parameters in labels, a checkpoint-based rollout
/// never below the checkpoint alone on any case, a best-known file built from the outputs
/// (plans replayed) and the gap column it fills.
#[test]
fn search_planners_best_known_and_gap_column() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("o");
    let o = eval_bin()
        .current_dir(root)
        .args([
            "checkpoints/objectwise-randomized",
            "--planners",
            "greedy-ratio,beam:width=2,top_k=4,policy-rollout:policy=checkpoints/objectwise-randomized,top_k=4",
            "--scenarios",
            "time,fuel",
            "--cases",
            "3",
            "--no-plots",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = adr::eval::report::read_cases_csv(&out.join("cases.csv")).unwrap();
    let of = |p: &str| -> Vec<&adr::eval::CaseResult> {
        rows.iter().filter(|r| r.planner == p).collect()
    };
    let base = of("objectwise-randomized");
    let roll = of("policy-rollout:top_k=4,policy=objectwise-randomized");
    assert_eq!(
        (base.len(), roll.len(), of("beam:width=2,top_k=4").len()),
        (6, 6, 6)
    );
    for (b, r) in base.iter().zip(&roll) {
        assert!(
            r.reward >= b.reward - 1e-9,
            "{} {}: rollout {} < policy {}",
            r.scenario,
            r.case,
            r.reward,
            b.reward
        );
    }
    // `adr-eval best-known` over the run's outputs, with `extra` arguments, into `file`
    let best_known = |file: &std::path::Path, extra: &[&str]| {
        let o = eval_bin()
            .args(["best-known", "--seed", "1000"])
            .args(extra)
            .arg("--out")
            .arg(file)
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        adr::eval::best::read_csv(file).unwrap()
    };
    let best = d.path().join("best_known.csv");
    let b = best_known(&best, &[]);
    assert_eq!(b.len(), 6);
    for r in &rows {
        let k = b
            .iter()
            .find(|k| k.scenario == r.scenario && k.case_index == r.case_index)
            .unwrap();
        assert!(k.visits >= r.visits);
    }
    // polished by local search: no case loses a visit or reward, changed rows say so (the
    // command replays every plan before it writes)
    let p_path = d.path().join("best_polished.csv");
    let p = best_known(&p_path, &["--polish", "20000"]);
    assert_eq!(p.len(), b.len());
    for (q, k) in p.iter().zip(&b) {
        assert_eq!((&q.scenario, q.case_index), (&k.scenario, k.case_index));
        assert!(
            q.visits >= k.visits && q.reward >= k.reward - 1e-9,
            "{q:?} vs {k:?}"
        );
        if q.plan != k.plan {
            assert!(q.reward > k.reward);
            assert_eq!(q.planner, format!("{} + polish=20000", k.planner));
        }
    }
    // rebuilt beside the polished file (`--include`): its better plans are kept, so the result
    // equals it; an included file of other fields is refused, naming it
    let i = best_known(
        &d.path().join("best_included.csv"),
        &["--include", p_path.to_str().unwrap()],
    );
    assert_eq!(i, p);
    let mut other = p.clone();
    other[0].seed = 7;
    let bad = d.path().join("best_other.csv");
    adr::eval::best::write_csv(&bad, &other).unwrap();
    let o = eval_bin()
        .args(["best-known", "--seed", "1000", "--include"])
        .arg(&bad)
        .arg("--out")
        .arg(d.path().join("never.csv"))
        .arg(&out)
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("best_other.csv") && e.contains("seed 7"), "{e}");
    assert!(!d.path().join("never.csv").exists());
    // the gap column: greedy-ratio's gap is its mean shortfall against those best plans
    let o = greedy_eval("time,fuel", "3")
        .args(["--no-plots", "--best-known"])
        .arg(&best)
        .arg("--out")
        .arg(d.path().join("g"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.path().join("g/summary.json")).unwrap())
            .unwrap();
    let greedy = of("greedy-ratio");
    for (i, sc) in ["time", "fuel"].iter().enumerate() {
        let want: f64 = greedy
            .iter()
            .filter(|r| r.scenario == *sc)
            .map(|r| {
                let k = b
                    .iter()
                    .find(|k| k.scenario == r.scenario && k.case_index == r.case_index)
                    .unwrap();
                (k.visits - r.visits) as f64
            })
            .sum::<f64>()
            / 3.0;
        let got = s["summary"][i]["gap_visits"].as_f64().unwrap();
        assert!((got - want).abs() < 1e-12, "{sc}: gap {got} vs {want}");
    }
    // a best-known file of other cases is refused
    let o = greedy_eval("time", "3")
        .args(["--seed", "7", "--no-plots", "--best-known"])
        .arg(&best)
        .arg("--out")
        .arg(d.path().join("h"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("seed 1000"));
}

/// A reader that goes away (`adr-eval … | head -1`) ends the program quietly with status 0,
/// not with a panic about a broken pipe.
#[test]
fn a_closed_stdout_pipe_ends_the_program_quietly() {
    let d = tempfile::tempdir().unwrap();
    let mut child = greedy_eval("time", "2")
        .args(["--no-plots", "--out"])
        .arg(d.path())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take()); // gone before the table is printed
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{:?}: {err}", o.status);
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn registry_errors_and_duplicate_labels_are_refused() {
    let d = tempfile::tempdir().unwrap();
    for (planners, needle) in [
        ("beam:widht=3", "beam.widht"),
        ("puct:sims=many", "puct.sims"),
        (
            "greedy-ratio,greedy-ratio",
            "two planners are labelled `greedy-ratio`",
        ),
        ("beam,beam:width=16", "labelled `beam`"),
    ] {
        let o = eval_bin()
            .args([
                "--planners",
                planners,
                "--cases",
                "1",
                "--no-plots",
                "--out",
            ])
            .arg(d.path())
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{planners}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(needle), "{planners}: {e}");
    }
}

#[test]
fn bad_threads_and_output_paths_fail_before_any_case_runs() {
    let d = tempfile::tempdir().unwrap();
    let file = d.path().join("a-file");
    std::fs::write(&file, "x").unwrap();
    let cases: [(Vec<std::ffi::OsString>, &str); 3] = [
        (
            vec![
                "--threads".into(),
                "100000".into(),
                "--out".into(),
                d.path().join("o").into(),
            ],
            "--threads 100000",
        ),
        (vec!["--out".into(), file.clone().into()], "not a directory"),
        (
            vec![
                "--out".into(),
                d.path().join("o").into(),
                "--trace".into(),
                d.path().into(),
            ],
            "is a directory",
        ),
    ];
    for (args, needle) in cases {
        // 1000 MCTS cases would take minutes: the error must come before any of them
        let o = eval_bin()
            .args(["--planners", "mcts", "--cases", "1000", "--no-plots"])
            .args(&args)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{needle}");
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(e.contains(needle), "{needle}: {e}");
        assert!(
            !d.path().join("o/table.md").exists(),
            "{needle}: outputs were written"
        );
    }
}

/// Outside the repository root, the study's default comparison still finds the shipped
/// checkpoints (in the source tree the binary was built from) instead of dropping their rows,
/// and `adr-train --randomize` alone trains configs/randomized.toml.
#[test]
fn defaults_work_outside_the_repository_root() {
    let d = tempfile::tempdir().unwrap();
    let o = eval_bin()
        .current_dir(d.path())
        .args([
            "--cases",
            "1",
            "--scenarios",
            "time",
            "--mcts-simulations",
            "10",
        ])
        .args(["--no-plots", "--out", "out"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    for row in ["| nominal |", "| randomized |", "| greedy-ratio |"] {
        assert!(table.contains(row), "{row} missing:\n{table}");
    }
    let o = train_bin()
        .current_dir(d.path())
        .args(["--randomize", "--print-config"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let printed = String::from_utf8_lossy(&o.stdout);
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let shipped = adr::ppo::TrainConfig::from_toml(
        &std::fs::read_to_string(root.join("configs/randomized.toml")).unwrap(),
        root,
    )
    .unwrap();
    let got = adr::ppo::TrainConfig::from_toml(&printed, d.path()).unwrap();
    assert_eq!(got, shipped);
}

/// A shipped checkpoint is found by its bare name, as the tables label it, from any directory:
/// as a positional checkpoint and as a planner's `policy=`, so a row's label pasted back into
/// `--planners` runs the same planner; a bare name that is not shipped is refused, naming both
/// places looked in.
#[test]
fn shipped_checkpoints_are_found_by_their_bare_names() {
    let d = tempfile::tempdir().unwrap();
    let o = eval_bin()
        .current_dir(d.path())
        .args(["objectwise-nominal", "--planners"])
        .arg("policy-rollout:policy=objectwise-randomized,top_k=2")
        .args([
            "--cases",
            "1",
            "--scenarios",
            "time",
            "--no-plots",
            "--out",
            "out",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let table = String::from_utf8_lossy(&o.stdout);
    for row in [
        "| time | objectwise-nominal |",
        "| time | policy-rollout:top_k=2,policy=objectwise-randomized |",
    ] {
        assert!(table.contains(row), "{row} missing:\n{table}");
    }
    let o = eval_bin()
        .current_dir(d.path())
        .args(["--planners", "puct:policy=no-such-policy"])
        .args(["--cases", "1", "--no-plots", "--out", "out2"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    let built = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("checkpoints/no-such-policy");
    for needle in [
        "puct.policy",
        "checkpoints/no-such-policy nor",
        &built.display().to_string(),
    ] {
        assert!(e.contains(needle), "{needle}: {e}");
    }
    assert!(
        !d.path().join("out2/table.md").exists(),
        "outputs were written"
    );
}

/// A kickstarted run records the SHA-256 of its expert's checkpoint weights in its config.toml,
/// and a config pinning other weights is refused, naming the setting.
#[test]
fn adr_train_records_and_checks_the_kickstart_experts_weights() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let d = tempfile::tempdir().unwrap();
    let ck = "checkpoints/objectwise-randomized";
    let config = |run: &str, pin: &str| {
        let path = d.path().join(format!("{run}.toml"));
        std::fs::write(
            &path,
            format!(
                "seed = 1\ntotal_steps = 64\nrun_dir = {:?}\neval_every = 0\neval_episodes = 1\n\
                 [policy]\nkind = \"objectwise\"\n[ppo]\nn_envs = 2\nn_steps = 32\nbatch_size = 64\n\
                 n_epochs = 1\n[kickstart]\nexpert = \"policy-rollout:top_k=2,policy={ck}\"\n{pin}",
                d.path().join(run)
            ),
        )
        .unwrap();
        path
    };
    let o = train_bin()
        .current_dir(root)
        .arg("--config")
        .arg(config("fresh", ""))
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let recorded = adr::ppo::train::read_run_config(&d.path().join("fresh")).unwrap();
    let want = adr::ppo::checkpoint::read_meta(&root.join(ck))
        .unwrap()
        .model_sha256;
    assert!(!want.is_empty());
    assert_eq!(
        recorded.kickstart.unwrap().expert_sha256.as_deref(),
        Some(want.as_str())
    );
    let o = train_bin()
        .current_dir(root)
        .arg("--config")
        .arg(config(
            "pinned",
            &format!("expert_sha256 = \"{}\"\n", "0".repeat(64)),
        ))
        .arg("--quiet")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("kickstart.expert_sha256") && err.contains(&want),
        "{err}"
    );
    assert!(
        !d.path().join("pinned").exists(),
        "a refused run writes nothing"
    );

    // a run whose expert's weights changed since it started is not resumed
    let copy = d.path().join("expert");
    std::fs::create_dir(&copy).unwrap();
    for f in ["meta.json", "model.bpk"] {
        std::fs::copy(root.join(ck).join(f), copy.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(config("moved", "")).unwrap();
    let path = d.path().join("moved.toml");
    std::fs::write(&path, text.replace(ck, copy.to_str().unwrap())).unwrap();
    let o = train_bin()
        .arg("--config")
        .arg(&path)
        .arg("--quiet")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let resume = || {
        train_bin()
            .arg("--resume")
            .arg(d.path().join("moved"))
            .args(["--total-steps", "128", "--quiet"])
            .output()
            .unwrap()
    };
    let meta = std::fs::read_to_string(copy.join("meta.json")).unwrap();
    std::fs::write(copy.join("meta.json"), meta.replace(&want, &"1".repeat(64))).unwrap();
    let o = resume();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("kickstart.expert_sha256") && err.contains("was started"),
        "{err}"
    );
    // the same weights again: the run resumes
    std::fs::write(copy.join("meta.json"), meta).unwrap();
    let o = resume();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
