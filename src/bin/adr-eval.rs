//! `adr-eval`: compare planners and checkpoints on identical debris fields.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};

use adr::eval::{self, report};

#[derive(Parser, Debug)]
#[command(
    name = "adr-eval",
    version,
    about = "Evaluate ADR planners and PPO checkpoints on identical test cases"
)]
#[command(args_conflicts_with_subcommands = true)]
struct Cli {
    #[command(subcommand)]
    cmd: Option<Cmd>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Combine the outputs of `--shard` runs, or of whole runs of different scenarios or
    /// planners, into one table, CSV, JSON and plots.
    Merge {
        /// Output directories of the shards (or of runs split by scenario or planner).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Where to write the merged outputs.
        #[arg(long, default_value = "adr-eval-out")]
        out: PathBuf,
        /// Skip the plots.
        #[arg(long)]
        no_plots: bool,
        /// Best-known plans (`adr-eval best-known`) for the table's gap column.
        #[arg(long)]
        best_known: Option<PathBuf>,
    },
    /// Plot the learning curves (mean debris visited vs steps) of training runs.
    Curves(CurveArgs),
    /// Build a best-known plans file from evaluation outputs: per case, the plan with the most
    /// visits over every planner of the given directories (each plan is checked by replaying it).
    BestKnown {
        /// Output directories of evaluations (`cases.csv` of generated cases).
        #[arg(required = true)]
        dirs: Vec<PathBuf>,
        /// Base seed of those cases.
        #[arg(long, default_value_t = 1000)]
        seed: u64,
        /// Number of debris of those cases.
        #[arg(long, default_value_t = 50)]
        debris: usize,
        /// The file to write.
        #[arg(long, default_value = "results/best_known.csv")]
        out: PathBuf,
        /// An earlier best-known file whose better plans join the candidates (repeatable; the
        /// rebuilt file is then never below it). It may be `--out` itself.
        #[arg(long)]
        include: Vec<PathBuf>,
        /// Then improve each case's plan by local search with this many replayed plans (the
        /// `polish` of `beam`; about 4 µs each), on all cores.
        #[arg(long, default_value_t = 0)]
        polish: usize,
    },
}

#[derive(Args, Debug)]
struct CurveArgs {
    /// Training run directories (or shipped checkpoint directories) holding metrics.csv.
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "adr-eval-out")]
    out: PathBuf,
    /// File stem of the figure.
    #[arg(long, default_value = "learning_curves")]
    name: String,
}

#[derive(Args, Debug)]
struct RunArgs {
    /// PPO checkpoint directories (run directories, or the bare name of a shipped checkpoint:
    /// objectwise-randomized) to evaluate. With neither
    /// checkpoints nor --planners, runs the study's comparison: the shipped checkpoints/nominal and
    /// checkpoints/randomized, mcts, greedy-ratio and rollout.
    checkpoints: Vec<PathBuf>,
    /// Planners, comma-separated, each NAME[:KEY=VALUE[,KEY=VALUE...]]; an item KEY=VALUE
    /// belongs to the planner before it, e.g. `greedy-ratio,beam:width=64,top_k=8`. Names:
    /// greedy-ratio, greedy-dv, greedy-time, greedy-dv-naive, random, rollout, mcts, mcts-greedy,
    /// mcts-minmax, mcts-greedy-minmax, beam, policy-rollout, puct, gumbel (parameters: README).
    #[arg(long, value_delimiter = ',')]
    planners: Vec<String>,
    /// A TOML file of planners: `[[planner]]` tables with `name` and parameters.
    #[arg(long)]
    planners_file: Option<PathBuf>,
    /// Best-known plans (`adr-eval best-known`): adds the table's "gap to best known" column.
    #[arg(long)]
    best_known: Option<PathBuf>,
    /// Comma-separated scenarios: nominal, time, fuel.
    #[arg(long, value_delimiter = ',', default_value = "nominal,time,fuel")]
    scenarios: Vec<String>,
    /// Generated test cases per scenario.
    #[arg(long, default_value_t = 100)]
    cases: usize,
    /// Base seed: case k uses the field of seed `seed + k`.
    #[arg(long, default_value_t = 1000)]
    seed: u64,
    /// Evaluate on the debris-field CSVs of this directory (one case per file) instead.
    #[arg(long)]
    fields: Option<PathBuf>,
    /// Number of debris of generated fields.
    #[arg(long)]
    debris: Option<usize>,
    /// Evaluate only shard I of N (0-based), e.g. `--shard $SLURM_ARRAY_TASK_ID/8`.
    #[arg(long)]
    shard: Option<String>,
    /// Labels for the checkpoints, in order (default: the run directory's name).
    #[arg(long, value_delimiter = ',')]
    label: Vec<String>,
    /// Write every step of every episode to this CSV.
    #[arg(long)]
    trace: Option<PathBuf>,
    /// Output directory for table.md, cases.csv, summary.json and plots.
    #[arg(long, default_value = "adr-eval-out")]
    out: PathBuf,
    /// MCTS simulations per decision.
    #[arg(long, default_value_t = 200)]
    mcts_simulations: usize,
    /// Worker threads (default: all cores).
    #[arg(long)]
    threads: Option<usize>,
    /// Skip the plots.
    #[arg(long)]
    no_plots: bool,
}

/// The shipped checkpoints `names`, looked up in [`adr::shipped_locations`] (`./checkpoints`,
/// then the source tree this binary was built from), so the study's default comparison runs
/// from any directory on the machine that built it.
///
/// # Errors
/// When a checkpoint is in neither place, naming both.
fn shipped_checkpoints(names: &[&str]) -> Result<Vec<PathBuf>> {
    names
        .iter()
        .map(|n| {
            let places = adr::shipped_locations(&Path::new("checkpoints").join(n));
            places
                .iter()
                .find(|p| p.join("meta.json").is_file())
                .cloned()
                .ok_or_else(|| {
                    anyhow::anyhow!(
                        "the study's default comparison needs the shipped checkpoint `{n}`, \
                         found neither in {} nor in {}; run from the repository root, or name \
                         the planners and checkpoints to compare",
                        places[0].display(),
                        places[1].display()
                    )
                })
        })
        .collect()
}

fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let (i, n) = s
        .split_once('/')
        .with_context(|| format!("--shard {s}: expected I/N, e.g. 0/4"))?;
    let i: usize = i
        .trim()
        .parse()
        .with_context(|| format!("--shard {s}: I is not a number"))?;
    let n: usize = n
        .trim()
        .parse()
        .with_context(|| format!("--shard {s}: N is not a number"))?;
    if n == 0 || i >= n {
        bail!("--shard {s}: need 0 <= I < N (I is 0-based)");
    }
    Ok((i, n))
}

fn read_best(path: &std::path::Path) -> Result<Vec<eval::best::BestKnown>> {
    eval::best::read_csv(path).with_context(|| format!("reading --best-known {}", path.display()))
}

fn write_outputs(
    out: &std::path::Path,
    results: &[eval::CaseResult],
    seed: u64,
    cases: usize,
    run: Option<report::RunRecord>,
    plots: bool,
    best: Option<&[eval::best::BestKnown]>,
) -> Result<String> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut summary = eval::summarize(results);
    let mut table = String::new();
    if let Some(b) = best {
        let beaten = eval::best::fill_gaps(&mut summary, results, b);
        if beaten > 0 {
            table = format!(
                "NOTE: {beaten} results beat their best-known plan; rebuild it with `adr-eval best-known`.\n\n"
            );
        }
    }
    table.insert_str(0, &eval::format_table(&summary));
    adr::error::write_atomic(&out.join("table.md"), table.as_bytes())
        .context("writing table.md")?;
    report::write_cases_csv(&out.join("cases.csv"), results).context("writing cases.csv")?;
    report::write_summary_json(
        &out.join("summary.json"),
        &report::SummaryFile {
            seed,
            cases,
            run,
            summary: summary.clone(),
        },
    )
    .context("writing summary.json")?;
    if plots {
        eval::plot::write_all(out, results).context("writing plots")?;
        eval::plot::write_quality_vs_compute(out, &summary).context("writing plots")?;
    }
    Ok(table)
}

/// Fail before any case runs if an output path cannot be written: `--out` must be (or become) a
/// writable directory, `--trace` must not be a directory and its directory must exist.
fn check_outputs(out: &std::path::Path, trace: Option<&std::path::Path>) -> Result<()> {
    if out.exists() && !out.is_dir() {
        bail!("--out {}: exists and is not a directory", out.display());
    }
    std::fs::create_dir_all(out)
        .with_context(|| format!("--out {}: cannot create it", out.display()))?;
    let probe = out.join(format!(".adr-eval-probe-{}", std::process::id()));
    std::fs::write(&probe, b"")
        .with_context(|| format!("--out {}: not writable", out.display()))?;
    let _ = std::fs::remove_file(&probe);
    if let Some(t) = trace {
        if t.is_dir() {
            bail!("--trace {}: is a directory; give a file name", t.display());
        }
        let dir = t
            .parent()
            .filter(|p| !p.as_os_str().is_empty())
            .unwrap_or(std::path::Path::new("."));
        if !dir.is_dir() {
            bail!(
                "--trace {}: directory {} does not exist",
                t.display(),
                dir.display()
            );
        }
    }
    Ok(())
}

fn run(args: RunArgs) -> Result<()> {
    if let Some(t) = args.threads {
        let max = std::thread::available_parallelism().map_or(1, |n| n.get()) * 4;
        if t == 0 || t > max {
            bail!(
                "--threads {t}: must lie in 1..={max} (4 × this machine's available parallelism)"
            );
        }
    }
    check_outputs(&args.out, args.trace.as_deref())?;
    if let Some(t) = args.threads {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build_global()
            .context("--threads")?;
    }
    let mut env = adr::env::EnvConfig::default();
    if let Some(n) = args.debris {
        env.n_debris = n;
    }
    env.validate("--debris ").context("environment")?;
    let scenarios = args
        .scenarios
        .iter()
        .map(|s| adr::env::Scenario::parse(s))
        .collect::<adr::Result<Vec<_>>>()?;
    let mut cases = match &args.fields {
        Some(dir) => eval::csv_cases(dir, args.seed, env.re_km)
            .with_context(|| format!("reading --fields {}", dir.display()))?,
        None => eval::generated_cases(args.cases, args.seed),
    };
    let total_cases = cases.len();
    let mut shard_of = None;
    if let Some(s) = &args.shard {
        let (i, n) = parse_shard(s)?;
        cases = eval::shard(cases, i, n)?;
        shard_of = Some([i, n]);
    }
    let mcts = adr::mcts::MctsConfig {
        simulations: args.mcts_simulations,
        ..Default::default()
    };
    mcts.validate()?;
    let mut planners: Vec<Box<dyn eval::PlannerFactory>> = Vec::new();
    let study_default = args.planners.is_empty() && args.checkpoints.is_empty();
    let mut checkpoints = args.checkpoints.clone();
    if study_default {
        // the study's comparison: the shipped policies, MCTS and the two heuristics
        checkpoints = shipped_checkpoints(&["nominal", "randomized"])?;
    }
    for (i, ck) in checkpoints.iter().enumerate() {
        planners.push(
            adr::ppo::agent::checkpoint_planner(ck, args.label.get(i).cloned())
                .with_context(|| {
                    let s = ck.to_string_lossy();
                    let hint = if s.contains(':') || s.contains('=') {
                        " (a planner spec? planners go after --planners, separated by commas: --planners a,b:k=v,c)"
                    } else {
                        ""
                    };
                    format!("loading checkpoint {}{hint}", ck.display())
                })?,
        );
    }
    let mut specs = if study_default {
        adr::agents::parse_planners(&["mcts", "greedy-ratio", "rollout"])?
    } else {
        adr::agents::parse_planners(&args.planners)?
    };
    if let Some(f) = &args.planners_file {
        specs.extend(adr::agents::read_planners_file(f)?);
    }
    let mut registry = adr::agents::Registry::new(mcts, adr::ppo::agent::checkpoint_net);
    for spec in &specs {
        planners.push(registry.build(spec)?);
    }
    let labels = adr::agents::unique_labels(&planners)?;
    let best = args.best_known.as_deref().map(read_best).transpose()?;
    if let Some(b) = &best {
        for sc in &scenarios {
            for c in &cases {
                if let Some(row) = b
                    .iter()
                    .find(|r| r.scenario == sc.name() && r.case_index == c.index)
                    && (row.seed != c.seed || row.debris != env.n_debris || c.field.is_some())
                {
                    bail!(
                        "--best-known: its {} case {} was made for the field of seed {}; this run's case {} is {}",
                        row.scenario,
                        row.case_index,
                        row.seed,
                        c.index,
                        if c.field.is_some() {
                            "a CSV field".to_string()
                        } else {
                            format!("seed {}", c.seed)
                        }
                    );
                }
            }
        }
    }
    let spec = eval::EvalSpec {
        env,
        scenarios,
        cases,
        trace: args.trace.is_some(),
    };
    let jobs = (spec.scenarios.len() * spec.cases.len() * planners.len()) as u64;
    let bar = indicatif::ProgressBar::new(jobs);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} cases [{elapsed_precise} < {eta_precise}]",
        )
        .expect("template"),
    );
    let ev = eval::evaluate(&spec, &planners, &|| bar.inc(1))?;
    bar.finish_and_clear();
    let record = report::RunRecord {
        version: env!("CARGO_PKG_VERSION").into(),
        planners: labels,
        scenarios: spec
            .scenarios
            .iter()
            .map(|s| s.name().to_string())
            .collect(),
        seed: args.seed,
        cases: total_cases,
        debris: spec.env.n_debris,
        fields: args
            .fields
            .as_ref()
            .map_or("generated".into(), |f| f.display().to_string()),
        shard: shard_of,
    };
    let table = write_outputs(
        &args.out,
        &ev.results,
        args.seed,
        total_cases,
        Some(record),
        !args.no_plots,
        best.as_deref(),
    )?;
    if let Some(t) = &args.trace {
        report::write_trace_csv(t, &ev.traces)
            .with_context(|| format!("writing trace {}", t.display()))?;
        if !args.no_plots {
            eval::plot::write_timelines(&args.out, &ev.traces).context("writing timeline plots")?;
        }
    }
    adr::outln!("{table}");
    adr::outln!(
        "wrote {}/table.md, cases.csv, summary.json{}",
        args.out.display(),
        if args.no_plots { "" } else { " and plots" }
    );
    Ok(())
}

fn merge(
    dirs: &[PathBuf],
    out: &std::path::Path,
    plots: bool,
    best: Option<&std::path::Path>,
) -> Result<()> {
    let mut all = Vec::new();
    let mut meta: Option<report::SummaryFile> = None;
    let mut records = Vec::new();
    for d in dirs {
        let p = d.join("cases.csv");
        all.extend(report::read_cases_csv(&p).with_context(|| format!("reading {}", p.display()))?);
        let j = d.join("summary.json");
        let s: report::SummaryFile = serde_json::from_str(
            &std::fs::read_to_string(&j).with_context(|| format!("reading {}", j.display()))?,
        )
        .with_context(|| format!("parsing {}", j.display()))?;
        records.push((d.clone(), s.run.clone()));
        meta.get_or_insert(s);
    }
    let record = report::check_shards(&records)?;
    let meta = meta.context("no shard directories given")?;
    let merged = eval::merge_results(all);
    let best = best.map(read_best).transpose()?;
    let table = write_outputs(
        out,
        &merged,
        meta.seed,
        meta.cases,
        record,
        plots,
        best.as_deref(),
    )?;
    adr::outln!("{table}");
    Ok(())
}

fn best_known(
    dirs: &[PathBuf],
    include: &[PathBuf],
    seed: u64,
    debris: usize,
    out: &std::path::Path,
    polish: usize,
) -> Result<()> {
    let mut all = Vec::new();
    for d in dirs {
        let p = d.join("cases.csv");
        all.extend(report::read_cases_csv(&p).with_context(|| format!("reading {}", p.display()))?);
    }
    let mut rows = eval::best::best_of(&all, |k| adr::env::case_seed(seed, k as u64), debris);
    for f in include {
        let earlier = read_best(f)?;
        rows = eval::best::include(rows, earlier, f)?;
    }
    let env = adr::env::EnvConfig::default();
    if polish > 0 {
        let bar = indicatif::ProgressBar::new(rows.len() as u64);
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:40} {pos}/{len} plans polished [{elapsed_precise} < {eta_precise}]",
            )
            .expect("template"),
        );
        let improve = |e: &adr::env::AdrEnv, actions: Vec<usize>, reward: f64, seed: u64| {
            let cfg = adr::search::local::LocalConfig {
                evals: polish,
                seed,
                ..Default::default()
            };
            let (p, _) =
                adr::search::local::improve(e, adr::search::Plan { actions, reward }, &cfg);
            bar.inc(1);
            (p.actions, p.reward)
        };
        let how = format!("polish={polish}");
        let n =
            eval::best::polish(&mut rows, &env, &how, &improve).context("polishing the plans")?;
        bar.finish_and_clear();
        adr::outln!("local search improved {n} of {} plans", rows.len());
    }
    eval::best::verify(&rows, &env).context("checking the plans by replay")?;
    eval::best::write_csv(out, &rows).with_context(|| format!("writing {}", out.display()))?;
    for s in report::first_seen(rows.iter().map(|r| r.scenario.as_str())) {
        let cell: Vec<_> = rows.iter().filter(|r| r.scenario == s).collect();
        let mean = cell.iter().map(|r| r.visits as f64).sum::<f64>() / cell.len() as f64;
        adr::outln!(
            "{s}: {} cases, best-known mean {mean:.2} visits",
            cell.len()
        );
    }
    adr::outln!("wrote {} (every plan replayed and checked)", out.display());
    Ok(())
}

fn curves(c: &CurveArgs) -> Result<()> {
    let mut all = Vec::new();
    for r in &c.runs {
        let label = r
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        all.extend(
            eval::plot::read_curves(&r.join("metrics.csv"), &label)
                .with_context(|| format!("reading {}", r.display()))?,
        );
    }
    eval::plot::write_learning_curves(&c.out, &c.name, &all)?;
    adr::outln!("wrote {}/{}.png and .svg", c.out.display(), c.name);
    Ok(())
}

fn main() {
    let cli = Cli::parse();
    let r = match cli.cmd {
        Some(Cmd::Merge {
            dirs,
            out,
            no_plots,
            best_known,
        }) => merge(&dirs, &out, !no_plots, best_known.as_deref()),
        Some(Cmd::BestKnown {
            dirs,
            seed,
            debris,
            out,
            include,
            polish,
        }) => best_known(&dirs, &include, seed, debris, &out, polish),
        Some(Cmd::Curves(c)) => curves(&c),
        None => run(cli.run),
    };
    if let Err(e) = r {
        eprintln!("adr-eval: error: {e:#}");
        std::process::exit(2);
    }
}
