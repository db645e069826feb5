//! Run directories through the real `adr-train` binary: refused mixes (a second trainer, a fresh
//! run over an old one, a resume that would change the run), SIGTERM, and SIGKILL at random
//! points followed by resumes that end equal to an uninterrupted run.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};

fn train_bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_adr-train"))
}

/// A tiny config writing into `run_dir`: `iters` iterations of 128 steps, `latest` every second
/// iteration (so a kill leaves metrics rows past the checkpoint), evaluated every third.
fn tiny_config(dir: &Path, run_dir: &Path, iters: u64) -> PathBuf {
    let cfg = dir.join("tiny.toml");
    std::fs::write(
        &cfg,
        format!(
            "total_steps = {}\nrun_dir = {:?}\neval_episodes = 2\ncheckpoint_every = 256\n\
             eval_every = 384\nseed = 5\n[env]\nn_debris = 8\n[ppo]\nn_envs = 2\nn_steps = 64\n\
             batch_size = 64\nn_epochs = 2\n[policy]\nhidden = [16]\n",
            128 * iters,
            run_dir.display().to_string()
        ),
    )
    .unwrap();
    cfg
}

/// Every file under `dir` with its bytes (the lock file and TensorBoard event files, which hold
/// wall-clock times, left out), sorted by path.
fn snapshot(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else if !p.ends_with(".lock") && !p.starts_with(dir.join("tb")) {
                out.push((
                    p.strip_prefix(dir).unwrap().to_path_buf(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

/// The weights and metadata (without the file hash) of `latest` and `best`: what a run ends
/// with. Files are not compared byte for byte because `model.bpk` also stores parameter ids,
/// which are random per process.
fn checkpoints(run_dir: &Path) -> Vec<(Vec<f32>, serde_json::Value)> {
    let device = adr::ppo::default_device();
    ["latest", "best"]
        .iter()
        .map(|c| {
            let (m, _) = adr::ppo::checkpoint::load_model(&run_dir.join(c), &device).unwrap();
            let mut meta: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(run_dir.join(c).join("meta.json")).unwrap(),
            )
            .unwrap();
            meta.as_object_mut().unwrap().remove("model_sha256");
            (m.flat_params(), meta)
        })
        .collect()
}

/// Run `cmd` to completion, failing the test (instead of hanging it) after 120 s.
fn output_of(cmd: &mut Command) -> std::process::Output {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(120) {
            child.kill().unwrap();
            let o = child.wait_with_output().unwrap();
            panic!("{cmd:?} did not finish in 120 s: {}", stderr_of(&o));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    child.wait_with_output().unwrap()
}

/// A fresh `adr-train --config cfg --quiet` in the background, stdout discarded.
fn spawn_training(cfg: &Path, stderr: Stdio) -> std::process::Child {
    train_bin()
        .arg("--config")
        .arg(cfg)
        .arg("--quiet")
        .stdout(Stdio::null())
        .stderr(stderr)
        .spawn()
        .unwrap()
}

fn stderr_of(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn run_directories_cannot_be_mixed() {
    let d = tempfile::tempdir().unwrap();
    let run_dir = d.path().join("run");
    let cfg = tiny_config(d.path(), &run_dir, 3);
    let o = output_of(train_bin().arg("--config").arg(&cfg).arg("--quiet"));
    assert!(o.status.success(), "{}", stderr_of(&o));
    let before = snapshot(&run_dir);
    assert!(before.iter().any(|(p, _)| p.starts_with("best")));
    let before_weights = checkpoints(&run_dir);

    // a fresh run into the used directory
    let o = output_of(train_bin().arg("--config").arg(&cfg).arg("--quiet"));
    let e = stderr_of(&o);
    assert!(
        !o.status.success() && e.contains("not empty") && e.contains("--overwrite"),
        "{e}"
    );
    assert!(
        snapshot(&run_dir) == before,
        "the refused run changed the directory"
    );

    // resumes that would change what the checkpoint holds
    for (args, field) in [
        (&["--policy", "objectwise"][..], "policy.kind"),
        (&["--lr", "0.1"][..], "ppo.learning_rate"),
        (&["--seed", "9"][..], "seed"),
        (&["--n-envs", "4"][..], "ppo.n_envs"),
    ] {
        let o = output_of(train_bin().arg("--resume").arg(&run_dir).args(args).args([
            "--total-steps",
            "512",
            "--quiet",
        ]));
        let e = stderr_of(&o);
        assert!(!o.status.success() && e.contains(field), "{args:?}: {e}");
        assert!(
            snapshot(&run_dir) == before,
            "{args:?} changed the directory"
        );
    }

    // a second trainer while the directory is locked (here, by this test process)
    let lock = adr::ppo::run_dir::RunLock::acquire(&run_dir).unwrap();
    let o = output_of(train_bin().arg("--resume").arg(&run_dir).args([
        "--total-steps",
        "512",
        "--quiet",
    ]));
    let e = stderr_of(&o);
    assert!(
        !o.status.success() && e.contains(&format!("PID {}", std::process::id())),
        "{e}"
    );
    drop(lock);
    assert!(
        snapshot(&run_dir) == before,
        "the refused trainer changed the directory"
    );

    // --overwrite starts over; the allowed override (total steps) resumes
    let o = output_of(
        train_bin()
            .arg("--config")
            .arg(&cfg)
            .args(["--overwrite", "--quiet"]),
    );
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert!(
        checkpoints(&run_dir) == before_weights,
        "a deterministic re-run writes the same checkpoints"
    );
    let o = output_of(train_bin().arg("--resume").arg(&run_dir).args([
        "--total-steps",
        "512",
        "--quiet",
    ]));
    assert!(o.status.success(), "{}", stderr_of(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("trained 512 steps"));
}

/// Rows of metrics.csv without the wall-clock column (time/fps).
fn metrics(run_dir: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(run_dir.join("metrics.csv")).unwrap();
    let fps = text
        .lines()
        .next()
        .unwrap()
        .split(',')
        .position(|c| c == "time/fps")
        .unwrap();
    text.lines()
        .map(|l| {
            l.split(',')
                .enumerate()
                .filter(|&(i, _)| i != fps)
                .map(|(_, x)| x)
                .collect::<Vec<_>>()
                .join(",")
        })
        .collect()
}

fn data_rows(run_dir: &Path) -> usize {
    std::fs::read_to_string(run_dir.join("metrics.csv"))
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

/// SIGKILL at random points (after a seeded number of logged iterations plus a seeded delay),
/// then `--resume` until done: the final weights (latest and best) and metrics.csv equal an
/// uninterrupted run's, and no temporary file is left.
#[cfg(unix)]
#[test]
fn sigkill_at_random_points_then_resume_equals_an_uninterrupted_run() {
    let iters = 24;
    let d = tempfile::tempdir().unwrap();
    let ref_dir = d.path().join("reference");
    let cfg = tiny_config(d.path(), &ref_dir, iters);
    let o = output_of(train_bin().arg("--config").arg(&cfg).arg("--quiet"));
    assert!(o.status.success(), "{}", stderr_of(&o));
    let want = checkpoints(&ref_dir);
    let want_metrics = metrics(&ref_dir);
    assert_eq!(want_metrics.len(), 1 + iters as usize);

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(12);
    let mut kills_mid_run = 0;
    let mut rows_past_checkpoint = 0;
    for point in 0..6 {
        let run_dir = d.path().join(format!("killed-{point}"));
        let cfg = tiny_config(d.path(), &run_dir, iters);
        // kill once the run has logged `after` iterations, `delay` later
        let after = rng.random_range(0..iters as usize - 2);
        let delay = Duration::from_micros(rng.random_range(0..20_000));
        let mut child = spawn_training(&cfg, Stdio::null());
        let t0 = Instant::now();
        while data_rows(&run_dir) < after && t0.elapsed() < Duration::from_secs(60) {
            if child.try_wait().unwrap().is_some() {
                break;
            }
            std::thread::sleep(Duration::from_micros(300));
        }
        std::thread::sleep(delay);
        if child.try_wait().unwrap().is_none() {
            kills_mid_run += 1;
        }
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        // resume until finished (start over if it died before its first checkpoint)
        let resumable = run_dir.join("latest/meta.json").is_file();
        if resumable {
            let state: serde_json::Value = serde_json::from_str(
                &std::fs::read_to_string(run_dir.join("latest/state.json")).unwrap(),
            )
            .unwrap();
            if data_rows(&run_dir) as u64 > state["global_step"].as_u64().unwrap() / 128 {
                rows_past_checkpoint += 1;
            }
        }
        let mut cmd = train_bin();
        if resumable {
            cmd.arg("--resume").arg(&run_dir);
        } else {
            cmd.arg("--config").arg(&cfg).arg("--overwrite");
        }
        let o = output_of(cmd.arg("--quiet"));
        assert!(o.status.success(), "kill point {point}: {}", stderr_of(&o));
        assert!(
            checkpoints(&run_dir) == want,
            "kill point {point} (after {after} rows): latest/ or best/ differs"
        );
        assert_eq!(
            metrics(&run_dir),
            want_metrics,
            "kill point {point}: metrics.csv"
        );
        let leftovers: Vec<_> = std::fs::read_dir(&run_dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.contains(".tmp") || n.contains(".old-"))
            .collect();
        assert!(
            leftovers.is_empty(),
            "kill point {point}: left {leftovers:?}"
        );
    }
    assert!(
        kills_mid_run >= 5,
        "only {kills_mid_run} kills landed mid-run"
    );
    assert!(
        rows_past_checkpoint >= 1,
        "no kill left metrics rows past its checkpoint: the cut was not exercised"
    );
}

/// SIGTERM (what Slurm and Kubernetes send on preemption) finishes the iteration, writes
/// `latest` and exits cleanly; the run resumes from exactly there.
#[cfg(unix)]
#[test]
fn sigterm_writes_a_checkpoint_and_exits_cleanly() {
    let d = tempfile::tempdir().unwrap();
    let run_dir = d.path().join("run");
    let cfg = tiny_config(d.path(), &run_dir, 400);
    let child = spawn_training(&cfg, Stdio::piped());
    let t0 = Instant::now();
    while data_rows(&run_dir) < 3 && t0.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(1));
    }
    let st = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(st.success());
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr_of(&o));
    let state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("latest/state.json")).unwrap())
            .unwrap();
    let step = state["global_step"].as_u64().unwrap();
    assert!(step < 128 * 400, "stopped early");
    let last_row = metrics(&run_dir).last().unwrap().clone();
    assert_eq!(
        last_row.split(',').next().unwrap(),
        step.to_string(),
        "latest/ holds the last logged iteration"
    );
}
