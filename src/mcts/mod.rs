//! Plain UCT Monte Carlo Tree Search as the study describes it, as a [`Planner`].
//!
//! Each decision grows a tree from the current state: **selection** by
//! UCT(s,a) = Q(s,a) + c·sqrt(ln N(s) / (1 + N(s,a))) with Q the mean return;
//! **expansion** of one untried valid action (the untried actions of a node are
//! tried first, in a seeded random order; read literally, the study's formula
//! with Q = 0 for unvisited children would let the first child take every
//! simulation); **simulation** on a cloned environment with uniformly random
//! valid actions (or greedy-ratio, an option) to a depth limit or a terminal
//! state; **backpropagation** of the return along the path. The action with the
//! most visits is played (ties: higher Q, then the lower action index).
//!
//! Values are returns counted from the action into a node onwards, so a kept
//! subtree stays valid when the tree is reused. Nodes live in an arena (`Vec`
//! with indices). Needs only `env`; never burn.

use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::baselines::{Score, greedy_action};
use crate::env::AdrEnv;
use crate::error::{Error, Result};
use crate::planner::{Planner, valid_actions};

/// How simulations pick actions after the tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum RolloutPolicy {
    /// Uniformly random valid actions (the study).
    #[default]
    Uniform,
    /// The greedy-ratio heuristic (beyond the study).
    GreedyRatio,
}

/// MCTS settings; the defaults are the study's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MctsConfig {
    /// Simulations per decision.
    pub simulations: usize,
    /// Exploration constant c.
    pub exploration: f64,
    /// Maximum simulation depth after the tree (actions).
    pub rollout_depth: usize,
    /// Simulation policy.
    pub rollout: RolloutPolicy,
    /// Normalise Q to [0, 1] by the min and max Q seen in the tree before applying UCT.
    pub normalize_q: bool,
    /// Keep the played action's subtree for the next decision.
    pub reuse_tree: bool,
    /// Seed mixed with each episode's seed.
    pub seed: u64,
}

impl Default for MctsConfig {
    fn default() -> Self {
        MctsConfig {
            simulations: 200,
            exploration: 1.5,
            rollout_depth: 15,
            rollout: RolloutPolicy::Uniform,
            normalize_q: false,
            reuse_tree: false,
            seed: 0,
        }
    }
}

impl MctsConfig {
    /// Check the fields.
    ///
    /// # Errors
    /// [`Error::Config`] naming the field.
    pub fn validate(&self) -> Result<()> {
        if self.simulations == 0 {
            return Err(Error::config("mcts.simulations", "must be at least 1"));
        }
        if !(self.exploration >= 0.0 && self.exploration.is_finite()) {
            return Err(Error::config("mcts.exploration", "must be >= 0"));
        }
        Ok(())
    }
}

const NONE: u32 = u32::MAX;

#[derive(Clone, Debug)]
struct Node {
    action: usize,
    /// Reward of the action into this node.
    reward: f64,
    terminal: bool,
    visits: u32,
    value_sum: f64,
    children: Vec<u32>,
    untried: Vec<usize>,
    expanded: bool,
}

impl Node {
    fn q(&self) -> f64 {
        if self.visits == 0 {
            0.0
        } else {
            self.value_sum / self.visits as f64
        }
    }
}

/// Statistics of the last decision.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SearchStats {
    /// Simulations run.
    pub simulations: usize,
    /// Nodes in the tree after the search.
    pub nodes: usize,
    /// Visits of the chosen child.
    pub best_visits: u32,
}

/// The UCT planner.
#[derive(Clone, Debug)]
pub struct Mcts {
    cfg: MctsConfig,
    rng: ChaCha8Rng,
    nodes: Vec<Node>,
    root: u32,
    /// Statistics of the last `act`.
    pub last: SearchStats,
}

impl Mcts {
    /// A planner with `cfg`.
    pub fn new(cfg: MctsConfig) -> Self {
        let rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        Mcts {
            cfg,
            rng,
            nodes: Vec::new(),
            root: NONE,
            last: SearchStats::default(),
        }
    }

    fn new_node(&mut self, action: usize, reward: f64, terminal: bool) -> u32 {
        self.nodes.push(Node {
            action,
            reward,
            terminal,
            visits: 0,
            value_sum: 0.0,
            children: Vec::new(),
            untried: Vec::new(),
            expanded: false,
        });
        (self.nodes.len() - 1) as u32
    }

    fn expand_actions(&mut self, id: u32, env: &AdrEnv) {
        let mut acts: Vec<usize> = valid_actions(env.action_masks()).collect();
        acts.shuffle(&mut self.rng);
        let n = &mut self.nodes[id as usize];
        n.untried = acts;
        n.expanded = true;
    }

    fn select_child(&self, id: u32, q_range: (f64, f64)) -> u32 {
        let node = &self.nodes[id as usize];
        let ln_n = (node.visits.max(1) as f64).ln();
        let (lo, hi) = q_range;
        let mut best = (f64::NEG_INFINITY, NONE);
        for &c in &node.children {
            let ch = &self.nodes[c as usize];
            let mut q = ch.q();
            if self.cfg.normalize_q {
                q = if hi > lo { (q - lo) / (hi - lo) } else { 0.5 };
            }
            let u = q + self.cfg.exploration * (ln_n / (1.0 + ch.visits as f64)).sqrt();
            if u > best.0 {
                best = (u, c);
            }
        }
        best.1
    }

    fn simulate(&mut self, env: &mut AdrEnv) -> f64 {
        let mut total = 0.0;
        for _ in 0..self.cfg.rollout_depth {
            if env.is_done() {
                break;
            }
            let a = match self.cfg.rollout {
                RolloutPolicy::Uniform => {
                    let mask = env.action_masks();
                    let k = mask.iter().filter(|&&m| m).count();
                    if k == 0 {
                        break;
                    }
                    let pick = self.rng.random_range(0..k);
                    valid_actions(mask).nth(pick).expect("k valid actions")
                }
                RolloutPolicy::GreedyRatio => match greedy_action(env, Score::Ratio) {
                    Some(a) => a,
                    None => break,
                },
            };
            let s = env.step(a);
            total += s.reward;
            if s.terminated || s.truncated {
                break;
            }
        }
        total
    }

    /// Run the search from `env` and return the most visited root action.
    fn search(&mut self, env: &AdrEnv) -> Option<usize> {
        if !env.action_masks().iter().any(|&m| m) {
            return None;
        }
        if self.root == NONE {
            self.nodes.clear();
            self.root = self.new_node(usize::MAX, 0.0, false);
        }
        let root = self.root;
        if !self.nodes[root as usize].expanded {
            self.expand_actions(root, env);
        }
        let mut path: Vec<u32> = Vec::with_capacity(32);
        let mut q_range = (f64::INFINITY, f64::NEG_INFINITY);
        for _ in 0..self.cfg.simulations {
            let mut e = env.clone();
            path.clear();
            path.push(root);
            let mut id = root;
            // selection
            loop {
                let n = &self.nodes[id as usize];
                if n.terminal || !n.untried.is_empty() || n.children.is_empty() {
                    break;
                }
                id = self.select_child(id, q_range);
                e.step(self.nodes[id as usize].action);
                path.push(id);
            }
            // expansion
            if !self.nodes[id as usize].terminal {
                if !self.nodes[id as usize].expanded {
                    self.expand_actions(id, &e);
                }
                if let Some(a) = self.nodes[id as usize].untried.pop() {
                    let s = e.step(a);
                    let child = self.new_node(a, s.reward, s.terminated || s.truncated);
                    self.nodes[id as usize].children.push(child);
                    id = child;
                    path.push(id);
                }
            }
            // simulation
            let mut g = if self.nodes[id as usize].terminal {
                0.0
            } else {
                self.simulate(&mut e)
            };
            // backpropagation: a node's value is the return from the action into it onwards
            for &p in path.iter().rev() {
                let n = &mut self.nodes[p as usize];
                g += n.reward;
                n.visits += 1;
                n.value_sum += g;
                if self.cfg.normalize_q && p != root {
                    let q = n.q();
                    q_range = (q_range.0.min(q), q_range.1.max(q));
                }
            }
        }
        let rootn = &self.nodes[root as usize];
        let mut best: Option<(u32, f64, usize, u32)> = None;
        for &c in &rootn.children {
            let ch = &self.nodes[c as usize];
            let better = match best {
                None => true,
                Some((v, q, a, _)) => {
                    ch.visits > v
                        || (ch.visits == v && (ch.q() > q || (ch.q() == q && ch.action < a)))
                }
            };
            if better {
                best = Some((ch.visits, ch.q(), ch.action, c));
            }
        }
        let (visits, _, action, child) = best?;
        self.last = SearchStats {
            simulations: self.cfg.simulations,
            nodes: self.nodes.len(),
            best_visits: visits,
        };
        if self.cfg.reuse_tree {
            self.reroot(child);
        } else {
            self.root = NONE;
        }
        Some(action)
    }

    /// Keep only the subtree of `child`, compacting the arena.
    fn reroot(&mut self, child: u32) {
        let mut old = std::mem::take(&mut self.nodes);
        let mut stack = vec![(child, NONE, 0usize)];
        while let Some((id, parent, slot)) = stack.pop() {
            let mut n = std::mem::replace(
                &mut old[id as usize],
                Node {
                    action: 0,
                    reward: 0.0,
                    terminal: false,
                    visits: 0,
                    value_sum: 0.0,
                    children: Vec::new(),
                    untried: Vec::new(),
                    expanded: false,
                },
            );
            let kids = std::mem::take(&mut n.children);
            let new_id = self.nodes.len() as u32;
            n.children = vec![NONE; kids.len()];
            self.nodes.push(n);
            if parent != NONE {
                self.nodes[parent as usize].children[slot] = new_id;
            }
            for (i, k) in kids.into_iter().enumerate() {
                stack.push((k, new_id, i));
            }
        }
        self.root = 0;
    }
}

impl Planner for Mcts {
    fn begin_episode(&mut self, seed: u64) {
        self.rng =
            ChaCha8Rng::seed_from_u64(self.cfg.seed ^ seed.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        self.root = NONE;
        self.nodes.clear();
    }

    fn act(&mut self, env: &AdrEnv) -> Option<usize> {
        self.search(env)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::{EnvConfig, Scenario};
    use crate::planner::run_episode;

    fn tiny_env(seed: u64) -> AdrEnv {
        let cfg = EnvConfig {
            n_debris: 5,
            scenario: Scenario::Nominal,
            ..Default::default()
        };
        AdrEnv::new(cfg, seed).unwrap()
    }

    /// Best return by exhaustive search over all valid action sequences.
    fn exhaustive(env: &AdrEnv) -> f64 {
        if env.is_done() {
            return 0.0;
        }
        let mut best = 0.0f64;
        for a in valid_actions(env.action_masks()) {
            let mut e = env.clone();
            let s = e.step(a);
            best = best.max(s.reward + if s.terminated { 0.0 } else { exhaustive(&e) });
        }
        best
    }

    #[test]
    fn finds_the_exhaustive_optimum_on_tiny_fields() {
        for seed in 0..4 {
            let env = tiny_env(seed);
            let opt = exhaustive(&env);
            let mut m = Mcts::new(MctsConfig {
                simulations: 400,
                rollout_depth: 15,
                ..Default::default()
            });
            m.begin_episode(seed);
            let mut e = env.clone();
            let out = run_episode(&mut e, &mut m, None);
            assert!(!out.invalid_action);
            assert!(
                (out.reward - opt).abs() < 1e-9,
                "seed {seed}: mcts {} vs optimum {opt}",
                out.reward
            );
        }
    }

    #[test]
    fn never_plays_a_masked_action_and_is_deterministic() {
        let cfg = EnvConfig::for_scenario(Scenario::ReducedFuel);
        let run = |reuse: bool, norm: bool| {
            let mut env = AdrEnv::new(cfg.clone(), 3).unwrap();
            let mut m = Mcts::new(MctsConfig {
                simulations: 50,
                reuse_tree: reuse,
                normalize_q: norm,
                ..Default::default()
            });
            m.begin_episode(11);
            let mut trace = Vec::new();
            let out = run_episode(&mut env, &mut m, Some(&mut trace));
            assert!(!out.invalid_action);
            trace.iter().map(|s| s.action).collect::<Vec<_>>()
        };
        for (reuse, norm) in [(false, false), (true, false), (false, true)] {
            assert_eq!(run(reuse, norm), run(reuse, norm));
        }
    }

    #[test]
    fn greedy_rollouts_beat_uniform_rollouts_on_average() {
        let cfg = EnvConfig::for_scenario(Scenario::ReducedTime);
        let (mut u, mut g) = (0.0, 0.0);
        for seed in 0..3 {
            for (pol, acc) in [
                (RolloutPolicy::Uniform, &mut u),
                (RolloutPolicy::GreedyRatio, &mut g),
            ] {
                let mut env = AdrEnv::new(cfg.clone(), seed).unwrap();
                let mut m = Mcts::new(MctsConfig {
                    simulations: 60,
                    rollout: pol,
                    ..Default::default()
                });
                m.begin_episode(seed);
                *acc += run_episode(&mut env, &mut m, None).reward;
            }
        }
        assert!(g >= u, "greedy rollouts {g} < uniform {u}");
    }
}
