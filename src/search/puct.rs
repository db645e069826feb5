//! AlphaZero-style tree search (PUCT) with a trained network, and a Gumbel root
//! with Sequential Halving (Danihelka et al., ICLR 2022).
//!
//! Each decision runs `simulations` simulations from the current state. A
//! simulation descends the tree by the selection rule, creates at most one new
//! node (stepping a copy of its parent's environment), and evaluates it once:
//! the network's masked policy becomes the node's prior and its value head the
//! leaf value, optionally mixed with the return of a greedy-ratio completion
//! (`lambda`: 0 = network value only, 1 = greedy completion only). Without a
//! network the prior is uniform and the value is the greedy completion.
//! Values are undiscounted returns from a node's state on. With `backup = max`
//! (the natural choice for a deterministic single-player problem) the value of a
//! leaf is its evaluation and that of an inner node the best reward-plus-value of
//! its visited children, so the root's value is the best plan the tree holds as
//! estimated at its frontier; with `backup = mean` it is the mean of the returns
//! backed up through the node (AlphaZero).
//!
//! Selection:
//! - `root = puct`: argmax of Q̂ + c·P·√N / (1 + n), Q̂ the Q value min–max
//!   normalised over the whole tree, unvisited children valued at their
//!   parent's value. With `backup = max` the root action of highest Q is played
//!   (ties: more visits, then the lower index), with `backup = mean` the most
//!   visited (ties: higher Q). No Dirichlet noise: evaluation is deterministic.
//! - `root = gumbel`: at the root, `considered` actions are drawn without
//!   replacement by the Gumbel-top-k trick on the prior logits and the
//!   simulation budget is split between them by Sequential Halving, keeping the
//!   half with the highest g + logit + σ(q̂) after each phase (σ(q) =
//!   (c_visit + max n)·c_scale·q, q̂ min–max normalised per node, unvisited
//!   actions completed by the mixed value); below the root the deterministic
//!   rule argmax π′ − n/(1 + Σn) with π′ = softmax(logit + σ(q̂)). The action is
//!   the survivor with the highest g + logit + σ(q̂). `gumbel_scale = 0` makes
//!   the root deterministic (top-k by prior). This follows the paper and the
//!   description of DeepMind's `mctx`.
//!
//! With `batch = k > 1` (PUCT root), k descents are made before any is backed
//! up, each adding a virtual visit along its path so the next one explores
//! elsewhere, and their k new leaves are evaluated in one network pass.
//!
//! With `expand_root`, every root action not yet visited is evaluated once (one
//! network pass for all of them, each a simulation of the budget) before the
//! selection rule runs: every root action then has a searched Q, so the
//! improved policy at the root ranks them all by value (a distillation target),
//! and with no network and one simulation the search is the one-step lookahead
//! over greedy completions.
//!
//! With `reuse`, the subtree under the played action is kept for the next
//! decision. Gumbel's Sequential Halving counts only the visits of the current
//! decision, so a reused subtree keeps its values but not its schedule.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::baselines::{Score, greedy_return};
use crate::env::AdrEnv;
use crate::planner::{NetSource, Planner, valid_actions};
use crate::search::{NetBatch, Waypoint, search_copy};

/// How values are backed up.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backup {
    /// The best return found through a node.
    Max,
    /// The mean of the returns backed up through a node.
    Mean,
}

/// How the root chooses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RootRule {
    /// PUCT everywhere; play the most visited action.
    Puct,
    /// Gumbel-top-k with Sequential Halving at the root, the Gumbel MuZero rule below.
    Gumbel,
}

/// PUCT settings.
#[derive(Clone)]
pub struct PuctConfig {
    /// Simulations per decision.
    pub simulations: usize,
    /// Exploration constant of the PUCT rule.
    pub c_puct: f64,
    /// Weight of the greedy-ratio completion in the leaf value (the network value has 1 − λ).
    pub lambda: f64,
    /// Value backup.
    pub backup: Backup,
    /// Root rule.
    pub root: RootRule,
    /// Gumbel: actions considered at the root.
    pub considered: usize,
    /// Gumbel: scale of the Gumbel noise (0 = deterministic top-k).
    pub gumbel_scale: f64,
    /// Gumbel: c_visit of σ.
    pub c_visit: f64,
    /// Gumbel: c_scale of σ.
    pub c_scale: f64,
    /// Keep the played action's subtree.
    pub reuse: bool,
    /// Before the simulations, evaluate every child of the root not yet visited, in one network
    /// pass (each one simulation of the budget), so that every root action has a searched Q:
    /// the improved policy ([`Planner::last_improved_policy`]) then weighs every action by its
    /// own value instead of the mixed value that stands in for the unvisited ones.
    pub expand_root: bool,
    /// Leaves evaluated per network pass (PUCT root; virtual visits keep a batch's descents
    /// apart). 1 = one simulation at a time.
    pub batch: usize,
    /// Seed mixed with each episode's seed (Gumbel draws).
    pub seed: u64,
    /// The network for priors and values; `None`: uniform prior, greedy-completion values.
    pub net: Option<Arc<dyn NetSource>>,
}

impl Default for PuctConfig {
    fn default() -> Self {
        PuctConfig {
            simulations: 100,
            c_puct: 1.25,
            lambda: 0.0,
            backup: Backup::Max,
            root: RootRule::Puct,
            considered: 16,
            gumbel_scale: 1.0,
            c_visit: 50.0,
            c_scale: 0.1,
            reuse: true,
            expand_root: false,
            batch: 1,
            seed: 0,
            net: None,
        }
    }
}

const NONE: u32 = u32::MAX;

#[derive(Clone, Debug)]
struct Edge {
    action: usize,
    logit: f64,
    prior: f64,
    child: u32,
}

#[derive(Clone, Debug)]
struct Node {
    env: AdrEnv,
    /// Reward of the action into this node.
    reward: f64,
    terminal: bool,
    expanded: bool,
    edges: Vec<Edge>,
    visits: u32,
    value_sum: f64,
    best: f64,
    /// The leaf evaluation made when the node was expanded.
    raw_value: f64,
}

/// Statistics of the last decision.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PuctStats {
    /// Simulations run.
    pub simulations: usize,
    /// Nodes in the arena.
    pub nodes: usize,
    /// Network forward passes.
    pub net_passes: usize,
    /// The root already had this many visits from the previous decision (tree reuse).
    pub reused_visits: u32,
}

/// The PUCT / Gumbel planner.
pub struct Puct {
    cfg: PuctConfig,
    net: Option<NetBatch>,
    rng: ChaCha8Rng,
    nodes: Vec<Node>,
    root: u32,
    q_min: f64,
    q_max: f64,
    /// Statistics of the last decision.
    pub last: PuctStats,
    /// The root node of the last decision and the action played there (its visit counts are
    /// [`Planner::last_policy`], read from the tree only when asked for).
    decided: Option<(u32, usize)>,
}

impl Puct {
    /// A planner with `cfg`.
    pub fn new(cfg: PuctConfig) -> Self {
        let net = cfg.net.as_ref().map(|n| NetBatch::new(n.instance()));
        let rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        Puct {
            cfg,
            net,
            rng,
            nodes: Vec::new(),
            root: NONE,
            q_min: f64::INFINITY,
            q_max: f64::NEG_INFINITY,
            last: PuctStats::default(),
            decided: None,
        }
    }

    /// The visit counts per action of the children of node `root`, normalised (the played
    /// action's one-hot when no child was visited, as when only one action is valid).
    fn root_visits(&self, root: u32, played: usize) -> Vec<f32> {
        let root = &self.nodes[root as usize];
        let mut p = vec![0.0f32; root.env.n_actions()];
        for e in &root.edges {
            if e.child != NONE {
                p[e.action] = self.nodes[e.child as usize].visits as f32;
            }
        }
        let total: f32 = p.iter().sum();
        if total > 0.0 {
            p.iter_mut().for_each(|x| *x /= total);
        } else {
            p[played] = 1.0;
        }
        p
    }

    /// Gumbel MuZero's improved policy at node `id`, per edge: softmax of logit + σ(completed Q).
    fn improved_edges(&self, id: u32) -> Vec<f64> {
        let sigma = self.sigma_completed(id);
        let z: Vec<f64> = self.nodes[id as usize]
            .edges
            .iter()
            .zip(&sigma)
            .map(|(e, s)| e.logit + s)
            .collect();
        softmax(&z)
    }

    /// The improved policy at node `root` per action, zero on the actions without an edge
    /// (masked).
    fn improved_policy(&self, root: u32) -> Vec<f32> {
        let node = &self.nodes[root as usize];
        let mut p = vec![0.0f32; node.env.n_actions()];
        for (e, pi) in node.edges.iter().zip(self.improved_edges(root)) {
            p[e.action] = pi as f32;
        }
        p
    }

    fn value(&self, n: &Node) -> f64 {
        match self.cfg.backup {
            Backup::Max => n.best,
            Backup::Mean => n.value_sum / n.visits.max(1) as f64,
        }
    }

    /// Q of an edge whose child has been visited.
    fn q(&self, e: &Edge) -> Option<f64> {
        if e.child == NONE {
            return None;
        }
        let c = &self.nodes[e.child as usize];
        (c.visits > 0).then(|| c.reward + self.value(c))
    }

    fn normalize(&self, q: f64) -> f64 {
        if self.q_max > self.q_min {
            ((q - self.q_min) / (self.q_max - self.q_min)).clamp(0.0, 1.0)
        } else {
            0.5
        }
    }

    /// Evaluate node `id` and create its edges; returns the leaf value.
    fn expand(&mut self, id: u32) -> f64 {
        self.expand_many(&[id])[0]
    }

    /// Evaluate the nodes `ids` (unexpanded, distinct) with one network pass and create their
    /// edges; returns their leaf values.
    fn expand_many(&mut self, ids: &[u32]) -> Vec<f64> {
        let nodes = &self.nodes;
        let live: Vec<u32> = ids
            .iter()
            .copied()
            .filter(|&id| nodes[id as usize].env.action_masks().iter().any(|&m| m))
            .collect();
        let (logits, values) = match self.net.as_mut() {
            Some(nb) if !live.is_empty() => {
                nb.evaluate(live.iter().map(|&id| &nodes[id as usize].env));
                (
                    std::mem::take(&mut nb.logits),
                    Some(std::mem::take(&mut nb.values)),
                )
            }
            _ => (Vec::new(), None),
        };
        let lambda = if values.is_some() {
            self.cfg.lambda
        } else {
            1.0
        };
        let na = logits.len() / live.len().max(1);
        let mut out = Vec::with_capacity(ids.len());
        for &id in ids {
            let Some(r) = live.iter().position(|&l| l == id) else {
                let n = &mut self.nodes[id as usize];
                n.terminal = true;
                n.expanded = true;
                out.push(0.0);
                continue;
            };
            let env = &self.nodes[id as usize].env;
            let acts: Vec<usize> = valid_actions(env.action_masks()).collect();
            let l: Vec<f64> = match &values {
                Some(_) => acts.iter().map(|&a| logits[r * na + a] as f64).collect(),
                None => vec![0.0; acts.len()],
            };
            let v_net = values.as_ref().map_or(0.0, |v| v[r] as f64);
            let v_greedy = if lambda > 0.0 {
                greedy_return(env, Score::Ratio)
            } else {
                0.0
            };
            let v = lambda * v_greedy + (1.0 - lambda) * v_net;
            let priors = softmax(&l);
            let n = &mut self.nodes[id as usize];
            n.edges = acts
                .iter()
                .zip(l.iter().zip(&priors))
                .map(|(&action, (&logit, &prior))| Edge {
                    action,
                    logit,
                    prior,
                    child: NONE,
                })
                .collect();
            n.expanded = true;
            n.raw_value = v;
            out.push(v);
        }
        if let Some(nb) = self.net.as_mut() {
            nb.logits = logits;
            if let Some(v) = values {
                nb.values = v;
            }
        }
        out
    }

    fn child(&mut self, id: u32, k: usize) -> u32 {
        let e = &self.nodes[id as usize].edges[k];
        if e.child != NONE {
            return e.child;
        }
        let a = e.action;
        let mut env = self.nodes[id as usize].env.clone();
        let s = env.step(a);
        let terminal = s.terminated || s.truncated || env.is_done();
        let c = self.push(env, s.reward, terminal);
        self.nodes[id as usize].edges[k].child = c;
        c
    }

    fn push(&mut self, env: AdrEnv, reward: f64, terminal: bool) -> u32 {
        self.nodes.push(Node {
            env,
            reward,
            terminal,
            expanded: terminal,
            edges: Vec::new(),
            visits: 0,
            value_sum: 0.0,
            best: f64::NEG_INFINITY,
            raw_value: 0.0,
        });
        (self.nodes.len() - 1) as u32
    }

    fn select_puct(&self, id: u32) -> usize {
        let n = &self.nodes[id as usize];
        let sqrt_n = (n.visits.max(1) as f64).sqrt();
        let fpu = self.normalize(self.value(n));
        let mut best = (f64::NEG_INFINITY, 0);
        for (k, e) in n.edges.iter().enumerate() {
            let visits = if e.child == NONE {
                0
            } else {
                self.nodes[e.child as usize].visits
            };
            let q = self.q(e).map_or(fpu, |q| self.normalize(q));
            let u = q + self.cfg.c_puct * e.prior * sqrt_n / (1.0 + visits as f64);
            if u > best.0 {
                best = (u, k);
            }
        }
        best.1
    }

    fn edge_visits(&self, e: &Edge) -> u32 {
        if e.child == NONE {
            0
        } else {
            self.nodes[e.child as usize].visits
        }
    }

    /// σ(q̂) of every edge of node `id`: completed Q values (unvisited: the mixed value), min–max
    /// rescaled over the node, times (c_visit + max n)·c_scale.
    fn sigma_completed(&self, id: u32) -> Vec<f64> {
        let n = &self.nodes[id as usize];
        let qs: Vec<Option<f64>> = n.edges.iter().map(|e| self.q(e)).collect();
        let visits: Vec<f64> = n.edges.iter().map(|e| self.edge_visits(e) as f64).collect();
        let sum_n: f64 = visits.iter().sum();
        let (mut wq, mut wp) = (0.0, 0.0);
        for (e, q) in n.edges.iter().zip(&qs) {
            if let Some(q) = q {
                wq += e.prior.max(f64::MIN_POSITIVE) * q;
                wp += e.prior.max(f64::MIN_POSITIVE);
            }
        }
        let mixed = if wp > 0.0 {
            (n.raw_value + sum_n * wq / wp) / (sum_n + 1.0)
        } else {
            n.raw_value
        };
        let completed: Vec<f64> = qs.iter().map(|q| q.unwrap_or(mixed)).collect();
        let lo = completed.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = completed.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let max_n = visits.iter().copied().fold(0.0, f64::max);
        let scale = (self.cfg.c_visit + max_n) * self.cfg.c_scale;
        completed
            .iter()
            .map(|&q| scale * (q - lo) / (hi - lo).max(1e-8))
            .collect()
    }

    fn select_gumbel_interior(&self, id: u32) -> usize {
        let n = &self.nodes[id as usize];
        let pi = self.improved_edges(id);
        let sum_n: f64 = n.edges.iter().map(|e| self.edge_visits(e) as f64).sum();
        let mut best = (f64::NEG_INFINITY, 0);
        for (k, e) in n.edges.iter().enumerate() {
            let s = pi[k] - self.edge_visits(e) as f64 / (1.0 + sum_n);
            if s > best.0 {
                best = (s, k);
            }
        }
        best.1
    }

    /// One simulation; `forced` is the root edge to take (Gumbel's schedule).
    fn simulate(&mut self, forced: Option<usize>) {
        let mut path = vec![self.root];
        let mut id = self.root;
        let leaf = loop {
            let n = &self.nodes[id as usize];
            if n.terminal {
                break 0.0;
            }
            if !n.expanded {
                break self.expand(id);
            }
            if n.edges.is_empty() {
                break 0.0;
            }
            let k = match (id == self.root, forced) {
                (true, Some(k)) => k,
                _ => match self.cfg.root {
                    RootRule::Puct => self.select_puct(id),
                    RootRule::Gumbel => self.select_gumbel_interior(id),
                },
            };
            id = self.child(id, k);
            path.push(id);
        };
        self.backup(&path, leaf);
    }

    /// Up to `k` simulations whose new leaves are evaluated together in one network pass. Each
    /// descent adds a virtual visit along its path, so the next descent of the batch explores
    /// elsewhere; a descent that reaches a leaf already in the batch ends the batch.
    fn simulate_batch(&mut self, k: usize) {
        let mut paths: Vec<Vec<u32>> = Vec::with_capacity(k);
        let mut leaves: Vec<u32> = Vec::with_capacity(k);
        for _ in 0..k {
            let mut path = vec![self.root];
            let mut id = self.root;
            let new_leaf = loop {
                let n = &self.nodes[id as usize];
                if n.terminal || (n.expanded && n.edges.is_empty()) {
                    break false;
                }
                if !n.expanded {
                    break true;
                }
                let e = self.select_puct(id);
                id = self.child(id, e);
                path.push(id);
            };
            if new_leaf && leaves.contains(&id) {
                break;
            }
            for &p in &path {
                self.nodes[p as usize].visits += 1;
            }
            if new_leaf {
                leaves.push(id);
                paths.push(path);
            } else {
                for &p in &path {
                    self.nodes[p as usize].visits -= 1;
                }
                self.backup(&path, 0.0);
            }
        }
        let values = self.expand_many(&leaves);
        for (path, v) in paths.iter().zip(values) {
            for &p in path {
                self.nodes[p as usize].visits -= 1;
            }
            self.backup(path, v);
        }
    }

    fn backup(&mut self, path: &[u32], leaf: f64) {
        let mut g = leaf;
        for (i, &id) in path.iter().enumerate().rev() {
            // max backup: a leaf holds its evaluation; an inner node the best of its children,
            // so an over-estimated leaf value is replaced once the leaf's subtree is searched
            let best = if i + 1 == path.len() {
                leaf
            } else {
                self.nodes[id as usize]
                    .edges
                    .iter()
                    .filter(|e| e.child != NONE && self.nodes[e.child as usize].visits > 0)
                    .map(|e| {
                        let c = &self.nodes[e.child as usize];
                        c.reward + c.best
                    })
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            let n = &mut self.nodes[id as usize];
            n.visits += 1;
            n.value_sum += g;
            n.best = best;
            if i > 0 {
                let q = n.reward + self.value(&self.nodes[id as usize]);
                self.q_min = self.q_min.min(q);
                self.q_max = self.q_max.max(q);
            }
            g += self.nodes[id as usize].reward;
        }
        self.last.simulations += 1;
    }

    /// Make the root a node for `env`'s state, reusing the kept subtree when it is that state.
    fn set_root(&mut self, env: &AdrEnv) {
        let same = self.root != NONE
            && Waypoint::of(&self.nodes[self.root as usize].env) == Waypoint::of(env);
        if !(self.cfg.reuse && same) {
            self.nodes.clear();
            self.q_min = f64::INFINITY;
            self.q_max = f64::NEG_INFINITY;
            self.root = self.push(search_copy(env), 0.0, false);
        }
        self.last.reused_visits = self.nodes[self.root as usize].visits;
    }

    /// Visit every root child that has no visit yet: their leaves evaluated in one network
    /// pass, each backed up as one simulation.
    fn visit_root_children(&mut self) {
        let root = self.root;
        let unvisited: Vec<usize> = (0..self.nodes[root as usize].edges.len())
            .filter(|&k| self.edge_visits(&self.nodes[root as usize].edges[k]) == 0)
            .collect();
        // each child, and whether it is a leaf to evaluate (a terminal child is expanded and
        // worth 0, as in `simulate`)
        let fresh: Vec<(u32, bool)> = unvisited
            .into_iter()
            .map(|k| {
                let c = self.child(root, k);
                (c, !self.nodes[c as usize].expanded)
            })
            .collect();
        let leaves: Vec<u32> = fresh.iter().filter(|f| f.1).map(|f| f.0).collect();
        // one value per leaf, in the leaves' order
        let mut values = self.expand_many(&leaves).into_iter();
        for (c, leaf) in fresh {
            let v = if leaf {
                values.next().unwrap_or(0.0)
            } else {
                0.0
            };
            self.backup(&[root, c], v);
        }
    }

    fn search(&mut self) -> usize {
        if !self.nodes[self.root as usize].expanded {
            self.simulate(None);
        }
        if self.cfg.expand_root {
            self.visit_root_children();
        }
        let sims = self.cfg.simulations;
        match self.cfg.root {
            RootRule::Puct => {
                while self.last.simulations < sims {
                    if self.cfg.batch > 1 {
                        self.simulate_batch(self.cfg.batch.min(sims - self.last.simulations));
                    } else {
                        self.simulate(None);
                    }
                }
                let root = &self.nodes[self.root as usize];
                let mut best: Option<(u32, f64, usize)> = None;
                for (k, e) in root.edges.iter().enumerate() {
                    let v = self.edge_visits(e);
                    let q = self.q(e).unwrap_or(f64::NEG_INFINITY);
                    let better = |(bv, bq, _): (u32, f64, usize)| match self.cfg.backup {
                        // max backup plays the best plan the tree holds; mean the most visited
                        Backup::Max => q > bq || (q == bq && v > bv),
                        Backup::Mean => v > bv || (v == bv && q > bq),
                    };
                    if best.is_none_or(better) {
                        best = Some((v, q, k));
                    }
                }
                best.map_or(0, |b| b.2)
            }
            RootRule::Gumbel => self.gumbel_root(sims),
        }
    }

    fn gumbel_root(&mut self, sims: usize) -> usize {
        let n_edges = self.nodes[self.root as usize].edges.len();
        let g: Vec<f64> = if self.cfg.gumbel_scale == 0.0 {
            vec![0.0; n_edges]
        } else {
            (0..n_edges)
                .map(|_| {
                    let u: f64 = self.rng.random::<f64>().max(1e-300);
                    -self.cfg.gumbel_scale * (-u.ln()).max(1e-300).ln()
                })
                .collect()
        };
        let max_logit = self.nodes[self.root as usize]
            .edges
            .iter()
            .map(|e| e.logit)
            .fold(f64::NEG_INFINITY, f64::max);
        let m = self.cfg.considered.min(n_edges).max(1);
        let schedule = considered_visits(m, sims.saturating_sub(self.last.simulations));
        let mut local = vec![0u32; n_edges];
        let score = |this: &Self, local: &[u32], want: u32| {
            let sigma = this.sigma_completed(this.root);
            let root = &this.nodes[this.root as usize];
            let mut best: Option<(f64, usize)> = None;
            for (k, e) in root.edges.iter().enumerate() {
                if local[k] != want {
                    continue;
                }
                let s = g[k] + (e.logit - max_logit) + sigma[k];
                if best.is_none_or(|(b, _)| s > b) {
                    best = Some((s, k));
                }
            }
            best.map(|b| b.1)
        };
        for want in schedule {
            let Some(k) = score(self, &local, want) else {
                break;
            };
            local[k] += 1;
            self.simulate(Some(k));
        }
        let top = local.iter().copied().max().unwrap_or(0);
        score(self, &local, top).unwrap_or(0)
    }
}

/// Visit counts that Sequential Halving asks for at each simulation: `m` actions, halved after
/// each phase (never below 2), each phase splitting `sims / (⌈log2 m⌉ · considered)` visits per
/// action (at least one). Simulation i goes to a considered action whose visit count is entry i.
pub fn considered_visits(m: usize, sims: usize) -> Vec<u32> {
    if m <= 1 {
        return (0..sims as u32).collect();
    }
    let log2m = (m as f64).log2().ceil() as usize;
    let mut seq = Vec::with_capacity(sims);
    let mut visits = vec![0u32; m];
    let mut considered = m;
    while seq.len() < sims {
        let extra = (sims / (log2m * considered)).max(1);
        for _ in 0..extra {
            seq.extend_from_slice(&visits[..considered]);
            for v in &mut visits[..considered] {
                *v += 1;
            }
        }
        considered = (considered / 2).max(2);
    }
    seq.truncate(sims);
    seq
}

fn softmax(z: &[f64]) -> Vec<f64> {
    let m = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let e: Vec<f64> = z.iter().map(|&x| (x - m).exp()).collect();
    let s: f64 = e.iter().sum();
    e.iter().map(|x| x / s).collect()
}

impl Planner for Puct {
    fn begin_episode(&mut self, seed: u64) {
        self.rng =
            ChaCha8Rng::seed_from_u64(self.cfg.seed ^ seed.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        self.nodes.clear();
        self.root = NONE;
        self.decided = None;
    }

    fn act(&mut self, env: &AdrEnv) -> Option<usize> {
        if !env.action_masks().iter().any(|&m| m) {
            self.decided = None;
            return None;
        }
        self.last = PuctStats::default();
        self.set_root(env);
        let valid: Vec<usize> = valid_actions(env.action_masks()).collect();
        let k = if valid.len() == 1 {
            if !self.nodes[self.root as usize].expanded {
                self.simulate(None);
            }
            0
        } else {
            self.search()
        };
        let root = self.root;
        let a = self.nodes[root as usize].edges[k].action;
        self.decided = Some((root, a));
        self.root = if self.cfg.reuse {
            self.child(root, k)
        } else {
            NONE
        };
        self.last.nodes = self.nodes.len();
        self.last.net_passes = self.net.as_ref().map_or(0, |n| n.passes);
        Some(a)
    }

    fn last_policy(&self) -> Option<Vec<f32>> {
        // the nodes stay until the next decision's root is set
        self.decided.map(|(root, a)| self.root_visits(root, a))
    }

    fn last_improved_policy(&self) -> Option<Vec<f32>> {
        self.decided.map(|(root, _)| self.improved_policy(root))
    }
}
