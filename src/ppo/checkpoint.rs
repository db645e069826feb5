//! Checkpoints: a directory with the weights (`model.bpk`, burnpack), optionally
//! the optimizer state (`optim.bpk`) and trainer state (`state.json`), and the
//! metadata an evaluator needs (`meta.json`: sizes, env and policy config).
//! Directories are written under a temporary name and renamed into place, so a
//! crash never leaves a half-written checkpoint.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::env::EnvConfig;
use crate::error::{Error, Result, write_atomic};
use crate::ppo::config::PolicyConfig;
use crate::ppo::model::ActorCritic;

/// Format tag in `meta.json`.
pub const FORMAT: &str = "adr-ppo-1";

/// What a checkpoint is, beside its weights.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    /// [`FORMAT`].
    pub format: String,
    /// Observation length the network expects.
    pub obs_size: usize,
    /// Actions the network scores.
    pub n_actions: usize,
    /// Environment config it was trained on.
    pub env: EnvConfig,
    /// Network config.
    pub policy: PolicyConfig,
    /// Environment steps trained.
    pub global_step: u64,
    /// Mean debris visited on the held-out fields at this step (if evaluated).
    pub eval_visits_mean: Option<f64>,
}

fn ck_err(path: &Path, m: impl Into<String>) -> Error {
    Error::Checkpoint {
        path: path.to_path_buf(),
        message: m.into(),
    }
}

/// Write a checkpoint directory `dir` atomically: `fill` writes the files into a temporary directory.
///
/// # Errors
/// I/O errors, or those of `fill`.
pub fn write_dir(dir: &Path, fill: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    let parent = dir.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(parent).map_err(|e| Error::io(parent, e))?;
    let name = dir.file_name().and_then(|s| s.to_str()).unwrap_or("ckpt");
    let tmp = parent.join(format!(".{name}.tmp-{}", std::process::id()));
    let old = parent.join(format!(".{name}.old-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&tmp);
    std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
    fill(&tmp)?;
    if dir.exists() {
        std::fs::rename(dir, &old).map_err(|e| Error::io(dir, e))?;
    }
    std::fs::rename(&tmp, dir).map_err(|e| Error::io(dir, e))?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}

/// Save weights and metadata into `dir` (a file set of an already-temporary directory).
///
/// # Errors
/// I/O or serialisation errors.
pub fn save_model(dir: &Path, model: &ActorCritic, meta: &Meta) -> Result<()> {
    let p = dir.join("model.bpk");
    model
        .clone()
        .save_file(&p)
        .map_err(|e| ck_err(&p, e.to_string()))?;
    let text = serde_json::to_string_pretty(meta).map_err(|e| Error::Other(e.to_string()))?;
    write_atomic(&dir.join("meta.json"), text.as_bytes())
}

/// Resolve a user-given checkpoint path: a checkpoint directory, or a run directory (its `best`,
/// else its `latest`).
///
/// # Errors
/// [`Error::Checkpoint`] when none of these holds a `meta.json`.
pub fn resolve(path: &Path) -> Result<PathBuf> {
    for c in [path.to_path_buf(), path.join("best"), path.join("latest")] {
        if c.join("meta.json").is_file() {
            return Ok(c);
        }
    }
    Err(ck_err(
        path,
        "no checkpoint here (expected meta.json and model.bpk, or a run directory with best/ or latest/)",
    ))
}

/// Read `meta.json` of checkpoint directory `dir`.
///
/// # Errors
/// [`Error::Checkpoint`] if missing, unparsable, or of another format.
pub fn read_meta(dir: &Path) -> Result<Meta> {
    let p = dir.join("meta.json");
    let text = std::fs::read_to_string(&p).map_err(|e| ck_err(&p, e.to_string()))?;
    let m: Meta =
        serde_json::from_str(&text).map_err(|e| ck_err(&p, format!("corrupt metadata: {e}")))?;
    if m.format != FORMAT {
        return Err(ck_err(
            &p,
            format!("format {:?}, expected {FORMAT:?}", m.format),
        ));
    }
    if m.obs_size != crate::env::obs_size(m.env.n_debris) || m.n_actions != m.env.n_debris + 1 {
        return Err(ck_err(&p, "obs_size / n_actions do not match env.n_debris"));
    }
    Ok(m)
}

/// Load a checkpoint's network onto `device`.
///
/// # Errors
/// [`Error::Checkpoint`] for missing, corrupt or mismatched files.
pub fn load_model(dir: &Path, device: &Device) -> Result<(ActorCritic, Meta)> {
    let meta = read_meta(dir)?;
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let model = ActorCritic::new(&meta.policy, meta.env.n_debris, &mut rng, device)?;
    let p = dir.join("model.bpk");
    if !p.is_file() {
        return Err(ck_err(&p, "missing weights"));
    }
    let model = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| model.try_load_file(&p)))
        .map_err(|_| ck_err(&p, "corrupt weights (loader panicked)"))?
        .map_err(|e| ck_err(&p, format!("cannot load weights: {e}")))?;
    Ok((model, meta))
}
