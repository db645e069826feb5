//! MaskablePPO on burn 0.22: the only module that imports burn.
//!
//! Reads like the single-file reference (sb3-contrib's `ppo_mask.py`), one named step per
//! module: [`train::train`] anneals the learning rate, fills a [`rollout::RolloutBuffer`] on the
//! vectorized env with the non-autodiff copy of the model (GAE included), runs
//! [`update::ppo_update`] (epochs over shuffled minibatches, KL early stop), writes the
//! iteration's [`train::IterationLog`] through [`metrics::MetricsWriter`] (metrics.csv,
//! TensorBoard, the progress line), evaluates on held-out fields, and checkpoints
//! ([`checkpoint::save_resumable`]). [`distill::distill`] teaches the same networks a search
//! planner (DAgger) with the same checkpoint, metrics and evaluation steps.
//!
//! Speed on the CPU: the MLP's policy and value networks compute their gradients on two
//! threads at once ([`update::sharded_grads`]), the Adam step is one loop per parameter
//! ([`adam::FusedAdam`], burn's Adam bit for bit), and burn's matmul uses AVX-512 where the CPU
//! has it (burn's `x86-v4` feature, detected at run time).

pub mod act;
pub mod adam;
pub mod agent;
pub mod checkpoint;
pub mod config;
pub mod dist;
pub mod distill;
pub mod es;
pub mod gae;
pub mod host;
pub mod kickstart;
pub mod metrics;
pub mod model;
pub mod rollout;
pub mod run_dir;
pub mod train;
pub mod update;

pub use config::{
    BackendKind, GradShards, InitConfig, InitOptimizer, LrSchedule, PolicyConfig, PolicyKind,
    PpoConfig, TrainConfig,
};
pub use model::ActorCritic;

use burn::tensor::Device;

use crate::error::{Error, Result};

/// The default device: flex (pure-Rust CPU) when built with it, else the first enabled backend.
pub fn default_device() -> Device {
    #[cfg(feature = "flex")]
    {
        Device::flex()
    }
    #[cfg(not(feature = "flex"))]
    {
        Device::default()
    }
}

/// The device of `kind`.
///
/// # Errors
/// [`Error::Config`] when that backend's cargo feature is not compiled in.
#[allow(unreachable_code)]
pub fn device(kind: BackendKind) -> Result<Device> {
    let missing = |f: &str| {
        Error::config(
            "backend",
            format!("this build has no `{f}` backend; rebuild with `--features {f}`"),
        )
    };
    match kind {
        BackendKind::Flex => {
            #[cfg(feature = "flex")]
            return Ok(Device::flex());
            Err(missing("flex"))
        }
        BackendKind::Ndarray => {
            #[cfg(feature = "ndarray")]
            #[allow(deprecated)]
            return Ok(Device::ndarray());
            Err(missing("ndarray"))
        }
        BackendKind::Cuda => {
            #[cfg(feature = "cuda")]
            return Ok(Device::cuda(0));
            Err(missing("cuda"))
        }
        BackendKind::Wgpu => {
            #[cfg(feature = "wgpu")]
            return Ok(Device::wgpu(Default::default()));
            Err(missing("wgpu"))
        }
    }
}
