//! Checkpoints: a directory with the weights (`model.bpk`, burnpack), optionally
//! the optimizer state (`optim.bpk`) and trainer state (`state.json`), and the
//! metadata an evaluator needs (`meta.json`: sizes, env and policy config).
//! Directories are written under a temporary name and renamed into place, so a
//! crash never leaves a half-written checkpoint.
//!
//! Integrity: `meta.json` records the SHA-256 of `model.bpk` and the network's architecture
//! (kind, activations, every parameter tensor's shape, the parameter count). Loading checks the
//! hash, rebuilds the network from `policy` and compares its architecture with the recorded one,
//! and refuses NaN or infinite weights; each error names the file and what differs. Checkpoints
//! of the older format (`adr-ppo-1`, no hash) are refused with the upgrade command
//! (`adr-train --upgrade-checkpoint DIR`), which checks what it can and re-writes them.

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

use crate::env::{EnvConfig, ObsLayout};
use crate::error::{Error, Result, write_atomic};
use crate::ppo::config::{
    Activation, InitConfig, InitOptimizer, PolicyConfig, PolicyKind, RowOrder,
};
use crate::ppo::model::ActorCritic;

/// Format tag in `meta.json`.
pub const FORMAT: &str = "adr-ppo-2";

/// The format before hashes and architectures were recorded.
pub const OLD_FORMAT: &str = "adr-ppo-1";

/// What a network is, recorded beside its weights and checked on load.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Architecture {
    /// Policy kind.
    pub kind: PolicyKind,
    /// Hidden activation of the MLP (and of the object-wise value network).
    pub activation: Activation,
    /// Activation of the object-wise per-object network (object-wise only).
    pub object_activation: Option<Activation>,
    /// Order of the debris rows the MLP reads (recorded only when not the env's own).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub row_order: Option<RowOrder>,
    /// The object-wise network's attention, `[blocks, heads]` (recorded only when it has
    /// some: the head count changes no shape).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attention: Option<[usize; 2]>,
    /// The observation layout it reads (recorded only when not the spec's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub observation: Option<ObsLayout>,
    /// Shape of every parameter tensor, in the module's order.
    pub shapes: Vec<Vec<usize>>,
    /// Number of scalar parameters.
    pub parameters: usize,
}

impl Architecture {
    /// The architecture of `model`, built from `policy`.
    pub fn of(model: &ActorCritic, policy: &PolicyConfig) -> Self {
        Architecture {
            kind: policy.kind,
            activation: policy.activation,
            object_activation: (policy.kind == PolicyKind::Objectwise)
                .then_some(policy.object_activation),
            row_order: (policy.row_order != RowOrder::Given).then_some(policy.row_order),
            attention: (policy.kind == PolicyKind::Objectwise && policy.attention_blocks > 0)
                .then_some([policy.attention_blocks, policy.attention_heads]),
            observation: (model.layout() != ObsLayout::Spec).then_some(model.layout()),
            shapes: model.param_shapes(),
            parameters: model.num_params(),
        }
    }

    /// The first difference from `recorded`, as `field: recorded vs rebuilt`.
    fn difference(&self, recorded: &Architecture) -> Option<String> {
        let dbg = |v: &dyn std::fmt::Debug| format!("{v:?}");
        [
            ("kind", dbg(&recorded.kind), dbg(&self.kind)),
            (
                "activation",
                dbg(&recorded.activation),
                dbg(&self.activation),
            ),
            (
                "object_activation",
                dbg(&recorded.object_activation),
                dbg(&self.object_activation),
            ),
            ("row_order", dbg(&recorded.row_order), dbg(&self.row_order)),
            ("attention", dbg(&recorded.attention), dbg(&self.attention)),
            (
                "observation",
                dbg(&recorded.observation),
                dbg(&self.observation),
            ),
            ("shapes", dbg(&recorded.shapes), dbg(&self.shapes)),
            (
                "parameters",
                dbg(&recorded.parameters),
                dbg(&self.parameters),
            ),
        ]
        .into_iter()
        .find(|(_, a, b)| a != b)
        .map(|(f, a, b)| format!("{f}: {a} recorded, {b} rebuilt"))
    }
}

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
    /// SHA-256 of `model.bpk`, lower-case hex (filled by [`save_model`]).
    #[serde(default)]
    pub model_sha256: String,
    /// The network (filled by [`save_model`]).
    #[serde(default)]
    pub architecture: Option<Architecture>,
}

impl Meta {
    /// Metadata of a network trained on `env` with `policy`; hash and architecture are filled
    /// when it is saved.
    pub fn new(env: EnvConfig, policy: PolicyConfig, global_step: u64, eval: Option<f64>) -> Self {
        Meta {
            format: FORMAT.into(),
            obs_size: policy.observation.obs_size(env.n_debris),
            n_actions: env.n_debris + 1,
            env,
            policy,
            global_step,
            eval_visits_mean: eval,
            model_sha256: String::new(),
            architecture: None,
        }
    }
}

/// SHA-256 of a file, lower-case hex.
///
/// # Errors
/// [`Error::Io`] when it cannot be read.
pub fn sha256_file(path: &Path) -> Result<String> {
    use sha2::Digest;
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let digest = sha2::Sha256::digest(&bytes);
    Ok(digest.iter().map(|b| format!("{b:02x}")).collect())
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
    let mut meta = meta.clone();
    meta.format = FORMAT.into();
    meta.model_sha256 = sha256_file(&p)?;
    meta.architecture = Some(Architecture::of(model, &meta.policy));
    let text = serde_json::to_string_pretty(&meta).map_err(|e| Error::Other(e.to_string()))?;
    write_atomic(&dir.join("meta.json"), text.as_bytes())
}

/// Resolve a user-given checkpoint path: a checkpoint directory, or a run directory (its `best`,
/// else its `latest`). A bare name that is no directory here (`objectwise-randomized`, as the
/// tables label a planner's network) is the shipped checkpoint of that name, looked up in
/// [`crate::shipped_places`] (`./checkpoints`, then the source tree this crate was built
/// from), so a label pasted back into `--planners` names the same network from any directory.
///
/// # Errors
/// [`Error::Checkpoint`] when none of these holds a `meta.json`.
pub fn resolve(path: &Path) -> Result<PathBuf> {
    let shipped = crate::shipped_places("checkpoints", path);
    let places = std::iter::once(path.to_path_buf()).chain(shipped.iter().flatten().cloned());
    for place in places {
        for c in [place.clone(), place.join("best"), place.join("latest")] {
            if c.join("meta.json").is_file() {
                return Ok(c);
            }
        }
    }
    let msg = "no checkpoint here (expected meta.json and model.bpk, or a run directory with best/ or latest/)";
    Err(ck_err(
        path,
        match &shipped {
            Some([here, built]) => format!(
                "{msg}, and no shipped checkpoint of that name (neither {} nor {})",
                here.display(),
                built.display()
            ),
            None => msg.to_string(),
        },
    ))
}

/// `meta.json` at `p` as it is, of whatever format.
fn parse_meta(p: &Path) -> Result<Meta> {
    let text = std::fs::read_to_string(p).map_err(|e| ck_err(p, e.to_string()))?;
    serde_json::from_str(&text).map_err(|e| ck_err(p, format!("corrupt metadata: {e}")))
}

/// Read `meta.json` of checkpoint directory `dir`.
///
/// # Errors
/// [`Error::Checkpoint`] if missing, unparsable, or of another format.
pub fn read_meta(dir: &Path) -> Result<Meta> {
    let p = dir.join("meta.json");
    let m = parse_meta(&p)?;
    if m.format == OLD_FORMAT {
        return Err(ck_err(
            &p,
            format!(
                "format {OLD_FORMAT:?} records no hash of its weights; check and re-write it \
                 with `adr-train --upgrade-checkpoint {}`",
                dir.display()
            ),
        ));
    }
    if m.format != FORMAT {
        return Err(ck_err(
            &p,
            format!("format {:?}, expected {FORMAT:?}", m.format),
        ));
    }
    if m.obs_size != m.policy.observation.obs_size(m.env.n_debris)
        || m.n_actions != m.env.n_debris + 1
    {
        return Err(ck_err(&p, "obs_size / n_actions do not match env.n_debris"));
    }
    Ok(m)
}

/// The weights of `dir` into the network `meta.policy` builds, refusing non-finite values and,
/// with `verify_hash`, a `model.bpk` whose SHA-256 is not `meta.model_sha256`.
fn load_weights(
    dir: &Path,
    meta: &Meta,
    device: &Device,
    verify_hash: bool,
) -> Result<ActorCritic> {
    let p = dir.join("model.bpk");
    if !p.is_file() {
        return Err(ck_err(&p, "missing weights"));
    }
    if verify_hash {
        let hash = sha256_file(&p)?;
        if hash != meta.model_sha256 {
            return Err(ck_err(
                &p,
                format!(
                    "SHA-256 {hash} differs from {:?} recorded in meta.json: the weights were \
                     changed or belong to another checkpoint",
                    meta.model_sha256
                ),
            ));
        }
    }
    let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(0);
    let model = ActorCritic::new(&meta.policy, meta.env.n_debris, &mut rng, device)?;
    let model = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| model.try_load_file(&p)))
        .map_err(|_| ck_err(&p, "corrupt weights (loader panicked)"))?
        .map_err(|e| ck_err(&p, format!("cannot load weights: {e}")))?;
    if let Some(k) = model.first_non_finite() {
        let shape = model.param_shapes()[k].clone();
        return Err(ck_err(
            &p,
            format!("parameter tensor {k} (shape {shape:?}) holds NaN or infinite values"),
        ));
    }
    Ok(model)
}

/// Load a checkpoint's network onto `device`, checking the weights' hash, the architecture and
/// that every weight is finite.
///
/// # Errors
/// [`Error::Checkpoint`] for missing, corrupt or mismatched files, naming the file and what
/// differs.
pub fn load_model(dir: &Path, device: &Device) -> Result<(ActorCritic, Meta)> {
    let meta = read_meta(dir)?;
    let mp = dir.join("meta.json");
    let Some(recorded) = &meta.architecture else {
        return Err(ck_err(&mp, "no `architecture` recorded"));
    };
    let model = load_weights(dir, &meta, device, true)?;
    if let Some(d) = Architecture::of(&model, &meta.policy).difference(recorded) {
        return Err(ck_err(
            &mp,
            format!(
                "`policy` builds another network than the recorded `architecture` ({d}); \
                 meta.json was edited or mixed with another checkpoint's"
            ),
        ));
    }
    Ok((model, meta))
}

/// The Adam state saved at `path` into `optim`.
///
/// # Errors
/// [`Error::Checkpoint`] naming `path` when it is missing or does not fit.
fn load_optim(
    optim: burn::optim::ModuleOptimizer,
    path: &Path,
) -> Result<burn::optim::ModuleOptimizer> {
    optim.load(path).map_err(|e| ck_err(path, e.to_string()))
}

/// A warm start (`[init]`, `adr-train --init`): the weights of `init.checkpoint`, which must
/// hold a network of `policy` on `n_debris` debris, and `optim` as it is (`fresh`) or with the
/// checkpoint's Adam state loaded into it (`carried`).
///
/// # Errors
/// [`Error::Checkpoint`] naming the file: a checkpoint that does not load, another network
/// shape, or a carried optimizer without `optim.bpk`.
pub fn load_init(
    init: &InitConfig,
    policy: &PolicyConfig,
    n_debris: usize,
    device: &Device,
    optim: burn::optim::ModuleOptimizer,
) -> Result<(ActorCritic, burn::optim::ModuleOptimizer)> {
    let dir = resolve(&init.checkpoint)?;
    let (model, meta) = load_model(&dir, device)?;
    if &meta.policy != policy || meta.env.n_debris != n_debris {
        return Err(ck_err(
            &dir.join("meta.json"),
            format!(
                "--init needs a network of this run's shape: the checkpoint has {:?} policy on \
                 {} debris, the config {policy:?} on {n_debris}",
                meta.policy, meta.env.n_debris
            ),
        ));
    }
    let optim = match init.optimizer {
        InitOptimizer::Fresh => optim,
        InitOptimizer::Carried => {
            let op = dir.join("optim.bpk");
            if !op.is_file() {
                return Err(ck_err(
                    &op,
                    "init.optimizer = \"carried\" needs the checkpoint's Adam state (a run's \
                     latest/ has one; best/ and distilled checkpoints do not)",
                ));
            }
            load_optim(optim, &op)?
        }
    };
    Ok((model, optim))
}

/// Write a resumable checkpoint into `dir` atomically: the weights and `meta` (as
/// [`save_model`]), the Adam state (`optim.bpk`) and the trainer's `state` (`state.json`).
///
/// # Errors
/// I/O errors naming the file.
pub fn save_resumable<S: Serialize>(
    dir: &Path,
    model: &ActorCritic,
    meta: &Meta,
    optim: &burn::optim::ModuleOptimizer,
    state: &S,
) -> Result<()> {
    write_dir(dir, |d| {
        save_model(d, model, meta)?;
        let op = d.join("optim.bpk");
        optim.save(&op).map_err(|e| ck_err(&op, e.to_string()))?;
        let text = serde_json::to_string(state).map_err(|e| Error::Other(e.to_string()))?;
        write_atomic(&d.join("state.json"), text.as_bytes())
    })
}

/// Read the resumable checkpoint [`save_resumable`] wrote into `dir`, checking that its network
/// is of `policy` and its env `env` (those of the run resuming it): the weights, the Adam state
/// loaded into `optim`, and the trainer state.
///
/// # Errors
/// [`Error::Checkpoint`] naming the file: no checkpoint yet, one of another run, or a corrupt
/// file.
pub fn load_resumable<S: serde::de::DeserializeOwned>(
    dir: &Path,
    policy: &PolicyConfig,
    env: &EnvConfig,
    device: &Device,
    optim: burn::optim::ModuleOptimizer,
) -> Result<(ActorCritic, burn::optim::ModuleOptimizer, S)> {
    if !dir.join("meta.json").is_file() {
        return Err(ck_err(
            dir,
            "the run has no checkpoint to resume from yet (it stopped before its first one); \
             start it again with --overwrite",
        ));
    }
    let (model, meta) = load_model(dir, device)?;
    if &meta.policy != policy || &meta.env != env {
        return Err(ck_err(
            &dir.join("meta.json"),
            format!(
                "its {} differs from the run's config.toml; the checkpoint belongs to another run",
                if &meta.policy != policy {
                    "policy"
                } else {
                    "env"
                }
            ),
        ));
    }
    let optim = load_optim(optim, &dir.join("optim.bpk"))?;
    let sp = dir.join("state.json");
    let text = std::fs::read_to_string(&sp).map_err(|e| Error::io(&sp, e))?;
    let state =
        serde_json::from_str(&text).map_err(|e| ck_err(&sp, format!("corrupt state: {e}")))?;
    Ok((model, optim, state))
}

/// Check a checkpoint of the old format ([`OLD_FORMAT`]: its weights load into the network
/// its `policy` builds, every weight is finite) and re-write its `meta.json` in the current
/// format, with the hash and architecture. A current-format checkpoint is only verified.
///
/// # Errors
/// [`Error::Checkpoint`] when it does not load or holds non-finite weights (nothing is written).
pub fn upgrade(dir: &Path, device: &Device) -> Result<Meta> {
    let p = dir.join("meta.json");
    let mut m = parse_meta(&p)?;
    if m.format == FORMAT {
        return load_model(dir, device).map(|(_, m)| m);
    }
    if m.format != OLD_FORMAT {
        return Err(ck_err(&p, format!("unknown format {:?}", m.format)));
    }
    m.format = FORMAT.into();
    let model = load_weights(dir, &m, device, false)?;
    m.model_sha256 = sha256_file(&dir.join("model.bpk"))?;
    m.architecture = Some(Architecture::of(&model, &m.policy));
    let text = serde_json::to_string_pretty(&m).map_err(|e| Error::Other(e.to_string()))?;
    write_atomic(&p, text.as_bytes())?;
    load_model(dir, device).map(|(_, m)| m)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    /// A fresh network of `policy` (50 debris) saved to `ck` under a temporary directory and
    /// loaded back: the reloaded one gives the same host outputs on an observation of its
    /// layout. Returns the directory (kept alive by the caller), the checkpoint and the meta
    /// read back.
    fn saved_and_reloaded(policy: &PolicyConfig) -> (tempfile::TempDir, PathBuf, Meta) {
        let device = crate::ppo::default_device();
        let env = EnvConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let model = ActorCritic::new(policy, env.n_debris, &mut rng, &device).unwrap();
        assert_eq!(model.layout(), policy.observation);
        let dir = tempfile::tempdir().unwrap();
        let ck = dir.path().join("ck");
        let meta = Meta::new(env.clone(), policy.clone(), 0, None);
        write_dir(&ck, |d| save_model(d, &model, &meta)).unwrap();
        let read = read_meta(&ck).unwrap();
        let (back, _) = load_model(&ck, &device).unwrap();
        assert_eq!(back.layout(), policy.observation);
        let obs = crate::env::AdrEnv::new(env, 2)
            .unwrap()
            .observation_as(policy.observation);
        assert_eq!(
            model.forward_host(&obs, 1, &device),
            back.forward_host(&obs, 1, &device)
        );
        (dir, ck, read)
    }

    /// An object-wise network with attention saves and loads to the same outputs, and its
    /// head count (which changes no shape) is checked on load.
    #[test]
    fn attention_round_trips_and_its_head_count_is_checked() {
        let device = crate::ppo::default_device();
        let policy = PolicyConfig {
            kind: PolicyKind::Objectwise,
            attention_blocks: 1,
            attention_heads: 4,
            ..Default::default()
        };
        let (_dir, ck, meta) = saved_and_reloaded(&policy);
        assert_eq!(meta.architecture.unwrap().attention, Some([1, 4]));
        // meta.json edited to two heads: the same shapes, refused by name
        let text = std::fs::read_to_string(ck.join("meta.json")).unwrap();
        let from = "\"attention_heads\": 4";
        assert!(text.contains(from), "{text}");
        std::fs::write(
            ck.join("meta.json"),
            text.replacen(from, "\"attention_heads\": 2", 1),
        )
        .unwrap();
        let e = load_model(&ck, &device).unwrap_err().to_string();
        assert!(e.contains("meta.json") && e.contains("attention"), "{e}");
    }

    /// A network reading the lookahead layout saves and loads to the same outputs on 830-float
    /// observations, records its layout, and a meta.json edited back to the spec's layout is
    /// refused: by its obs_size, or (obs_size edited too) by the weights' shapes.
    #[test]
    fn lookahead_round_trips_and_its_layout_is_checked() {
        let device = crate::ppo::default_device();
        let policy = PolicyConfig {
            kind: PolicyKind::Objectwise,
            observation: ObsLayout::Lookahead,
            ..Default::default()
        };
        let (_dir, ck, read) = saved_and_reloaded(&policy);
        assert_eq!(read.obs_size, 830);
        assert_eq!(
            read.architecture.unwrap().observation,
            Some(ObsLayout::Lookahead)
        );
        let text = std::fs::read_to_string(ck.join("meta.json")).unwrap();
        let from = "\"observation\": \"lookahead\"";
        assert!(text.contains(from), "{text}");
        let edited = text.replace(from, "\"observation\": \"spec\"");
        std::fs::write(ck.join("meta.json"), &edited).unwrap();
        let e = load_model(&ck, &device).unwrap_err().to_string();
        assert!(e.contains("obs_size"), "{e}");
        std::fs::write(
            ck.join("meta.json"),
            edited.replace("\"obs_size\": 830", "\"obs_size\": 626"),
        )
        .unwrap();
        let e = load_model(&ck, &device).unwrap_err().to_string();
        assert!(e.contains("row_in") && e.contains("[16, 64]"), "{e}");
    }
}
