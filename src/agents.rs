//! Turning a command-line planner name into a concrete planner factory. This is
//! the one place that names every kind of planner; the evaluator itself does not.

use crate::baselines::{Greedy, NaiveDv, RandomValid, Rollout, Score};
use crate::error::{Error, Result};
use crate::eval::{FnFactory, PlannerFactory};
use crate::mcts::{Mcts, MctsConfig, RolloutPolicy};

/// The planner names `adr-eval --planners` accepts.
pub const PLANNER_NAMES: [&str; 10] = [
    "greedy-ratio",
    "greedy-dv",
    "greedy-time",
    "greedy-dv-naive",
    "rollout",
    "random",
    "mcts",
    "mcts-greedy",
    "mcts-minmax",
    "mcts-greedy-minmax",
];

/// The factory for planner `name` (see [`PLANNER_NAMES`]); MCTS variants start from `mcts`.
///
/// # Errors
/// [`Error::UnknownName`] for a name not in the list.
pub fn planner_by_name(name: &str, mcts: &MctsConfig) -> Result<Box<dyn PlannerFactory>> {
    let mc = |rollout: RolloutPolicy, normalize_q: bool| {
        let cfg = MctsConfig {
            rollout,
            normalize_q,
            ..mcts.clone()
        };
        Box::new(FnFactory::new(name, move || {
            Box::new(Mcts::new(cfg.clone()))
        })) as Box<dyn PlannerFactory>
    };
    Ok(match name {
        "greedy-ratio" => Box::new(FnFactory::new(name, || Box::new(Greedy(Score::Ratio)))),
        "greedy-dv" => Box::new(FnFactory::new(name, || Box::new(Greedy(Score::Dv)))),
        "greedy-time" => Box::new(FnFactory::new(name, || Box::new(Greedy(Score::Time)))),
        "greedy-dv-naive" => Box::new(FnFactory::new(name, || Box::new(NaiveDv))),
        "rollout" => Box::new(FnFactory::new(name, || Box::new(Rollout::default()))),
        "random" => Box::new(FnFactory::new(name, || Box::new(RandomValid::new(0)))),
        "mcts" => mc(mcts.rollout, mcts.normalize_q),
        "mcts-greedy" => mc(RolloutPolicy::GreedyRatio, false),
        "mcts-minmax" => mc(RolloutPolicy::Uniform, true),
        "mcts-greedy-minmax" => mc(RolloutPolicy::GreedyRatio, true),
        other => {
            return Err(Error::UnknownName {
                kind: "planner",
                name: other.to_string(),
                expected: PLANNER_NAMES.join(", "),
            });
        }
    })
}
