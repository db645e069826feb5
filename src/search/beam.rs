//! Beam search over partial plans.
//!
//! From the episode's first state, level by level: every partial plan of the
//! beam is extended by each of its candidate actions; each child is scored by
//! its reward so far plus the return of completing the mission with the base
//! policy (greedy-ratio by default, or a network, whose completions of all
//! children of a level are batched); the `width` best children (ties: more
//! resource slack, then the earlier child) form the next beam. Children that
//! reach the same object with the same visited set and refuel count are
//! duplicates of one another in all but their resources; with `dedup`, a child
//! that another such child dominates (no later, no less Δv) is dropped before it
//! is completed.
//!
//! Every completion is a complete plan: the best one seen anywhere in the
//! search (the base policy's completion of the root included) is the result, so
//! the beam never ends below its base policy.
//!
//! The base policy is a function of the state, so the child that takes the first action of
//! its parent's completion has the rest of that completion as its own: it is not completed
//! again (with `reuse`, the default), which saves one completion per kept partial plan
//! whose base choice is among its candidates. With the greedy base the search is the same
//! to the bit either way (tested); with a network it is the same up to the batch a row's
//! forward pass ran in. The environment is deterministic,
//! so the planner searches once, at the episode's first decision, and then
//! replays that plan; it searches again only if the episode leaves the plan
//! (which a deterministic environment never does).
//!
//! With `polish`, the best plan then goes through a [`super::local`] search
//! (insertions, replacements, moves, ruin-and-recreate kicks) before it is played.
//!
//! With `greedy_width`, a second beam over greedy-ratio completions (that width, `greedy_top_k`)
//! runs after the first, and its best plan is a second start: the local search runs from each
//! start with half of `polish` (its own kick seed), and the better result is played (without
//! `polish`, the better of the two beams' plans). Two different bases end in different local
//! optima; on held-out fields this pays on nominal missions, where the local search from one
//! start stalls on a plateau (`configs/planners.toml`). With `alt_starts`, the first beam's
//! best plans that begin with other actions are further starts (the budget split equally
//! over all of them).
//!
//! With `relink` (and two starts or more), that many of `polish`'s replayed plans are kept back
//! for path relinking: after the starts are polished, the two best results are crossed at every
//! debris they share (one plan's actions up to it, then the other's after it, minus the debris
//! already visited; [`local::crossovers`]), each crossing is replayed with its invalid actions
//! dropped, and the best one that is neither parent is a further start of the local search with
//! the rest of the kept budget. Two local optima from different starts often share most of
//! their debris in different orders; a crossing starts between them, where neither descent
//! went (`configs/planners.toml` for what it gave on held-out fields).
//!
//! With `deadline`, the local search also stops that many seconds after the search began,
//! whatever of `polish` is left: a latency bound for a planner that must answer in time, where
//! the budget alone gives the same plans on every machine but not the same seconds. The time
//! left after the beams is shared among the starts as the budget is (start `i` stops by the
//! share of it that its and the earlier starts' budgets take; relinking by the deadline); the
//! beams themselves always run whole. A search the clock stopped depends on the machine's
//! speed; one the deadline did not reach is the search without it (tested).

use std::collections::{BTreeMap, HashMap};
use std::time::{Duration, Instant};

use crate::baselines::Score;
use crate::env::AdrEnv;
use crate::planner::Planner;
use crate::search::local::{self, LocalConfig, LocalStats};
use crate::search::{Base, BaseSpec, Plan, PlanCursor, candidates, slack};

/// Beam search settings.
#[derive(Clone, Debug)]
pub struct BeamConfig {
    /// Partial plans kept per level.
    pub width: usize,
    /// Candidate debris expanded per partial plan, by greedy-ratio score (0 = every valid action).
    pub top_k: usize,
    /// Drop a child dominated by another with the same object, visited set and refuels.
    pub dedup: bool,
    /// The policy that completes partial plans.
    pub base: BaseSpec,
    /// Local search on the best plan found ([`super::local`]): changed plans replayed
    /// at most (0: none), and the most actions a kick removes. Its kicks are seeded by the
    /// episode's seed and [`BeamConfig::seed`].
    pub polish: usize,
    /// See `polish`.
    pub kick: usize,
    /// See `polish`: insertions and replacements try the `near` unvisited debris cheapest to
    /// reach ([`LocalConfig::near`]; 0: all).
    pub near: usize,
    /// A second beam with the greedy-ratio base, of this width (0: none), searched after the
    /// first; its best plan is a second start of the local search (`polish`).
    pub greedy_width: usize,
    /// The second beam's `top_k`.
    pub greedy_top_k: usize,
    /// See `polish`: the local search also tries a refuel followed by a debris cheap to reach
    /// from the station as one change ([`LocalConfig::refuel_pairs`]).
    pub refuel_pairs: bool,
    /// Give the child that follows its parent's completion the rest of that completion
    /// instead of completing it again (module docs); off only to measure what it saves.
    pub reuse: bool,
    /// Mixed into the episode's seed for the local search's kicks (`polish`): another value
    /// is another, equally valid, local search (restarts); 0 leaves the episode's seed as it is.
    pub seed: u64,
    /// More starts of the local search (`polish`), up to this many: for each first action
    /// other than that of the first beam's best plan, the best complete plan that beam saw
    /// starting with it, most reward first (ties: the lower first action).
    pub alt_starts: usize,
    /// Replayed plans of `polish` kept for path relinking (module docs; 0: none); at most
    /// `polish`, kept back only with two starts or more, and left unspent when every crossing
    /// replays to one of its parents (two starts that ended on the same plan).
    pub relink: usize,
    /// See `polish`: a replay is given up at the first of the plan's own actions it reaches
    /// more than this many hours after the plan did ([`LocalConfig::lag`]; 0: never).
    pub lag: f64,
    /// See `lag`: give up only the lagging replays that also have no more Δv left than the
    /// plan had there ([`LocalConfig::lag_poorer`]).
    pub lag_poorer: bool,
    /// Seconds from the start of a search by which its local search (`polish`) stops, whatever
    /// of its budget is left (module docs; 0: the budget alone).
    pub deadline: f64,
    /// Temperature, in visits, of the beam's value-weighted policy
    /// ([`Planner::last_improved_policy`]): a softmax over the first actions by the reward of
    /// the best complete plan its beams saw starting with each. Used only by learning from
    /// search (`distill.target = "improved"`).
    pub temp: f64,
    /// Search afresh at every decision instead of following the plan found (so that every
    /// decision reports [`Planner::last_policy`] and the value-weighted policy, not only those
    /// off the plan); the plan played can then change on the way.
    pub replan: bool,
}

impl BeamConfig {
    /// The local search `polish` describes, with `evals` replayed plans, kick seed `seed`, and
    /// stopped at `stop` if the clock gets there first.
    pub(super) fn local(&self, evals: usize, seed: u64, stop: Option<Instant>) -> LocalConfig {
        LocalConfig {
            evals,
            kick: self.kick,
            seed,
            near: self.near,
            refuel_pairs: self.refuel_pairs,
            lag: self.lag,
            lag_poorer: self.lag_poorer,
            stop,
        }
    }
}

impl Default for BeamConfig {
    fn default() -> Self {
        BeamConfig {
            width: 16,
            top_k: 0,
            dedup: true,
            base: BaseSpec::Greedy(Score::Ratio),
            polish: 0,
            kick: LocalConfig::default().kick,
            near: LocalConfig::default().near,
            greedy_width: 0,
            greedy_top_k: 8,
            refuel_pairs: false,
            reuse: true,
            seed: 0,
            alt_starts: 0,
            relink: 0,
            lag: LocalConfig::default().lag,
            lag_poorer: LocalConfig::default().lag_poorer,
            deadline: 0.0,
            temp: 0.5,
            replan: false,
        }
    }
}

/// What the beam's reported policies need of the plan a decision searched for.
#[derive(Clone, Copy, Debug)]
struct Decided {
    first: Option<usize>,
    reward: f64,
    n_actions: usize,
}

pub(super) struct Node {
    env: AdrEnv,
    actions: Vec<usize>,
    reward: f64,
    /// The base policy's completion from `env`, once known.
    completion: Option<Plan>,
}

/// Statistics of the last search.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BeamStats {
    /// Levels expanded.
    pub levels: usize,
    /// Children completed by the base policy.
    pub completions: usize,
    /// Children that took the rest of their parent's completion instead.
    pub reused: usize,
    /// Children dropped as dominated duplicates.
    pub dropped: usize,
    /// The local search on the best plan (`polish`).
    pub polish: LocalStats,
}

/// The beam search planner.
pub struct Beam {
    cfg: BeamConfig,
    base: Base,
    cursor: Option<PlanCursor>,
    seed: u64,
    /// The best complete plan the last search's beams saw per first action.
    firsts: BTreeMap<usize, Plan>,
    /// The plan the last decision searched for (`None` when it replayed the plan), from which
    /// and `firsts` [`Planner::last_policy`] and [`Planner::last_improved_policy`] are read.
    decided: Option<Decided>,
    /// Statistics of the last search.
    pub last: BeamStats,
}

impl Beam {
    /// A beam planner.
    pub fn new(cfg: BeamConfig) -> Self {
        let base = cfg.base.build();
        Beam {
            cfg,
            base,
            cursor: None,
            seed: 0,
            firsts: BTreeMap::new(),
            decided: None,
            last: BeamStats::default(),
        }
    }

    /// Search from `root` and return the best complete plan found.
    pub fn search(&mut self, root: &AdrEnv) -> Plan {
        let began = Instant::now();
        self.last = BeamStats::default();
        self.firsts.clear();
        let (best, alts) = self.beam(root, false, self.cfg.width, self.cfg.top_k);
        let mut starts = vec![best];
        if self.cfg.greedy_width > 0 {
            let (w, k) = (self.cfg.greedy_width, self.cfg.greedy_top_k);
            starts.push(self.beam(root, true, w, k).0);
        }
        starts.extend(alts);
        if self.cfg.polish == 0 {
            return best_of(&starts).clone();
        }
        // a deadline beyond what the clock can hold (or not a number) is none
        let end = Duration::try_from_secs_f64(self.cfg.deadline)
            .ok()
            .filter(|d| !d.is_zero())
            .and_then(|d| began.checked_add(d));
        self.polish(root, starts, end)
    }

    /// The beam of `width` and `top_k` over the configured base (`greedy`: over
    /// greedy-ratio): the best complete plan it saw, and (not `greedy`) the
    /// [`alt_starts`](BeamConfig::alt_starts) plans with other first actions.
    pub(super) fn beam(
        &mut self,
        root: &AdrEnv,
        greedy: bool,
        width: usize,
        top_k: usize,
    ) -> (Plan, Vec<Plan>) {
        let Beam {
            cfg,
            base,
            last,
            firsts,
            ..
        } = self;
        let alt_starts = if greedy { 0 } else { cfg.alt_starts };
        // the best complete plan seen per first action (the first seen of equal reward)
        let mut by_first: BTreeMap<usize, Plan> = BTreeMap::new();
        let mut greedy_base = Base::Greedy(Score::Ratio);
        let base = if greedy { &mut greedy_base } else { base };
        let mut first = [root.clone()];
        let mut tail = [Vec::new()];
        let r = base.complete(&mut first, Some(&mut tail));
        let mut best = Plan {
            actions: std::mem::take(&mut tail[0]),
            reward: r[0],
        };
        let mut beam = vec![Node {
            env: root.clone(),
            actions: Vec::new(),
            reward: 0.0,
            completion: Some(best.clone()),
        }];
        while !beam.is_empty() {
            last.levels += 1;
            let mut children: Vec<Node> = Vec::new();
            for node in &beam {
                let follows = node
                    .completion
                    .as_ref()
                    .filter(|c| cfg.reuse && !c.actions.is_empty());
                for a in candidates(&node.env, top_k) {
                    let mut env = node.env.clone();
                    let s = env.step(a);
                    let mut actions = Vec::with_capacity(node.actions.len() + 1);
                    actions.extend_from_slice(&node.actions);
                    actions.push(a);
                    // the rest of the parent's completion, its return summed as `complete`
                    // sums it
                    let completion = follows.filter(|c| c.actions[0] == a).map(|c| {
                        let rest = c.actions[1..].to_vec();
                        let reward = rest.iter().fold(0.0, |r, &b| r + root.action_reward(b));
                        Plan {
                            actions: rest,
                            reward,
                        }
                    });
                    children.push(Node {
                        env,
                        actions,
                        reward: node.reward + s.reward,
                        completion,
                    });
                }
            }
            if cfg.dedup {
                let before = children.len();
                children = drop_dominated(children);
                last.dropped += before - children.len();
            }
            let todo: Vec<usize> = (0..children.len())
                .filter(|&i| children[i].completion.is_none())
                .collect();
            let mut envs: Vec<AdrEnv> = todo.iter().map(|&i| children[i].env.clone()).collect();
            let mut tails = vec![Vec::new(); todo.len()];
            let rets = base.complete(&mut envs, Some(&mut tails));
            last.completions += todo.len();
            last.reused += children.len() - todo.len();
            for ((&i, actions), reward) in todo.iter().zip(tails).zip(rets) {
                children[i].completion = Some(Plan { actions, reward });
            }
            let mut scored: Vec<(f64, f64, usize)> = Vec::with_capacity(children.len());
            for (i, c) in children.iter().enumerate() {
                let done = c.completion.as_ref().expect("every child completed");
                let total = c.reward + done.reward;
                // the child's complete plan: its actions, then its completion's
                let whole = || {
                    let mut actions = c.actions.clone();
                    actions.extend_from_slice(&done.actions);
                    Plan {
                        actions,
                        reward: total,
                    }
                };
                if improves(&by_first, c.actions[0], total) {
                    by_first.insert(c.actions[0], whole());
                }
                if total > best.reward + 1e-9 {
                    best = whole();
                }
                if !c.env.is_done() {
                    scored.push((total, slack(&c.env), i));
                }
            }
            scored.sort_by(|a, b| {
                b.0.total_cmp(&a.0)
                    .then(b.1.total_cmp(&a.1))
                    .then(a.2.cmp(&b.2))
            });
            scored.truncate(width);
            let mut keep: Vec<Option<Node>> = children.into_iter().map(Some).collect();
            beam = scored
                .iter()
                .map(|&(_, _, i)| keep[i].take().expect("each child kept once"))
                .collect();
        }
        for (&a, p) in &by_first {
            if improves(firsts, a, p.reward) {
                firsts.insert(a, p.clone());
            }
        }
        let first = best.actions.first().copied();
        let mut alts: Vec<Plan> = if alt_starts == 0 {
            Vec::new()
        } else {
            by_first
                .into_values()
                .filter(|p| p.actions.first().copied() != first)
                .collect()
        };
        // stable: of equal reward, the lower first action
        alts.sort_by(|a, b| b.reward.total_cmp(&a.reward));
        alts.truncate(alt_starts);
        (best, alts)
    }

    /// The local search from each of `starts` with an equal share of `polish` (less `relink`,
    /// then spent on path relinking); the best result (ties: the earlier start). With an `end`
    /// (the `deadline`), the time left until it is shared as the budget is: start `i` stops by
    /// the time its and the earlier starts' shares of the budget take of it, relinking at `end`.
    fn polish(&mut self, root: &AdrEnv, starts: Vec<Plan>, end: Option<Instant>) -> Plan {
        let relink = if starts.len() >= 2 {
            self.cfg.relink.min(self.cfg.polish)
        } else {
            0
        };
        let n_starts = starts.len();
        let share = (self.cfg.polish - relink) / n_starts;
        let from = best_of(&starts).reward;
        let now = Instant::now();
        let left = end.map(|e| e.saturating_duration_since(now));
        let stops: Vec<Option<Instant>> = (1..=n_starts)
            .map(|i| {
                let through = (i * share) as f64 / self.cfg.polish as f64;
                left.map(|l| now + l.mul_f64(through))
            })
            .collect();
        let mut polished = Vec::with_capacity(starts.len());
        for (i, start) in starts.into_iter().enumerate() {
            let cfg = self
                .cfg
                .local(share, kick_seed(self.seed, self.cfg.seed, i), stops[i]);
            let (plan, stats) = local::improve(root, start, &cfg);
            self.count(&stats);
            polished.push(plan);
        }
        if relink > 0
            && let Some(plan) = self.relink(root, &polished, relink, n_starts, end)
        {
            polished.push(plan);
        }
        let out = best_of(&polished).clone();
        self.last.polish.gain = out.reward - from;
        out
    }

    /// Path relinking between the two best of `polished` with `budget` replayed plans (module
    /// docs), its local search seeded as start `start`; the plan it ends with, if it is a complete
    /// plan.
    fn relink(
        &mut self,
        root: &AdrEnv,
        polished: &[Plan],
        budget: usize,
        start: usize,
        end: Option<Instant>,
    ) -> Option<Plan> {
        // the two of most reward (ties: the earlier)
        let mut order: Vec<&Plan> = polished.iter().collect();
        order.sort_by(|a, b| b.reward.total_cmp(&a.reward));
        let (a, b) = (&order[0].actions, &order[1].actions);
        let n = root.n_debris();
        let mut used = 0;
        let mut best: Option<(Vec<usize>, local::Value)> = None;
        for child in local::crossovers(a, b, n)
            .into_iter()
            .chain(local::crossovers(b, a, n))
        {
            if used >= budget || end.is_some_and(|e| Instant::now() >= e) {
                break;
            }
            used += 1;
            let (c, v) = local::replayed(root, &child);
            if c == *a || c == *b {
                continue;
            }
            if best.as_ref().is_none_or(|(_, kept)| v.better_than(*kept)) {
                best = Some((c, v));
            }
        }
        self.last.polish.evals += used;
        let (actions, v) = best?;
        let child = Plan {
            actions,
            reward: v.reward,
        };
        let cfg = self.cfg.local(
            budget - used,
            kick_seed(self.seed, self.cfg.seed, start),
            end,
        );
        let (plan, stats) = local::improve(root, child, &cfg);
        self.count(&stats);
        // the local search returns a start it cannot better as it came, and a crossing's
        // replay need not end the episode
        root.play_out(&plan.actions)
            .is_ok_and(|(_, end)| end.is_done())
            .then_some(plan)
    }

    /// Per action, the reward of the best complete plan the last search's beams saw starting
    /// with it, the played action at the played plan's reward at least, −∞ on those not tried.
    fn first_rewards(&self, d: &Decided) -> Vec<f64> {
        let mut r = vec![f64::NEG_INFINITY; d.n_actions];
        for (&a, q) in &self.firsts {
            r[a] = q.reward;
        }
        if let Some(a) = d.first {
            r[a] = r[a].max(d.reward);
        }
        r
    }

    /// The best complete plan the last search's beams saw per first action (both beams with
    /// `greedy_width`; before any local search).
    pub fn first_plans(&self) -> &BTreeMap<usize, Plan> {
        &self.firsts
    }

    /// Add one local search's counts to the last search's.
    fn count(&mut self, stats: &LocalStats) {
        let p = &mut self.last.polish;
        p.evals += stats.evals;
        p.accepted += stats.accepted;
        p.kicks += stats.kicks;
        p.bounded += stats.bounded;
        p.lagged += stats.lagged;
        p.out_of_time += stats.out_of_time;
    }
}

/// The kick seed of start `start` of an episode of seed `episode` under `BeamConfig::seed`
/// `restart`: the episode's seed plus the start's index when `restart` is 0 (as before the
/// parameter existed), and `restart` spread by an odd constant otherwise, so that restart 1 of
/// one field is not start 1, or restart 0, of another.
fn kick_seed(episode: u64, restart: u64, start: usize) -> u64 {
    episode
        .wrapping_add(restart.wrapping_mul(0x9E37_79B9_7F4A_7C15))
        .wrapping_add(start as u64)
}

/// Whether a plan of `reward` starting with `a` beats the one `by_first` holds for `a` (by more
/// than 1e-9; of equal reward the first seen stays), or it holds none.
fn improves(by_first: &BTreeMap<usize, Plan>, a: usize, reward: f64) -> bool {
    by_first.get(&a).is_none_or(|p| reward > p.reward + 1e-9)
}

/// Weights scaled to sum to 1 (all zeros stay zeros), as `f32`.
fn normalized(w: Vec<f64>) -> Vec<f32> {
    let z: f64 = w.iter().sum();
    w.iter()
        .map(|&x| (x / z.max(f64::MIN_POSITIVE)) as f32)
        .collect()
}

/// The plan of most reward among `plans` (ties: the first).
fn best_of(plans: &[Plan]) -> &Plan {
    plans
        .iter()
        .reduce(|a, b| if b.reward > a.reward + 1e-9 { b } else { a })
        .expect("at least one plan")
}

/// Keep, among children with the same object, visited set, refuel count and refuel permission,
/// only those no other dominates (earlier or equal time and more or equal Δv left; of exact
/// equals, the first). Order is preserved.
fn drop_dominated(children: Vec<Node>) -> Vec<Node> {
    let mut groups: HashMap<(usize, usize, bool, Vec<bool>), Vec<usize>> = HashMap::new();
    let mut alive = vec![true; children.len()];
    for (i, c) in children.iter().enumerate() {
        let e = &c.env;
        let key = (
            e.current_object(),
            e.n_refuel(),
            e.since_refuel() > 0,
            e.visited().to_vec(),
        );
        let g = groups.entry(key).or_default();
        let (t, dv) = (e.t_s(), e.dv_rem_km_s());
        let dominated = g.iter().any(|&j| {
            let o = &children[j].env;
            o.t_s() <= t && o.dv_rem_km_s() >= dv
        });
        if dominated {
            alive[i] = false;
            continue;
        }
        g.retain(|&j| {
            let o = &children[j].env;
            let worse = t <= o.t_s() && dv >= o.dv_rem_km_s();
            if worse {
                alive[j] = false;
            }
            !worse
        });
        g.push(i);
    }
    children
        .into_iter()
        .zip(alive)
        .filter_map(|(c, a)| a.then_some(c))
        .collect()
}

impl Planner for Beam {
    fn begin_episode(&mut self, seed: u64) {
        self.cursor = None;
        self.decided = None;
        self.seed = seed;
    }

    fn act(&mut self, env: &AdrEnv) -> Option<usize> {
        self.decided = None;
        if !self.cfg.replan
            && let Some(a) = self.cursor.as_ref().and_then(|c| c.next(env))
        {
            return Some(a);
        }
        if !env.action_masks().iter().any(|&m| m) {
            return None;
        }
        let plan = self.search(env);
        self.decided = Some(Decided {
            first: plan.actions.first().copied(),
            reward: plan.reward,
            n_actions: env.n_actions(),
        });
        let cursor = PlanCursor::new(plan, env);
        let a = cursor.next(env);
        self.cursor = Some(cursor);
        a
    }

    /// At a decision that searched: uniform over the first actions the search found as good as
    /// the plan it plays (the best complete plan its beams saw starting with each; the played
    /// action included), so learning from the beam (`distill.target = "visits"`) does not pick
    /// one of equally good actions by the search's tie order. `None` at a decision that
    /// replayed the plan.
    fn last_policy(&self) -> Option<Vec<f32>> {
        let d = self.decided?;
        let r = self.first_rewards(&d);
        Some(normalized(
            r.iter()
                .map(|&x| if x >= d.reward - 1e-9 { 1.0 } else { 0.0 })
                .collect(),
        ))
    }

    /// The beam's value-weighted policy at a decision that searched: a softmax at
    /// [`BeamConfig::temp`] over the first actions by the best complete plan its beams saw
    /// after each (no prior: the beam has none), so a first action whose plan is a visit short
    /// of the best still gets a share, and one much worse next to none. `None` at a decision
    /// that replayed the plan.
    fn last_improved_policy(&self) -> Option<Vec<f32>> {
        let d = self.decided?;
        let r = self.first_rewards(&d);
        let top = r.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let t = self.cfg.temp.max(1e-9);
        Some(normalized(
            r.iter()
                .map(|&x| {
                    if x.is_finite() {
                        ((x - top) / t).exp()
                    } else {
                        0.0
                    }
                })
                .collect(),
        ))
    }
}

#[cfg(test)]
pub(super) mod tests_support {
    use super::*;

    pub fn node(env: AdrEnv, actions: Vec<usize>, reward: f64) -> Node {
        Node {
            env,
            actions,
            reward,
            completion: None,
        }
    }

    /// The action lists of the children [`drop_dominated`] keeps.
    pub fn dedup(children: Vec<Node>) -> Vec<Vec<usize>> {
        drop_dominated(children)
            .into_iter()
            .map(|n| n.actions)
            .collect()
    }
}
