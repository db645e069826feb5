//! # adr: mission planning for Active Debris Removal
//!
//! A servicer in low Earth orbit chooses which of N debris to rendezvous with,
//! in what order, and when to refuel, under a Δv budget and a time limit. This
//! crate holds the environment of `ADR_ENV_SPEC.md`, heuristic planners, plain
//! UCT MCTS, search planners (beam, policy rollout, PUCT with a network), a
//! native MaskablePPO on burn, and an evaluator that compares them.
//!
//! Module map (imports only point up the list):
//!
//! | module | owns | must not know |
//! |---|---|---|
//! | [`orbit`] | two-body maths, Hohmann, plane geometry | episodes, RNGs |
//! | [`env`](mod@env) | the MDP, masks, observation, vectorized env, fields | tensors, burn |
//! | [`planner`] | the `Planner`, `PlannerFactory` and `PolicyNet` traits, episode runner | any concrete planner |
//! | [`baselines`] | greedy / rollout / random heuristics | burn |
//! | [`mcts`] | arena UCT search | burn |
//! | [`search`] | beam search, policy rollout, PUCT / Gumbel search | burn, ppo |
//! | [`ppo`] | MaskablePPO, policy networks, checkpoints (the only burn user) | eval |
//! | [`eval`] | running planners on fixed cases, tables, CSV/JSON, plots, best-known plans | ppo, mcts, search |
//! | [`simd`] | the AVX2 / plain switch of the hot loops | everything else |
//! | [`agents`] | the planner registry (`beam:width=64`): names every planner | — |
#![warn(missing_docs)]

#[macro_use]
pub mod simd;

pub mod agents;
pub mod baselines;
pub mod env;
pub mod error;
pub mod eval;
pub mod mcts;
pub mod orbit;
pub mod planner;
pub mod ppo;
pub mod search;

pub use error::{Error, Result};

/// Where a shipped file or directory (`configs/…`, `checkpoints/…`, given relative to the
/// repository root) is looked for, in order: relative to the working directory, then in the
/// source tree this crate was built from, so the binaries find them from any directory on the
/// machine that built them.
pub fn shipped_locations(rel: &std::path::Path) -> [std::path::PathBuf; 2] {
    [
        rel.to_path_buf(),
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(rel),
    ]
}

/// Where a user-given path `p` is looked for as a shipped file of folder `dir` (`configs`,
/// `checkpoints`): only a bare name (one component) that is no path here is one, looked for in
/// [`shipped_locations`] of `dir/p`; `None` for any other path, which means what it says.
pub fn shipped_places(dir: &str, p: &std::path::Path) -> Option<[std::path::PathBuf; 2]> {
    (!p.exists() && p.components().count() == 1)
        .then(|| shipped_locations(&std::path::Path::new(dir).join(p)))
}
