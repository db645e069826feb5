//! Local search over complete plans: the `polish` step of [`beam`](super::beam).
//!
//! Given a complete plan from some state, the search tries small changes to it and keeps a
//! change when the replayed plan is better: more reward, or the same reward with more resource
//! slack left at the end (room for a later insertion). The changes, at every position of the
//! plan: insert a debris the plan does not visit; replace a debris by one it does not visit;
//! insert or remove a refuel; swap two neighbours; move one action up to [`RELOCATE_SPAN`]
//! places earlier or later; with [`LocalConfig::refuel_pairs`], insert a refuel followed by one
//! of the debris cheapest to reach from the station (a refuel alone costs reward, so without
//! the pair no change the search takes ever adds a refuel).
//!
//! A changed plan is replayed from the position of its first change (the states before it are
//! kept) with [`Replay`], which evaluates only the transfers the plan takes. An action that a
//! change has made invalid is dropped from the plan ("repair"), so one change can trade a visit
//! for a cheaper one and the slack that buys. Transfers depend on the time they start, so every
//! action after a change is re-evaluated; nothing is assumed about costs beyond sound bounds:
//! where a replay would be rejected at its first dropped debris, and the least Δv and duration
//! of the pairs ahead ([`Replay::must_fail`]) already show that a debris must drop, the change
//! is rejected at that step without replaying the rest (counted as replayed: the same search,
//! in less time). The bound is asked after every step past the changed actions, in constant
//! time from sums of the plan's pairs kept with the plan ([`Replay::exceeds`]); against asking
//! it after the first action alone, that took 5.5 % off the instructions of the all-round row
//! (callgrind, two held-out nominal fields, the same plans). The transfers costed are kept in
//! a [`TransferMemo`]: a change tried again after a change accepted further on replays the
//! same steps up to there, and about 60 % of the lookups are answered from it (the same
//! search again, in about a quarter less time). A whole scan of the plan is recalled the same
//! way: a scan is a function of the plan, the kind of change and the position it starts from,
//! so a scan asked again (after a kick the descent often comes back to a plan it has scanned,
//! most often the local optimum it was kicked from) adds the counts the first one did and
//! applies its change without a replay. On held-out nominal cases that answered 14-33 % of
//! the replayed plans counted (the same search to the plan and the count, in 0.7-0.9x the
//! time; `Search::scan`).
//! A change whose replay was rejected is answered from a record of that rejection while the
//! plan's actions it depended on are the same (`Tried`): the same search, in about 0.96x the
//! instructions (four held-out nominal fields).
//!
//! With [`LocalConfig::lag`], a replay is also given up at the first of the plan's own actions
//! that it reaches more than `lag` hours later than the plan did (counted as replayed). That
//! is a heuristic, not a bound: a later chaser can still catch up, as phasing times differ from
//! one transfer to the next, and such a change is then missed. On held-out nominal fields a
//! lag of 6 hours took about a quarter off the time of the all-round row's search at the same
//! visits within noise, 3 hours missed too much, and on reduced-fuel missions even 20 hours
//! lost visits (`configs/planners.toml`). With [`LocalConfig::lag_poorer`], only the lagging
//! replays that also have no more Δv left than the plan had at that action are given up: on
//! the same held-out fields that cut changed no plan (nominal and reduced fuel, 160 cases) and
//! took about as much time off as the plain lag (median 0.75× the row's seconds).
//!
//! The descent takes changes that add reward first, anywhere in the plan (tried from the
//! plan's end back to its start: a late change replays less and disturbs less), and a change that
//! only adds slack when there is none (a slack change early in the plan can shift the timing of
//! everything after it and close an insertion that was open).
//!
//! At a local optimum (a whole pass over the plan without a better change) a ruin-and-recreate
//! kick removes 1 to `kick` consecutive actions of the last accepted plan at a random place, and
//! the descent runs again from there. A kicked descent that ends with the best reward is
//! accepted even at less slack (a walk over the plateau); the best plan seen is the result. The
//! budget counts replayed plans (recalled scans counted as the replays they stand for) and the
//! kicks draw from a seeded generator, so the result depends on the seed and the budget, never
//! on the machine's speed. Only a search given a clock to stop at as well ([`LocalConfig::stop`],
//! the beam's `deadline`) depends on it, where the clock stops it first.

use std::collections::HashMap;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::env::{AdrEnv, Replay, TransferMemo};
use crate::orbit::HOUR_S;
use crate::search::Plan;

/// A search's [`TransferMemo`] has `2^MEMO_BITS` slots (640 KiB). Timed on the polished
/// beam's held-out nominal cases (seeds 5000–5007, 800 000 replayed plans, one thread),
/// interleaved with the search without a memo: medians 0.67–0.76× and 0.76–0.83× its time
/// in two rounds for 2^12 to 2^15 slots, within noise of each other; 2^16 slots gained
/// nothing over 2^14, and 2^20 was slower than 2^12 (its lookups miss the cache).
const MEMO_BITS: u32 = 14;

/// A search with a [`LocalConfig::stop`] reads the clock again after at least this many
/// replayed plans (each takes well under a microsecond to a few, so the clock costs nothing
/// and is read every few hundred microseconds at most).
pub const CLOCK_EVERY: usize = 256;

/// Moves of one action are tried up to this many places away.
pub const RELOCATE_SPAN: usize = 6;

/// Local search settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LocalConfig {
    /// Changed plans replayed at most (0: no local search).
    pub evals: usize,
    /// Most consecutive actions a kick removes.
    pub kick: usize,
    /// Seed of the kicks.
    pub seed: u64,
    /// Insertions and replacements at a position try only the `near` unvisited debris
    /// cheapest to reach from there (greedy-ratio's cost); 0: every unvisited debris.
    pub near: usize,
    /// Also try, as one change that can add reward, a refuel followed by one of the `near`
    /// unvisited debris cheapest to reach from the station (with `near > 0`).
    pub refuel_pairs: bool,
    /// Give up a replay at the first of the plan's own actions it reaches more than this many
    /// hours after the plan did (module docs; 0: never).
    pub lag: f64,
    /// With `lag`, give up only the lagging replays that also have no more Δv left than the
    /// plan had at that action (module docs).
    pub lag_poorer: bool,
    /// Also stop at this instant (`None`: the budget alone). The clock is read between
    /// positions of a scan and between kicks, once at least [`CLOCK_EVERY`] replayed plans have
    /// been counted since it was last read, so the search runs past the instant by at most that
    /// many replays and one position's changes (well under a millisecond here; 0.901 s for a
    /// beam's `deadline` of 0.9 s, the episode's play-out included). A search stopped by the
    /// clock depends on the machine's speed, unlike one stopped by its budget.
    pub stop: Option<Instant>,
}

impl Default for LocalConfig {
    fn default() -> Self {
        LocalConfig {
            evals: 0,
            kick: 3,
            seed: 0,
            near: 0,
            refuel_pairs: false,
            lag: 0.0,
            lag_poorer: false,
            stop: None,
        }
    }
}

/// What one local search did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LocalStats {
    /// Changed plans replayed.
    pub evals: usize,
    /// Changes kept.
    pub accepted: usize,
    /// Kicks made.
    pub kicks: usize,
    /// Of the changed plans counted in `evals`, those rejected by the bounds of
    /// [`Replay::must_fail`] before their replay reached a dropped debris.
    pub bounded: usize,
    /// Of the changed plans counted in `evals`, those given up for their lag
    /// ([`LocalConfig::lag`]).
    pub lagged: usize,
    /// Of the changed plans counted in `evals`, those of scans recalled instead of run again
    /// (a scan of a plan it had scanned before from the same place: the same changes, the same
    /// outcome).
    pub recalled: usize,
    /// Of the changed plans counted in `evals`, those rejected from the record of the same
    /// change's earlier rejection instead of replayed (`Tried`).
    pub repeated: usize,
    /// Reward gained over the starting plan.
    pub gain: f64,
    /// Searches stopped by the clock ([`LocalConfig::stop`]) before their budget was spent.
    pub out_of_time: usize,
}

impl LocalStats {
    /// What a scan added to the counts of its replays (`after` less `self`).
    fn spent_until(&self, after: &LocalStats) -> Spent {
        Spent {
            evals: after.evals - self.evals,
            accepted: after.accepted - self.accepted,
            bounded: after.bounded - self.bounded,
            lagged: after.lagged - self.lagged,
        }
    }

    fn add(&mut self, s: &Spent) {
        self.evals += s.evals;
        self.accepted += s.accepted;
        self.bounded += s.bounded;
        self.lagged += s.lagged;
        self.recalled += s.evals;
    }
}

/// The counts one scan added ([`LocalStats`]).
#[derive(Clone, Copy, Debug)]
struct Spent {
    evals: usize,
    accepted: usize,
    bounded: usize,
    lagged: usize,
}

/// A scan as [`Search::scan`] ran it: the plan scanned, which changes and from where.
#[derive(PartialEq, Eq, Hash)]
struct ScanKey {
    plan: Vec<usize>,
    gain: bool,
    first: usize,
}

/// What that scan did: its counts, and the change it applied (the position it returns and
/// the plan after it), if any.
struct ScanRecord {
    spent: Spent,
    found: Option<(usize, Vec<usize>)>,
}

/// What the local search compares plans by: reward, then end slack.
#[derive(Clone, Copy, Debug)]
pub struct Value {
    /// The plan's summed reward.
    pub reward: f64,
    /// The resource slack it ends with ([`Replay::slack`](crate::env::Replay::slack)).
    pub slack: f64,
}

impl Value {
    /// More reward, or the same reward (to 1e-9) and more slack.
    pub fn better_than(self, o: Value) -> bool {
        self.reward > o.reward + 1e-9
            || (self.reward > o.reward - 1e-9 && self.slack > o.slack + 1e-12)
    }
}

/// A plan with the state before each of its actions.
struct Current<'a> {
    plan: Vec<usize>,
    /// `states[p]`: the state before `plan[p]`; `states[plan.len()]`: the end.
    states: Vec<Replay<'a>>,
    /// Reward collected before `plan[p]`.
    gained: Vec<f64>,
    /// Debris among `plan[p..]`.
    debris_after: Vec<usize>,
    /// `chain[p]`: the least Δv and least duration ([`Replay::least`]) of the pairs from
    /// `plan[p]` on through the debris that follow it, up to the next refuel or the end
    /// (`(0, 0)` when a refuel or the end comes next), for [`Search::tail_must_fail`].
    chain: Vec<(f64, f64)>,
    /// `reach[p]`: the debris valid at `states[p]`, cheapest first by greedy-ratio's cost
    /// ([`Reach`]), once a search with [`LocalConfig::near`] has asked (kept while `states[p]`
    /// is).
    reach: Vec<Option<Reach>>,
    /// The same from the station after a refuel at `states[p]`, with the state after that
    /// refuel (`None` inside where that refuel is invalid), once asked
    /// ([`LocalConfig::refuel_pairs`]).
    reach_refuel: Vec<Option<Option<(Replay<'a>, Reach)>>>,
    /// `chain_end[p]`: where the pairs summed in `chain[p]` end, the first index after `p`
    /// that holds a refuel, or the plan's length.
    chain_end: Vec<usize>,
    /// `tried[p]`: the changes at `p` whose replays were rejected ([`Tried`]), each kept while
    /// the plan's actions its rejection depended on are.
    tried: Vec<Vec<Tried>>,
}

/// A change at a position whose replay was rejected, and what that rejection depended on.
///
/// A replay is a function of the state at the change's position, the change's head and the
/// plan's actions it steps; its rejection at a step also reads the plan's pairs that
/// [`Search::tail_must_fail`] sums from there, and the reward needed against the reward
/// the replay could still reach. The record keeps the first `upto` actions of the plan that
/// the first two depend on (the state at the position is a function of the actions before
/// it), and the count of debris the replay had dropped by then. While those actions are the
/// same, the same change asked again replays the same steps to the same point (or is
/// rejected sooner), where the same test decides it against the reward needed now: when that
/// test still rejects it, nothing is replayed. That is the same search to the plan and every
/// count but [`LocalStats::bounded`] (a rejection that comes sooner, when less reward can
/// be spared, can be a drop where the record's was the bound) and
/// [`LocalStats::repeated`] (tested).
///
/// Why it pays: after a change is accepted, or a kick rebuilds the plan from some position,
/// the scans try again the changes before it, and most of their replays were rejected at a
/// dropped debris a few steps on, before they reached what changed. The transfer memo
/// answers most of such a replay's steps already, so the time saved is less than the steps
/// (the first nominal field of seed 7000, the 1 600 000-plan row: about a quarter of the
/// changes tried and 40 % of the replayed steps, 4 % of the instructions).
#[derive(Clone)]
struct Tried {
    /// The head's actions (the first `head_len`).
    head: [u16; TRIED_HEAD],
    head_len: u8,
    /// The first of the plan's actions after the head.
    rest: u32,
    /// How many of the plan's first actions the rejection depended on.
    upto: u32,
    /// Debris dropped before the rejecting test (with the drop that failed it, for a drop).
    drops: u8,
    /// Rejected by the bound after a valid step (else at a dropped debris).
    bound: bool,
}

/// The longest head a change makes (a move of [`RELOCATE_SPAN`] places and the action moved).
const TRIED_HEAD: usize = RELOCATE_SPAN + 1;

impl Tried {
    /// `head` as a record's key; `None` when it is longer than [`TRIED_HEAD`] or holds an
    /// action above `u16` (not recorded).
    fn key(head: &[usize]) -> Option<[u16; TRIED_HEAD]> {
        if head.len() > TRIED_HEAD {
            return None;
        }
        let mut k = [0u16; TRIED_HEAD];
        for (x, &a) in k.iter_mut().zip(head) {
            *x = u16::try_from(a).ok()?;
        }
        Some(k)
    }

    /// Whether the record still holds once the plan's actions from `p` on may change.
    fn kept_before(&self, p: usize) -> bool {
        self.upto as usize <= p
    }

    fn is(&self, head: &[u16; TRIED_HEAD], len: usize, rest: usize) -> bool {
        self.rest as usize == rest && usize::from(self.head_len) == len && self.head == *head
    }

    /// Whether a replay reaching the record's test with `reach` (the most reward it could end
    /// with before any drop) rejects the change at `need`: the replay's own arithmetic.
    fn rejects(&self, mut reach: f64, visit: f64, need: f64) -> bool {
        for _ in 0..self.drops {
            reach -= visit;
        }
        if self.bound {
            reach - visit < need
        } else {
            reach < need
        }
    }
}

impl<'a> Current<'a> {
    /// Replay `actions` from `root`, dropping those that are invalid where they come.
    fn new(root: &Replay<'a>, actions: &[usize], memo: &mut TransferMemo<'a>) -> Self {
        let mut c = Current {
            plan: Vec::with_capacity(actions.len()),
            states: vec![root.clone()],
            gained: vec![0.0],
            debris_after: Vec::new(),
            chain: Vec::new(),
            reach: vec![None],
            reach_refuel: vec![None],
            chain_end: Vec::new(),
            tried: vec![Vec::new()],
        };
        c.extend(actions, memo);
        c
    }

    fn extend(&mut self, actions: &[usize], memo: &mut TransferMemo<'a>) {
        for &a in actions {
            let mut s = self.states.last().expect("root state").clone();
            if let Some(r) = s.step_memo(a, memo) {
                self.plan.push(a);
                self.gained.push(self.gained.last().expect("root") + r);
                self.states.push(s);
                self.reach.push(None);
                self.reach_refuel.push(None);
                self.tried.push(Vec::new());
            }
        }
        let (root, len) = (&self.states[0], self.plan.len());
        let n = root.n_debris();
        self.debris_after.clear();
        self.debris_after.resize(len + 1, 0);
        self.chain.clear();
        self.chain.resize(len + 1, (0.0, 0.0));
        self.chain_end.clear();
        self.chain_end.resize(len + 1, len);
        for q in (0..len).rev() {
            self.debris_after[q] = self.debris_after[q + 1] + usize::from(self.plan[q] < n);
            match self.plan.get(q + 1) {
                Some(&b) if b < n => {
                    let (ldv, ldt) = root.least(self.plan[q], b);
                    let (dv, dt) = self.chain[q + 1];
                    self.chain[q] = (ldv + dv, ldt + dt);
                    self.chain_end[q] = self.chain_end[q + 1];
                }
                _ => self.chain_end[q] = q + 1,
            }
        }
    }

    /// Keep the first `p` actions and replay `actions` after them.
    fn rebuild_from(&mut self, p: usize, actions: &[usize], memo: &mut TransferMemo<'a>) {
        self.plan.truncate(p);
        self.states.truncate(p + 1);
        self.gained.truncate(p + 1);
        self.reach.truncate(p + 1);
        self.reach_refuel.truncate(p + 1);
        self.tried.truncate(p + 1);
        for t in &mut self.tried {
            t.retain(|e| e.kept_before(p));
        }
        self.extend(actions, memo);
    }

    /// The plan's first `p` actions and their states, with what is kept of them (the start of
    /// a kicked plan, which [`extend`](Self::extend) then continues).
    fn prefix(&self, p: usize) -> Self {
        Current {
            plan: self.plan[..p].to_vec(),
            states: self.states[..=p].to_vec(),
            gained: self.gained[..=p].to_vec(),
            debris_after: Vec::new(),
            chain: Vec::new(),
            reach: self.reach[..=p].to_vec(),
            reach_refuel: self.reach_refuel[..=p].to_vec(),
            chain_end: Vec::new(),
            tried: self.tried[..=p]
                .iter()
                .map(|t| t.iter().filter(|e| e.kept_before(p)).cloned().collect())
                .collect(),
        }
    }

    fn value(&self) -> Value {
        Value {
            reward: *self.gained.last().expect("root"),
            slack: self.states.last().expect("root").slack(),
        }
    }
}

/// The debris valid at a state `from`, cheapest first by greedy-ratio's cost (ties: the lower
/// index), as far as a plan through `from` asks: only the debris that the plan leaves out are
/// the insertion and replacement candidates, so those the plan visits after `from` are costed
/// only once a later plan leaves them out. The order among the costed debris is the order of
/// all of them, so the candidates are the same as from a full ranking (the transfers costed
/// at such a state are about half as many).
#[derive(Clone)]
struct Reach {
    /// (cost, debris) of the valid debris costed so far, cheapest first.
    order: Vec<(f64, usize)>,
    /// Debris not visited at `from` and not costed yet.
    pending: Vec<usize>,
}

impl Reach {
    /// The order at `from` of the debris that the plan ending at `end` leaves out.
    fn new(from: &Replay<'_>, end: &Replay<'_>, memo: &mut TransferMemo<'_>) -> Self {
        let n = from.n_debris();
        let mut r = Reach {
            order: Vec::with_capacity(n),
            pending: Vec::with_capacity(n),
        };
        for d in 0..n {
            if from.visited(d) {
                continue;
            }
            if end.visited(d) {
                r.pending.push(d);
            } else if let Some(c) = from.ratio_cost_memo(d, memo) {
                r.order.push((c, d));
            }
        }
        r.order.sort_unstable_by(Self::cheaper);
        r
    }

    fn cheaper(a: &(f64, usize), b: &(f64, usize)) -> std::cmp::Ordering {
        a.0.total_cmp(&b.0).then(a.1.cmp(&b.1))
    }

    /// Append to `out` the first `near` debris, cheapest first from `from` (the state this
    /// order was made at), that the plan ending at `end` leaves out; the pending debris it
    /// leaves out are costed first.
    fn nearest(
        &mut self,
        from: &Replay<'_>,
        end: &Replay<'_>,
        near: usize,
        memo: &mut TransferMemo<'_>,
        out: &mut Vec<usize>,
    ) {
        let order = &mut self.order;
        self.pending.retain(|&d| {
            if end.visited(d) {
                return true;
            }
            if let Some(c) = from.ratio_cost_memo(d, memo) {
                let at = order.partition_point(|x| Self::cheaper(x, &(c, d)).is_lt());
                order.insert(at, (c, d));
            }
            false
        });
        out.extend(
            self.order
                .iter()
                .map(|&(_, d)| d)
                .filter(|&d| !end.visited(d))
                .take(near),
        );
    }
}

/// The search's working buffers and budget.
struct Search<'a> {
    scratch: Replay<'a>,
    /// The transfers of this field and mission costed so far (most of a search's repeat).
    memo: TransferMemo<'a>,
    head: Vec<usize>,
    /// The unvisited debris tried at a position.
    cands: Vec<usize>,
    near: usize,
    refuel_pairs: bool,
    stats: LocalStats,
    budget: usize,
    /// The rewards of a visit and of a refuel.
    visit: f64,
    refuel: f64,
    /// [`LocalConfig::lag`] in seconds (+∞: never).
    lag_s: f64,
    /// [`LocalConfig::lag_poorer`].
    lag_poorer: bool,
    /// The scans run so far and what they did ([`scan`](Self::scan)); `None`: every scan runs.
    scans: Option<HashMap<ScanKey, ScanRecord>>,
    /// Whether rejections are recorded and answered from the record ([`Tried`]).
    tried: bool,
    /// [`LocalConfig::stop`].
    stop: Option<Instant>,
    /// The count of replayed plans at which the clock is read next.
    next_clock: usize,
}

impl<'a> Search<'a> {
    /// Value of `cur` with its actions from `p` on replaced by `head` then `cur.plan[rest..]`;
    /// `None` when `head`'s first action is invalid at `p` (the change would be a no-op), when
    /// the replay can no longer reach `need` reward (each dropped debris lowers what it can
    /// reach; the rest of the replay is skipped), when it falls more than the lag behind the
    /// plan ([`LocalConfig::lag`]), or when the budget is spent. A rejection is recorded in
    /// `cur.tried`, and a change rejected before is answered from there when it can be
    /// ([`Tried`]).
    fn try_change(
        &mut self,
        cur: &mut Current<'a>,
        p: usize,
        rest: usize,
        need: f64,
    ) -> Option<Value> {
        if self.stats.evals >= self.budget {
            return None;
        }
        self.scratch.clone_from(&cur.states[p]);
        let n = self.scratch.n_debris();
        let visit = self.visit;
        let mut reward = cur.gained[p];
        // the most reward the replay can still end with (refuels only cost; without a positive
        // visit reward there is no such bound)
        let mut reach = if visit > 0.0 && self.refuel <= 0.0 {
            reward
                + visit
                    * (self.head.iter().filter(|&&a| a < n).count() + cur.debris_after[rest]) as f64
        } else {
            f64::INFINITY
        };
        let h = self.head.len();
        // without the bound on the reward there is nothing to reject by
        let key = (self.tried && reach < f64::INFINITY)
            .then(|| Tried::key(&self.head))
            .flatten();
        // the record of this change, if any: the one a rejection below replaces
        let found = key.and_then(|k| cur.tried[p].iter().position(|e| e.is(&k, h, rest)));
        if let Some(e) = found.map(|i| &cur.tried[p][i])
            && e.rejects(reach, visit, need)
        {
            self.stats.evals += 1;
            self.stats.repeated += 1;
            self.stats.bounded += usize::from(e.bound);
            return None;
        }
        let record = |cur: &mut Current<'a>, upto: usize, drops: u8, bound: bool| {
            let Some(head) = key else { return };
            let e = Tried {
                head,
                head_len: h as u8,
                rest: rest as u32,
                upto: upto as u32,
                drops,
                bound,
            };
            match found {
                Some(i) => cur.tried[p][i] = e,
                None => cur.tried[p].push(e),
            }
        };
        let mut drops = 0u8;
        for i in 0..h + (cur.plan.len() - rest) {
            let a = if i < h {
                self.head[i]
            } else {
                cur.plan[rest + i - h]
            };
            match self.scratch.step_memo(a, &mut self.memo) {
                Some(r) => {
                    reward += r;
                    // past the head, step i took the plan's own action rest + i - h
                    if i >= h && self.lags(cur, rest + i - h + 1) {
                        self.stats.evals += 1;
                        self.stats.lagged += 1;
                        return None;
                    }
                    // the replay would end at its first dropped debris when that drop already
                    // leaves `need` out of reach; and when the bounds say a debris among the
                    // next ones must drop, it is judged now, as that replay would judge it
                    // (at every step past the head and at its first and last action: the
                    // steps inside a longer head would each sum the rest of it)
                    if reach - visit < need
                        && (i == 0 || i + 1 >= self.head.len())
                        && self.tail_must_fail(cur, i + 1, rest)
                    {
                        self.stats.evals += 1;
                        self.stats.bounded += 1;
                        // the bound read the plan's pairs from its action j on to the end of
                        // that chain (past the head: the action just stepped; in it: the
                        // first after the head), or only that action j is no debris
                        let j = if i >= h { rest + i - h } else { rest };
                        let upto = match cur.plan.get(j) {
                            Some(&b) if i >= h || b < n => cur.chain_end[j] + 1,
                            _ => j + 1,
                        };
                        record(cur, upto, drops, true);
                        return None;
                    }
                }
                None if i == 0 => return None,
                None if a < n => {
                    reach -= visit;
                    drops = drops.saturating_add(1);
                    if reach < need {
                        self.stats.evals += 1;
                        // the steps so far: the head's, then the plan's up to this one
                        let upto = if i < h { p } else { rest + i - h + 1 };
                        record(cur, upto, drops, false);
                        return None;
                    }
                }
                None => {}
            }
        }
        self.stats.evals += 1;
        Some(Value {
            reward,
            slack: self.scratch.slack(),
        })
    }

    /// Whether the scratch state, a replay's step onto one of the plan's own actions, lags
    /// `cur.states[j]`, the plan's state after that action ([`LocalConfig::lag`]); without a
    /// lag, never (and that state is not read).
    #[inline]
    fn lags(&self, cur: &Current<'a>, j: usize) -> bool {
        if self.lag_s == f64::INFINITY {
            return false;
        }
        let plan = &cur.states[j];
        self.scratch.t_s() > plan.t_s() + self.lag_s
            && !(self.lag_poorer && self.scratch.dv_rem_km_s() > plan.dv_rem_km_s())
    }

    /// Whether the replay of `head` then `cur.plan[rest..]`, at the scratch state its first
    /// `done` actions reached (the last of them valid: the chaser is on it), must meet a debris
    /// that is not valid where it comes, up to the first refuel: [`Replay::must_fail`]'s
    /// bound, with the plan's part of the sums kept in `cur.chain`. Past the head, where the
    /// chaser is on the plan's own previous action, that is one kept sum; in the head, its
    /// actions are summed.
    #[inline]
    fn tail_must_fail(&self, cur: &Current<'a>, done: usize, rest: usize) -> bool {
        let h = self.head.len();
        if done > h {
            // the chaser is on plan[j - 1], and the pairs from it on are summed in chain[j - 1]
            return self.scratch.exceeds(cur.chain[rest + done - h - 1]);
        }
        let r = &self.scratch;
        let n = r.n_debris();
        let (mut at, mut sum) = (r.at(), (0.0, 0.0));
        if done < h {
            for &a in &self.head[done..] {
                if a >= n {
                    return r.exceeds(sum);
                }
                let (dv, dt) = r.least(at, a);
                sum = (sum.0 + dv, sum.1 + dt);
                at = a;
            }
        }
        let j = rest + done.saturating_sub(h);
        match cur.plan.get(j) {
            Some(&next) if next < n => {
                let (dv, dt) = r.least(at, next);
                let (cdv, cdt) = cur.chain[j];
                r.exceeds((sum.0 + dv + cdv, sum.1 + dt + cdt))
            }
            _ => r.exceeds(sum),
        }
    }

    /// The first better change at position `p`, applied to `cur`; whether there was one. With
    /// `gain`, only changes that add reward count, and only those that can: insertions and the
    /// removal of a refuel.
    fn improve_at(&mut self, cur: &mut Current<'a>, p: usize, gain: bool) -> bool {
        let now = cur.value();
        let len = cur.plan.len();
        let n = cur.states[0].n_debris();
        let accept = |v: Value| {
            if gain {
                v.reward > now.reward + 1e-9
            } else {
                v.better_than(now)
            }
        };
        // the least final reward that can be accepted
        let need = if gain {
            now.reward + 1e-9
        } else {
            now.reward - 1e-9
        };
        let apply = |s: &mut Self, cur: &mut Current<'a>, rest: usize| -> bool {
            match s.try_change(cur, p, rest, need) {
                Some(v) if accept(v) => {
                    let mut tail = std::mem::take(&mut s.head);
                    tail.extend_from_slice(&cur.plan[rest..]);
                    cur.rebuild_from(p, &tail, &mut s.memo);
                    tail.clear();
                    s.head = tail;
                    s.stats.accepted += 1;
                    true
                }
                _ => false,
            }
        };
        // the debris the plan does not visit, all or the `near` cheapest to reach from `p`
        let mut cands = std::mem::take(&mut self.cands);
        cands.clear();
        let end = &cur.states[len];
        if self.near == 0 {
            cands.extend((0..n).filter(|&d| !end.visited(d)));
        } else {
            let (memo, from) = (&mut self.memo, &cur.states[p]);
            let reach = cur.reach[p].get_or_insert_with(|| Reach::new(from, end, memo));
            reach.nearest(from, end, self.near, memo, &mut cands);
        }
        let mut found = self.change_at(cur, p, gain, &cands, accept, &apply);
        if !found && gain && self.refuel_pairs && self.near > 0 {
            found = self.refuel_pair_at(cur, p, &mut cands, apply);
        }
        self.cands = cands;
        found
    }

    /// A refuel at `p` followed by one of the `near` unvisited debris cheapest to reach from
    /// the station then ([`LocalConfig::refuel_pairs`]); whether one was applied.
    fn refuel_pair_at(
        &mut self,
        cur: &mut Current<'a>,
        p: usize,
        cands: &mut Vec<usize>,
        apply: impl Fn(&mut Self, &mut Current<'a>, usize) -> bool,
    ) -> bool {
        let n = cur.states[0].n_debris();
        let (states, reach) = (&cur.states, &mut cur.reach_refuel);
        let (end, memo) = (&states[states.len() - 1], &mut self.memo);
        // `None` when the refuel is not valid at `p`; made once per kept state either way
        let at_station = reach[p].get_or_insert_with(|| {
            let mut s = states[p].clone();
            s.step_memo(n, memo).map(|_| {
                let r = Reach::new(&s, end, memo);
                (s, r)
            })
        });
        cands.clear();
        if let Some((from, reach)) = at_station {
            reach.nearest(from, end, self.near, memo, cands);
        }
        for &d in cands.iter() {
            self.head.clear();
            self.head.extend([n, d]);
            if apply(self, cur, p) {
                return true;
            }
        }
        false
    }

    /// [`improve_at`](Self::improve_at)'s changes at `p` with the debris `cands`.
    fn change_at(
        &mut self,
        cur: &mut Current<'a>,
        p: usize,
        gain: bool,
        cands: &[usize],
        accept: impl Fn(Value) -> bool,
        apply: &impl Fn(&mut Self, &mut Current<'a>, usize) -> bool,
    ) -> bool {
        let len = cur.plan.len();
        let n = cur.states[0].n_debris();
        // insert a debris the plan does not visit, or a refuel
        for d in cands.iter().copied().chain([n]) {
            self.head.clear();
            self.head.push(d);
            if apply(self, cur, p) {
                return true;
            }
        }
        if p >= len {
            return false;
        }
        let a = cur.plan[p];
        if a == n {
            // remove the refuel (the next action is the first to test)
            self.head.clear();
            if p + 1 < len {
                self.head.push(cur.plan[p + 1]);
                if apply(self, cur, p + 2) {
                    return true;
                }
            } else if self.stats.evals < self.budget {
                self.stats.evals += 1;
                let v = Value {
                    reward: cur.gained[p],
                    slack: cur.states[p].slack(),
                };
                if accept(v) {
                    cur.rebuild_from(p, &[], &mut self.memo);
                    self.stats.accepted += 1;
                    return true;
                }
            }
        }
        if gain {
            return false;
        }
        if a < n {
            // replace the debris by one the plan does not visit
            for &d in cands {
                self.head.clear();
                self.head.push(d);
                if apply(self, cur, p + 1) {
                    return true;
                }
            }
        }
        // move the action later, by 1 (a swap) to RELOCATE_SPAN places
        for q in p + 2..=(p + 1 + RELOCATE_SPAN).min(len) {
            self.head.clear();
            self.head.extend_from_slice(&cur.plan[p + 1..q]);
            self.head.push(a);
            if apply(self, cur, q) {
                return true;
            }
        }
        // move a later action here, from 2 to RELOCATE_SPAN places on
        for q in p + 2..(p + 1 + RELOCATE_SPAN).min(len) {
            self.head.clear();
            self.head.push(cur.plan[q]);
            self.head.extend_from_slice(&cur.plan[p..q]);
            if apply(self, cur, q + 1) {
                return true;
            }
        }
        false
    }

    /// One scan over the positions of `cur` for the first better change; the position where it
    /// found one. Changes that add reward (`gain`) are tried from the plan's end back to its
    /// start; the others cyclically from `start` on.
    ///
    /// Why the end first: a change late in the plan replays only a short tail, so it costs
    /// less, and it moves the timing of fewer transfers, so it fails less often. Scanning from
    /// the start spent most of the budget on early insertions after every accepted change. On
    /// held-out fields (seeds 5000-5039, nominal / time / fuel, the network-completion beam of
    /// width 4 with `near = 5`) the end-first order gave 28.55 / 16.02 / 20.57 visits against
    /// 28.32 / 15.90 / 20.38 at 100 000 replayed plans, and 29.23 / 16.15 / 20.80 against
    /// 28.85 / 16.00 / 20.62 at 400 000, in about the same time; scanning the slack changes
    /// from the end too was worse (28.98 / 16.10 / 20.73 at 400 000), and so was resuming the
    /// gain scan where it last succeeded (29.10 / 16.15 / 20.77).
    ///
    /// A scan is a function of the plan, the kind of change and the first position (the
    /// replays, the bounds and the candidates all follow from the plan's states; the kicks'
    /// generator is not used), so a scan that ran to its end within the budget is recorded,
    /// and the same scan asked again is answered from the record: its counts added, its change
    /// applied, no transfer costed. That is the same search to the plan and to every count but
    /// [`LocalStats::recalled`] (tested), in less time: after a kick, the descent often comes
    /// back to a plan it has scanned, most often the local optimum it was kicked from. A record
    /// that the budget left could not cover is not used (the scan runs, and stops where the
    /// budget does).
    fn scan(&mut self, cur: &mut Current<'a>, gain: bool, start: usize) -> Option<usize> {
        let len = cur.plan.len();
        let first = if gain {
            len
        } else if start > len {
            0
        } else {
            start
        };
        if self.scans.is_none() {
            return self.scan_from(cur, gain, first);
        }
        let key = ScanKey {
            plan: cur.plan.clone(),
            gain,
            first,
        };
        if let Some(r) = self.scans.as_ref().and_then(|s| s.get(&key))
            && self.stats.evals + r.spent.evals <= self.budget
        {
            self.stats.add(&r.spent);
            let (p, plan) = r.found.as_ref()?;
            let q = cur
                .plan
                .iter()
                .zip(plan)
                .take_while(|(a, b)| a == b)
                .count();
            cur.rebuild_from(q, &plan[q..], &mut self.memo);
            return Some(*p);
        }
        let before = self.stats;
        let found = self.scan_from(cur, gain, first);
        // a scan the budget may have cut short is not recorded
        if self.stats.evals < self.budget
            && let Some(scans) = self.scans.as_mut()
        {
            let record = ScanRecord {
                spent: before.spent_until(&self.stats),
                found: found.map(|p| (p, cur.plan.clone())),
            };
            scans.insert(key, record);
        }
        found
    }

    /// Whether the budget is spent. Past [`LocalConfig::stop`] (read every [`CLOCK_EVERY`]
    /// replayed plans) the budget is cut to what was spent, so every later test of it stops
    /// too, and an unfinished scan is not recorded.
    fn spent(&mut self) -> bool {
        if self.stats.evals >= self.budget {
            return true;
        }
        if let Some(stop) = self.stop
            && self.stats.evals >= self.next_clock
        {
            self.next_clock = self.stats.evals + CLOCK_EVERY;
            if Instant::now() >= stop {
                self.budget = self.stats.evals;
                self.stats.out_of_time = 1;
                return true;
            }
        }
        false
    }

    /// [`scan`](Self::scan) run, from position `first`.
    fn scan_from(&mut self, cur: &mut Current<'a>, gain: bool, first: usize) -> Option<usize> {
        let len = cur.plan.len();
        let mut p = first;
        for _ in 0..=len {
            if self.spent() {
                return None;
            }
            if self.improve_at(cur, p, gain) {
                return Some(p);
            }
            p = if gain {
                p.wrapping_sub(1)
            } else if p >= len {
                0
            } else {
                p + 1
            };
        }
        None
    }

    /// Descent: changes that add reward first, anywhere in the plan (the scan for those starts
    /// at the plan's end every time); only when there is none,
    /// one change that adds slack (the scan for those goes on from where the last one was
    /// found), and then again. Ends at a plan no single change improves (or when the budget is
    /// spent).
    fn descend(&mut self, cur: &mut Current<'a>) {
        let mut at = 0;
        while self.stats.evals < self.budget {
            if self.scan(cur, true, 0).is_some() {
                continue;
            }
            match self.scan(cur, false, at) {
                Some(p) => at = p,
                None => break,
            }
        }
    }
}

/// The crossings of plan `a` with plan `b` (actions from one state; `n` the refuel action): at
/// each debris of `a` that `b` also visits, `a`'s actions up to it and then `b`'s after it,
/// less the debris `a`'s part already visited; in `a`'s order, without the crossings equal to
/// `a` or `b`.
pub fn crossovers(a: &[usize], b: &[usize], n: usize) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    for (i, &d) in a.iter().enumerate() {
        if d >= n {
            continue;
        }
        let Some(j) = b.iter().position(|&e| e == d) else {
            continue;
        };
        let head = &a[..=i];
        let child: Vec<usize> = head
            .iter()
            .copied()
            .chain(
                b[j + 1..]
                    .iter()
                    .copied()
                    .filter(|&e| e >= n || !head.contains(&e)),
            )
            .collect();
        if child != a && child != b {
            out.push(child);
        }
    }
    out
}

/// `actions` replayed from `root`'s state with the actions that are invalid where they come
/// dropped: the actions that are left and their [`Value`]. They need not end the episode.
pub fn replayed(root: &AdrEnv, actions: &[usize]) -> (Vec<usize>, Value) {
    let r0 = root.replay();
    let mut memo = TransferMemo::new(&r0, 0);
    let cur = Current::new(&r0, actions, &mut memo);
    let v = cur.value();
    (cur.plan, v)
}

/// Improve `plan`, a plan from `root`'s state, by local search (module docs). The result is
/// never worse than `plan`, and it is checked by replaying it through `root` itself: should
/// that replay ever disagree, or leave the episode unfinished, `plan` is returned unchanged.
pub fn improve(root: &AdrEnv, plan: Plan, cfg: &LocalConfig) -> (Plan, LocalStats) {
    improve_memo(root, plan, cfg, MEMO_BITS, true, true)
}

/// [`improve`] with a [`TransferMemo`] of `2^memo_bits` slots (0: none), with its scans
/// recalled ([`Search::scan`]) or not, and with its rejected changes recorded ([`Tried`]) or
/// not: each changes its speed and nothing else (tested).
pub(super) fn improve_memo(
    root: &AdrEnv,
    plan: Plan,
    cfg: &LocalConfig,
    memo_bits: u32,
    recall: bool,
    tried: bool,
) -> (Plan, LocalStats) {
    let r0 = root.replay();
    let mut memo = TransferMemo::new(&r0, memo_bits);
    let mut cur = Current::new(&r0, &plan.actions, &mut memo);
    let mut search = Search {
        scratch: r0.clone(),
        memo,
        head: Vec::new(),
        cands: Vec::new(),
        near: cfg.near,
        refuel_pairs: cfg.refuel_pairs,
        stats: LocalStats::default(),
        budget: cfg.evals,
        visit: root.config().reward_visit,
        refuel: root.config().reward_refuel,
        lag_s: if cfg.lag > 0.0 {
            cfg.lag * HOUR_S
        } else {
            f64::INFINITY
        },
        lag_poorer: cfg.lag_poorer,
        scans: recall.then(HashMap::new),
        tried,
        stop: cfg.stop,
        next_clock: 0,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    search.descend(&mut cur);
    let mut best = (cur.plan.clone(), cur.value());
    while !search.spent() && cfg.kick > 0 && !cur.plan.is_empty() {
        search.stats.kicks += 1;
        let len = cur.plan.len();
        let m = rng.random_range(1..=cfg.kick.min(len));
        let at = rng.random_range(0..=len - m);
        let tail: Vec<usize> = cur.plan[at + m..].to_vec();
        let mut next = cur.prefix(at);
        next.extend(&tail, &mut search.memo);
        search.descend(&mut next);
        let v = next.value();
        if v.better_than(best.1) {
            best = (next.plan.clone(), v);
        }
        if v.reward > best.1.reward - 1e-9 {
            cur = next;
        }
    }
    let mut stats = search.stats;
    let (actions, value) = best;
    if !value.better_than(Value {
        reward: plan.reward,
        slack: f64::INFINITY,
    }) {
        return (plan, stats);
    }
    // the env itself must agree before the plan is played
    let Ok((reward, end)) = root.play_out(&actions) else {
        debug_assert!(false, "a replayed plan is invalid in the env");
        return (plan, stats);
    };
    // and the plan must end the episode: the MDP has no "stop", so a plan that leaves an
    // action valid (a trailing refuel dropped because it only costs reward) would be played as
    // a mission cut short
    if !end.is_done() {
        return (plan, stats);
    }
    if (reward - value.reward).abs() > 1e-9 {
        debug_assert!(false, "a replayed plan's reward differs in the env");
        return (plan, stats);
    }
    stats.gain = reward - plan.reward;
    (Plan { actions, reward }, stats)
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::baselines::{Score, greedy_replay_completion};
    use crate::env::{EnvConfig, Scenario};

    /// Greedy-ratio's plan of `env` as a search's current plan, and a search over it with no
    /// memo and no budget limit (the tests call its steps one by one).
    fn greedy_setup(env: &AdrEnv) -> (Current<'_>, Search<'_>) {
        let r0 = env.replay();
        let mut plan = Vec::new();
        greedy_replay_completion(&mut r0.clone(), Score::Ratio, Some(&mut plan));
        let mut memo = TransferMemo::new(&r0, 0);
        let cur = Current::new(&r0, &plan, &mut memo);
        let search = Search {
            scratch: r0.clone(),
            memo,
            head: Vec::new(),
            cands: Vec::new(),
            near: 0,
            refuel_pairs: false,
            stats: LocalStats::default(),
            budget: usize::MAX,
            visit: env.config().reward_visit,
            refuel: env.config().reward_refuel,
            lag_s: f64::INFINITY,
            lag_poorer: false,
            scans: None,
            tried: false,
            stop: None,
            next_clock: 0,
        };
        (cur, search)
    }

    /// A [`Reach`] gives the candidates a full ranking gives: the first `near` debris valid at
    /// its state, cheapest first by greedy-ratio's cost (ties: the lower index), that the
    /// plan's end leaves out, for ends that visit more or fewer debris than the end it was made
    /// with (its pending debris costed then), asked again and again in any order; on greedy
    /// plans of each mission, at every position, and from the station after a refuel there.
    #[test]
    fn a_reach_names_the_cheapest_debris_a_full_ranking_names() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut costed_later, mut asked) = (0, 0);
        for sc in Scenario::ALL {
            for seed in 0..3 {
                let env = AdrEnv::new(EnvConfig::for_scenario(sc), 700 + seed).unwrap();
                let n = env.n_debris();
                let (cur, _) = greedy_setup(&env);
                let r0 = env.replay();
                let mut memo = TransferMemo::new(&r0, 10);
                let len = cur.plan.len();
                for p in 0..=len {
                    let mut froms = vec![cur.states[p].clone()];
                    let mut station = cur.states[p].clone();
                    if station.step(n).is_some() {
                        froms.push(station);
                    }
                    for from in &froms {
                        let mut full: Vec<(f64, usize)> = (0..n)
                            .filter_map(|d| from.ratio_cost(d).map(|c| (c, d)))
                            .collect();
                        full.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                        let mut reach = Reach::new(from, &cur.states[len], &mut memo);
                        for _ in 0..6 {
                            // an end whose plan drops some of the plan's debris after `p`
                            // (they are then left out) and keeps or drops the rest
                            let keep: Vec<usize> = cur.plan[p..]
                                .iter()
                                .copied()
                                .filter(|_| rng.random_range(0..3) > 0)
                                .collect();
                            let mut end = cur.states[p].clone();
                            for &a in &keep {
                                end.step(a);
                            }
                            let near = rng.random_range(1..8);
                            let mut got = Vec::new();
                            let pending = reach.pending.len();
                            reach.nearest(from, &end, near, &mut memo, &mut got);
                            costed_later += pending - reach.pending.len();
                            let want: Vec<usize> = full
                                .iter()
                                .map(|&(_, d)| d)
                                .filter(|&d| !end.visited(d))
                                .take(near)
                                .collect();
                            assert_eq!(got, want, "{sc:?} {seed} p {p} near {near}");
                            asked += 1;
                        }
                    }
                }
            }
        }
        assert!(
            asked > 500 && costed_later > 50,
            "{asked} asked, {costed_later} costed later"
        );
    }

    /// The bound a replay asks at every step, from the sums `Current` keeps for its plan, is
    /// [`Replay::must_fail`] over the rest of the replay: on greedy plans of each mission, at
    /// every position, for random heads (debris and refuels) and every split of a replay
    /// between its head and the plan's tail.
    #[test]
    fn kept_sums_bound_as_must_fail() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut said, mut asked) = (0, 0);
        for sc in Scenario::ALL {
            for seed in 0..3 {
                let env = AdrEnv::new(EnvConfig::for_scenario(sc), 300 + seed).unwrap();
                let n = env.n_debris();
                let (cur, mut search) = greedy_setup(&env);
                let len = cur.plan.len();
                for p in 0..=len {
                    for _ in 0..8 {
                        search.scratch.clone_from(&cur.states[p]);
                        let h = rng.random_range(0..4);
                        search.head.clear();
                        search
                            .head
                            .extend((0..h).map(|_| rng.random_range(0..n + 3).min(n)));
                        // the scratch state is `done` actions into a replay whose next actions
                        // are head[done..] then plan[j..]
                        let done = rng.random_range(0..h + 3);
                        let j = rng.random_range(p..=len);
                        let Some(rest) = (j + h).checked_sub(done.max(h)) else {
                            continue;
                        };
                        if done > h {
                            // past the head the chaser is on the plan's action before plan[j]
                            if j == 0 {
                                continue;
                            }
                            search.scratch.clone_from(&cur.states[j]);
                        }
                        let ahead: Vec<usize> = search.head[done.min(h)..]
                            .iter()
                            .chain(&cur.plan[j..])
                            .copied()
                            .collect();
                        let want = search.scratch.must_fail(ahead.iter().copied());
                        assert_eq!(
                            search.tail_must_fail(&cur, done, rest),
                            want,
                            "{sc:?} {seed} p {p} head {:?} done {done} rest {rest}",
                            search.head
                        );
                        asked += 1;
                        said += usize::from(want);
                    }
                }
            }
        }
        assert!(said > asked / 50 && said < asked, "{said} of {asked}");
    }

    /// A change answered from the record of its earlier rejection ([`Tried`]) gets what its
    /// replay gets. On greedy plans of each mission, random changes (an insertion, a
    /// replacement, a move of up to [`RELOCATE_SPAN`] places) are tried at the reward that a
    /// gain or a slack change needs; the plan is then rebuilt from a random position with its
    /// tail edited (an action dropped, a debris inserted, two neighbours swapped), and each
    /// change is tried again, from the records and replayed without them: the same value or
    /// the same rejection every time, and some are answered from the records. Round after
    /// round, so that records outlive several edits.
    #[test]
    fn a_recorded_rejection_answers_as_the_replay_would() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let (mut answered, mut compared) = (0, 0);
        let need = |cur: &Current<'_>, gain: bool| {
            let r = cur.value().reward;
            if gain { r + 1e-9 } else { r - 1e-9 }
        };
        let bits = |v: Option<Value>| v.map(|v| (v.reward.to_bits(), v.slack.to_bits()));
        for sc in Scenario::ALL {
            for seed in 0..3 {
                let env = AdrEnv::new(EnvConfig::for_scenario(sc), 500 + seed).unwrap();
                let n = env.n_debris();
                let (mut cur, mut search) = greedy_setup(&env);
                for round in 0..40 {
                    let len = cur.plan.len();
                    if len < 4 {
                        break;
                    }
                    let mut changes = Vec::new();
                    for _ in 0..30 {
                        let p = rng.random_range(0..len);
                        let (head, rest) = match rng.random_range(0..3) {
                            0 => (vec![rng.random_range(0..=n)], p),
                            1 => (vec![rng.random_range(0..n)], p + 1),
                            _ => {
                                let q = (p + 2 + rng.random_range(0..RELOCATE_SPAN)).min(len);
                                let mut h = cur.plan[p + 1..q].to_vec();
                                h.push(cur.plan[p]);
                                (h, q)
                            }
                        };
                        changes.push((p, head, rest, rng.random_bool(0.5)));
                    }
                    search.tried = true;
                    for (p, head, rest, gain) in &changes {
                        search.head.clone_from(head);
                        let at = need(&cur, *gain);
                        search.try_change(&mut cur, *p, *rest, at);
                    }
                    let k = rng.random_range(1..len);
                    let mut tail = cur.plan[k..].to_vec();
                    match rng.random_range(0..3) {
                        0 => {
                            tail.remove(rng.random_range(0..tail.len()));
                        }
                        1 => {
                            let d = rng.random_range(0..n);
                            if !cur.plan.contains(&d) {
                                tail.insert(rng.random_range(0..=tail.len()), d);
                            }
                        }
                        _ => {
                            if tail.len() >= 2 {
                                let i = rng.random_range(0..tail.len() - 1);
                                tail.swap(i, i + 1);
                            }
                        }
                    }
                    cur.rebuild_from(k, &tail, &mut search.memo);
                    for (p, head, rest, gain) in &changes {
                        if *rest > cur.plan.len() {
                            continue;
                        }
                        search.head.clone_from(head);
                        let at = need(&cur, *gain);
                        search.tried = true;
                        let before = search.stats.repeated;
                        let recorded = search.try_change(&mut cur, *p, *rest, at);
                        answered += search.stats.repeated - before;
                        search.tried = false;
                        let replayed = search.try_change(&mut cur, *p, *rest, at);
                        assert_eq!(
                            bits(recorded),
                            bits(replayed),
                            "{sc:?} seed {seed} round {round}: {head:?} at {p}, rest {rest}"
                        );
                        compared += 1;
                    }
                }
            }
        }
        assert!(
            answered > 100 && answered < compared,
            "{answered} of {compared} answered from the records"
        );
    }

    /// With a lag, a replay is given up exactly when one of the plan's own actions comes more
    /// than the lag after it came in the plan: on greedy plans of each mission, for random
    /// insertions and replacements (a debris or a refuel), the largest such delay of the
    /// replay, stepped here with `Replay::step`, is found; a lag just above it gives the
    /// unlagged replay's value, one just below it gives the replay up (and counts it). With
    /// `lag_poorer`, the same for the largest delay among the steps with no more Δv left than
    /// the plan had there.
    #[test]
    fn a_replay_is_given_up_exactly_when_it_lags_the_plan() {
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        let (mut cut, mut tried) = ([0; 2], [0; 2]);
        for sc in Scenario::ALL {
            for seed in 0..2 {
                let env = AdrEnv::new(EnvConfig::for_scenario(sc), 400 + seed).unwrap();
                let n = env.n_debris();
                let (mut cur, mut search) = greedy_setup(&env);
                let len = cur.plan.len();
                for _ in 0..60 {
                    let p = rng.random_range(0..len);
                    let a = rng.random_range(0..=n);
                    let rest = p + rng.random_range(0..2);
                    // the delay of each of the plan's actions in the replay, at its own index
                    let mut r = cur.states[p].clone();
                    if r.step(a).is_none() {
                        continue;
                    }
                    // the largest delay, and the largest where the replay has no more Δv left
                    // than the plan had there (`lag_poorer`)
                    let mut most = [f64::NEG_INFINITY; 2];
                    for (k, &b) in cur.plan[rest..].iter().enumerate() {
                        if r.step(b).is_some() {
                            let o = &cur.states[rest + k + 1];
                            let late = r.t_s() - o.t_s();
                            most[0] = most[0].max(late);
                            if r.dv_rem_km_s() <= o.dv_rem_km_s() {
                                most[1] = most[1].max(late);
                            }
                        }
                    }
                    search.head.clear();
                    search.head.push(a);
                    search.lag_s = f64::INFINITY;
                    let free = search.try_change(&mut cur, p, rest, f64::NEG_INFINITY);
                    let free = free.expect("a valid first action and no reward to reach");
                    for (poorer, most) in [false, true].into_iter().zip(most) {
                        if most == f64::NEG_INFINITY {
                            continue;
                        }
                        search.lag_poorer = poorer;
                        tried[usize::from(poorer)] += 1;
                        search.lag_s = most + 1.0;
                        let above = search.try_change(&mut cur, p, rest, f64::NEG_INFINITY);
                        let above = above.expect("never later than the lag");
                        assert!(
                            above.reward == free.reward && above.slack == free.slack,
                            "{sc:?} {seed}: {above:?} against {free:?}"
                        );
                        if most > 1.0 {
                            let lagged = search.stats.lagged;
                            search.lag_s = most - 1.0;
                            let below = search.try_change(&mut cur, p, rest, f64::NEG_INFINITY);
                            assert!(below.is_none(), "{sc:?} {seed} p {p} a {a}: {most} s late");
                            assert_eq!(search.stats.lagged, lagged + 1);
                            cut[usize::from(poorer)] += 1;
                        }
                    }
                }
            }
        }
        assert!(
            cut[0] > tried[0] / 4 && tried[0] > 100,
            "{cut:?} of {tried:?}"
        );
        assert!(cut[1] > 10 && tried[1] < tried[0], "{cut:?} of {tried:?}");
    }
}
