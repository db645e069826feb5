//! [`Replay`]: an episode's state that steps by evaluating only the transfer it takes.
//!
//! [`AdrEnv::step`] recomputes the whole action mask after every step (N + 1 feasibility
//! tests), which is what a policy needs and what a search that replays thousands of variants of
//! one plan does not: it needs only whether the plan's next action is valid and what it costs.
//! A `Replay` answers exactly that, with the env's own choice ([`Row::pick_feasible`], which is
//! [`Row::evaluate`]'s pick for the one target), so a plan valid under `Replay` is valid under [`AdrEnv`] step by step, with the same
//! times and Δv to the bit (tested against the env on random plans).
//!
//! [`Row::evaluate`]: crate::env::row::Row::evaluate
//! [`Row::pick_feasible`]: crate::env::row::Row::pick_feasible

use crate::env::formulas::{DV_TOL, T_TOL};
use crate::env::{AdrEnv, FieldTables, Mission, Progress, Transfer, max_steps};

/// A cheap copy of an episode's state for replaying plans (see the module docs).
#[derive(Debug)]
pub struct Replay<'a> {
    tables: &'a FieldTables,
    mission: Mission,
    max_steps: usize,
    p: Progress,
    done: bool,
}

impl AdrEnv {
    /// The current state as a [`Replay`].
    pub fn replay(&self) -> Replay<'_> {
        Replay {
            tables: &self.tables,
            mission: self.mission,
            max_steps: max_steps(self.cfg.n_debris),
            p: self.p.clone(),
            done: self.done,
        }
    }
}

impl Clone for Replay<'_> {
    fn clone(&self) -> Self {
        Replay {
            p: self.p.clone(),
            ..*self
        }
    }

    /// Reuses `self`'s visited buffer (through `Progress::clone_from`).
    fn clone_from(&mut self, other: &Self) {
        self.tables = other.tables;
        self.mission = other.mission;
        self.max_steps = other.max_steps;
        self.p.clone_from(&other.p);
        self.done = other.done;
    }
}

impl Replay<'_> {
    /// The transfer action `a` would take, if `a` is valid here (the env's mask entry).
    pub fn transfer(&self, a: usize) -> Option<Transfer> {
        if !self.may_take(a) {
            return None;
        }
        self.pick(a)
    }

    /// [`transfer`](Self::transfer), looked up in `memo` first and stored there after (the
    /// same answer: see [`TransferMemo`]).
    #[inline]
    pub fn transfer_memo(&self, a: usize, memo: &mut TransferMemo<'_>) -> Option<Transfer> {
        if !self.may_take(a) {
            return None;
        }
        if !memo.serves(self) {
            return self.pick(a);
        }
        let (pair, t, dv) = (
            MemoEntry::pair(self.p.at, a),
            self.p.t.to_bits(),
            self.p.dv_rem.to_bits(),
        );
        let e = &mut memo.slots[MemoEntry::slot(pair, t, dv, memo.shift)];
        if e.holds(pair, t, dv) {
            memo.hits += 1;
            return e.value();
        }
        memo.misses += 1;
        let tr = self.pick(a);
        *e = MemoEntry::new(pair, t, dv, tr);
        tr
    }

    /// Whether the mask can allow `a` at all here (the tests before any transfer is costed).
    #[inline]
    fn may_take(&self, a: usize) -> bool {
        !self.done && a <= self.n_debris() && self.p.may_target(a)
    }

    /// The transfer `a` takes from here if one fits, with the return reserve: a function of
    /// the object the chaser is on, `a`, the time and the Δv left alone (for one field and
    /// mission), which is what lets [`TransferMemo`] keep it.
    #[inline]
    fn pick(&self, a: usize) -> Option<Transfer> {
        let n = self.n_debris();
        let phys = &self.tables.phys;
        let extra = if a == n { phys.refuel_dwell_s } else { 0.0 };
        let t_rem = self.t_rem_s();
        let tr = self.tables.row(self.p.at).pick_feasible(
            self.tables,
            a,
            self.p.t,
            self.p.dv_rem,
            t_rem,
            extra,
        )?;
        let reserve_ok = a == n
            || !phys.reserve_return
            || self.p.dv_rem - tr.dv_km_s >= self.return_lower_bound(a);
        reserve_ok.then_some(tr)
    }

    /// Whether stepping the debris `actions` from here, in order, must meet an action that is
    /// not valid where it comes (up to the first action that is not a debris, where the
    /// answer is `false`): the least Δv and the least duration of each transfer
    /// ([`Row::least`], over the pairs the actions make when all are valid) add up to more
    /// than what is left. A valid step costs at least those and at most what is left plus the
    /// fit test's tolerance, so a sequence with no invalid action cannot exceed it. Only
    /// bounds: `false` says nothing. Builds the rows of the objects passed through.
    ///
    /// [`Row::least`]: crate::env::row::Row::least
    pub fn must_fail(&self, actions: impl IntoIterator<Item = usize>) -> bool {
        let n = self.n_debris();
        let (dv_cap, t_cap) = self.caps();
        let (mut at, mut dv, mut dt) = (self.p.at, 0.0, 0.0);
        for a in actions {
            if a >= n {
                return false;
            }
            let (ldv, ldt) = self.least(at, a);
            dv += ldv;
            dt += ldt;
            if dv > dv_cap || dt > t_cap {
                return true;
            }
            at = a;
        }
        false
    }

    /// Whether debris ahead whose transfers cost at least `least` in all (Δv in km/s, time in
    /// s: [`least`](Self::least) summed over their pairs, in any order) must meet one that is
    /// not valid where it comes, by [`must_fail`](Self::must_fail)'s test: what a search that
    /// keeps such sums for the rest of a plan asks at every step in constant time.
    #[inline]
    pub fn exceeds(&self, least: (f64, f64)) -> bool {
        let (dv_cap, t_cap) = self.caps();
        least.0 > dv_cap || least.1 > t_cap
    }

    /// The object the chaser is on (the station: [`n_debris`](Self::n_debris)).
    #[inline]
    pub fn at(&self) -> usize {
        self.p.at
    }

    /// The Δv and the time that the debris ahead can use at most, for the sums of
    /// [`must_fail`](Self::must_fail) and [`exceeds`](Self::exceeds): what is left, plus the
    /// fit test's tolerance and a margin for the sums' rounding.
    #[inline]
    fn caps(&self) -> (f64, f64) {
        const DV_MARGIN_KM_S: f64 = 1e-9;
        const T_MARGIN_S: f64 = 1e-6;
        (
            self.p.dv_rem + DV_TOL + DV_MARGIN_KM_S,
            self.t_rem_s() + T_TOL + T_MARGIN_S,
        )
    }

    /// The least Δv (km/s) and the least duration (s) that any transfer from object `from` to
    /// object `to` costs, at any time ([`Row::least`]; +∞ where no option is valid). Builds
    /// `from`'s row.
    ///
    /// [`Row::least`]: crate::env::row::Row::least
    #[inline]
    pub fn least(&self, from: usize, to: usize) -> (f64, f64) {
        self.tables.row(from).least[to]
    }

    /// Greedy-ratio's cost of action `a` here ([`Transfer::ratio`]), if `a` is valid.
    pub fn ratio_cost(&self, a: usize) -> Option<f64> {
        Some(self.transfer(a)?.ratio(self.p.dv_rem, self.t_rem_s()))
    }

    /// Take action `a` if it is valid here, returning its reward; otherwise change nothing and
    /// return `None` (unlike [`AdrEnv::step`], which ends the episode).
    pub fn step(&mut self, a: usize) -> Option<f64> {
        let tr = self.transfer(a)?;
        Some(self.advance(a, &tr))
    }

    /// [`step`](Self::step) with the transfer looked up in `memo` ([`transfer_memo`]).
    ///
    /// [`transfer_memo`]: Self::transfer_memo
    #[inline]
    pub fn step_memo(&mut self, a: usize, memo: &mut TransferMemo<'_>) -> Option<f64> {
        let tr = self.transfer_memo(a, memo)?;
        Some(self.advance(a, &tr))
    }

    /// Greedy-ratio's cost of `a` here ([`ratio_cost`](Self::ratio_cost)) through `memo`.
    pub fn ratio_cost_memo(&self, a: usize, memo: &mut TransferMemo<'_>) -> Option<f64> {
        Some(
            self.transfer_memo(a, memo)?
                .ratio(self.p.dv_rem, self.t_rem_s()),
        )
    }

    /// Take the valid action `a` by the transfer `tr`; its reward.
    #[inline]
    fn advance(&mut self, a: usize, tr: &Transfer) -> f64 {
        let reward = self.p.advance(a, tr, &self.tables.phys, &self.mission);
        // the env's other end, "no valid action left", needs the mask; a plan's next action
        // being valid is the proof that the episode went on
        self.done = self.p.n_visited == self.n_debris() || self.p.steps >= self.max_steps;
        reward
    }

    /// Whether debris `k` has been visited.
    pub fn visited(&self, k: usize) -> bool {
        self.p.visited[k]
    }

    /// Mission time elapsed, s.
    pub fn t_s(&self) -> f64 {
        self.p.t
    }

    /// Mission time left, s.
    pub fn t_rem_s(&self) -> f64 {
        self.mission.duration_s - self.p.t
    }

    /// The least Δv (km/s) that a return to the station from debris `k` can cost
    /// ([`AdrEnv::return_lower_bound`]).
    pub fn return_lower_bound(&self, k: usize) -> f64 {
        self.tables.objects[k].lb_return
    }

    /// Δv left, km/s.
    pub fn dv_rem_km_s(&self) -> f64 {
        self.p.dv_rem
    }

    /// Resource slack: the fractions of Δv and time left, summed (as [`crate::search::slack`]).
    pub fn slack(&self) -> f64 {
        self.p.dv_rem / self.mission.dv_max_km_s + self.t_rem_s() / self.mission.duration_s
    }

    /// Debris visited.
    pub fn visited_count(&self) -> usize {
        self.p.n_visited
    }

    /// Refuels made.
    pub fn n_refuel(&self) -> usize {
        self.p.n_refuel
    }

    /// Number of debris.
    pub fn n_debris(&self) -> usize {
        self.p.visited.len()
    }

    /// Whether the episode has ended (all debris visited, or the step limit reached).
    pub fn is_done(&self) -> bool {
        self.done
    }
}

/// A cache of [`Replay`] transfers for searches that replay many variants of one plan.
///
/// Which transfer an action takes (and whether one fits) depends only on the object the chaser
/// is on, the target, the mission time and the Δv left, for a given field and mission: the
/// visited set and the refuel rule decide only whether the action is allowed at all, and
/// those tests run before the cache is asked. A local search meets the same (object, target,
/// time, Δv) many times over: a change at one position that was tried before a change
/// accepted further on replays, up to that later position, exactly the steps it replayed
/// then. On the polished beam's held-out cases (seeds 5000–5001, 800 000 replayed plans)
/// about 70 % of the transfers a search costs repeat an earlier one (nominal missions), and
/// the local search's table of 2^14 slots answers 55–71 % of its lookups (the three missions;
/// 62 % of all).
///
/// The table is direct-mapped: each key has one slot, chosen by a hash of its bits, and a new
/// key overwrites the old one there. A hit returns the stored answer, which is the answer the
/// computation gave for exactly that key (the time and Δv are compared bit for bit), so a
/// search gives the same result with or without it; only its speed changes. A memo serves
/// the field and the mission it was made for ([`new`](Self::new)); asked from another, it
/// computes without storing (and counts neither a hit nor a miss).
#[derive(Debug)]
pub struct TransferMemo<'a> {
    tables: &'a FieldTables,
    mission: Mission,
    shift: u32,
    slots: Vec<MemoEntry>,
    hits: u64,
    misses: u64,
}

impl<'a> TransferMemo<'a> {
    /// A memo of `2^bits` slots (`bits` at most 30) for the field and mission of `r`;
    /// `bits == 0`, or a field of 2^16 - 1 debris or more (whose indices a slot's key cannot
    /// hold): none (every lookup computes, as [`Replay::transfer`]).
    pub fn new(r: &Replay<'a>, bits: u32) -> Self {
        assert!(bits <= 30, "TransferMemo: bits {bits} above 30");
        TransferMemo {
            tables: r.tables,
            mission: r.mission,
            shift: 64 - bits,
            slots: if bits == 0 || r.n_debris() >= usize::from(u16::MAX) {
                Vec::new()
            } else {
                vec![MemoEntry::EMPTY; 1 << bits]
            },
            hits: 0,
            misses: 0,
        }
    }

    /// Whether this memo holds answers for `r`'s field and mission.
    #[inline]
    fn serves(&self, r: &Replay<'_>) -> bool {
        !self.slots.is_empty() && std::ptr::eq(self.tables, r.tables) && self.mission == r.mission
    }

    /// Lookups answered from the table, and those computed (and stored).
    pub fn counts(&self) -> (u64, u64) {
        (self.hits, self.misses)
    }
}

/// One slot of a [`TransferMemo`] (40 bytes): its key, the object and target (`pair`, or
/// [`EMPTY_PAIR`](Self::EMPTY_PAIR)), the time and the Δv left (their bits), and the answer
/// stored for it (`option == NO_FIT`: no transfer fits).
#[derive(Clone, Copy, Debug)]
struct MemoEntry {
    t: u64,
    dv: u64,
    pair: u32,
    option: u16,
    dv_km_s: f64,
    dt_s: f64,
}

// the slot size the table's size in the docs assumes
const _: () = assert!(std::mem::size_of::<MemoEntry>() == 40);

impl MemoEntry {
    /// No pair has these object and target indices (both are below 2^16 - 1: [`TransferMemo::new`]).
    const EMPTY_PAIR: u32 = u32::MAX;
    const NO_FIT: u16 = u16::MAX - 1;
    const EMPTY: MemoEntry = MemoEntry {
        t: 0,
        dv: 0,
        pair: Self::EMPTY_PAIR,
        option: Self::NO_FIT,
        dv_km_s: 0.0,
        dt_s: 0.0,
    };

    #[inline]
    fn pair(at: usize, a: usize) -> u32 {
        ((at as u32) << 16) | a as u32
    }

    /// The slot of a table of `2^(64 - shift)` for this key: the top bits of a
    /// multiplicative hash.
    #[inline]
    fn slot(pair: u32, t: u64, dv: u64, shift: u32) -> usize {
        const K: u64 = 0x9E37_79B9_7F4A_7C15;
        let h = (u64::from(pair) ^ t.rotate_left(21) ^ dv.rotate_left(42)).wrapping_mul(K);
        ((h ^ (h >> 29)).wrapping_mul(K) >> shift) as usize
    }

    #[inline]
    fn holds(&self, pair: u32, t: u64, dv: u64) -> bool {
        self.pair == pair && self.t == t && self.dv == dv
    }

    #[inline]
    fn new(pair: u32, t: u64, dv: u64, tr: Option<Transfer>) -> Self {
        match tr {
            Some(tr) => {
                debug_assert!(tr.feasible && tr.option != Self::NO_FIT);
                MemoEntry {
                    t,
                    dv,
                    pair,
                    option: tr.option,
                    dv_km_s: tr.dv_km_s,
                    dt_s: tr.dt_s,
                }
            }
            None => MemoEntry {
                t,
                dv,
                pair,
                ..Self::EMPTY
            },
        }
    }

    #[inline]
    fn value(&self) -> Option<Transfer> {
        (self.option != Self::NO_FIT).then_some(Transfer {
            dv_km_s: self.dv_km_s,
            dt_s: self.dt_s,
            feasible: true,
            option: self.option,
        })
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::TransferMemo;
    use crate::env::config::every_variant;
    use crate::env::{AdrEnv, EnvConfig, Scenario};

    /// A memo answers exactly what `transfer` computes, hit or miss, at any size (2 slots:
    /// mostly overwritten; 2^16: mostly hits when the plans are replayed), also for states
    /// that share the object and differ only in the time or only in the Δv left (each of the
    /// key's three parts left out of the comparison fails this test); from another field it
    /// computes without storing; with no slots it never stores.
    #[test]
    fn memo_answers_what_transfer_computes() {
        for cfg in every_variant() {
            let env = AdrEnv::new(cfg.clone(), 300).unwrap();
            let other = AdrEnv::new(cfg, 301).unwrap();
            let root = env.replay();
            for bits in [0, 1, 16] {
                let mut memo = TransferMemo::new(&root, bits);
                // the same random plans twice: the second pass asks what the first stored
                for pass in 0..2 {
                    let before = memo.counts();
                    let mut plan_rng = ChaCha8Rng::seed_from_u64(5);
                    for _ in 0..20 {
                        let mut r = root.clone();
                        while !r.is_done() {
                            let n = r.n_debris();
                            // and the same object at another time or with other Δv left,
                            // each asked right after this state: its own answers, never the
                            // ones stored for this state (with 2 slots, often in its slot)
                            let others =
                                [(600.0, 1.0), (0.0, 0.3), (7200.0, 0.8)].map(|(dt, k)| {
                                    let mut q = r.clone();
                                    q.p.t += dt;
                                    q.p.dv_rem *= k;
                                    q
                                });
                            for a in 0..=n {
                                assert_eq!(r.transfer_memo(a, &mut memo), r.transfer(a));
                                for q in &others {
                                    assert_eq!(q.transfer_memo(a, &mut memo), q.transfer(a));
                                }
                            }
                            let valid: Vec<usize> =
                                (0..=n).filter(|&a| r.transfer(a).is_some()).collect();
                            let Some(&a) = valid.get(plan_rng.random_range(0..valid.len().max(1)))
                            else {
                                break;
                            };
                            let mut plain = r.clone();
                            let reward = plain.step(a);
                            assert_eq!(r.step_memo(a, &mut memo), reward);
                            assert_eq!(r.t_s().to_bits(), plain.t_s().to_bits());
                            assert_eq!(r.dv_rem_km_s().to_bits(), plain.dv_rem_km_s().to_bits());
                        }
                    }
                    let (hits, misses) = memo.counts();
                    let (hits, misses) = (hits - before.0, misses - before.1);
                    match (bits, pass) {
                        (0, _) => assert_eq!((hits, misses), (0, 0)),
                        (16, 1) => assert!(hits > 2 * misses, "{hits} hits, {misses} misses"),
                        _ => assert!(misses > 0),
                    }
                }
                // another field: answered right, and nothing counted or stored
                let before = memo.counts();
                let o = other.replay();
                for a in 0..=o.n_debris() {
                    assert_eq!(o.transfer_memo(a, &mut memo), o.transfer(a));
                }
                assert_eq!(memo.counts(), before);
            }
        }
    }

    /// Random valid plans stepped by the env and by a `Replay` side by side: the same valid
    /// actions, the same state bit for bit; invalid actions are refused by both.
    fn agrees_with_env(cfg: EnvConfig) {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for case in 0..12u64 {
            let mut env = AdrEnv::new(cfg.clone(), 100 + case).unwrap();
            let mut shadow = env.clone();
            while !env.is_done() {
                let r = shadow.replay();
                let n = env.n_debris();
                for a in 0..=n {
                    assert_eq!(
                        r.transfer(a).is_some(),
                        env.action_masks()[a],
                        "case {case}, step {}, action {a}",
                        env.steps()
                    );
                }
                let valid: Vec<usize> = (0..=n).filter(|&a| env.action_masks()[a]).collect();
                if valid.is_empty() {
                    break;
                }
                let a = valid[rng.random_range(0..valid.len())];
                let mut r = shadow.replay();
                let got = r.step(a).expect("valid action");
                let s = env.step(a);
                assert_eq!(got, s.reward);
                assert_eq!(r.t_s().to_bits(), env.t_s().to_bits());
                assert_eq!(r.dv_rem_km_s().to_bits(), env.dv_rem_km_s().to_bits());
                assert_eq!(r.visited_count(), env.visited_count());
                assert_eq!(r.n_refuel(), env.n_refuel());
                shadow.step(a);
            }
        }
    }

    #[test]
    fn replay_equals_the_env_on_random_plans_in_every_scenario() {
        for cfg in every_variant() {
            agrees_with_env(cfg);
        }
    }

    /// `must_fail` is a sound bound: on random states and random debris sequences, whenever
    /// it says a sequence must meet an invalid action, stepping that sequence does; and it
    /// says so for some of them (long sequences from states with little left).
    #[test]
    fn must_fail_only_where_stepping_fails() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (mut said, mut tried) = (0, 0);
        for s in [
            Scenario::Nominal,
            Scenario::ReducedTime,
            Scenario::ReducedFuel,
        ] {
            for case in 0..6u64 {
                let mut env = AdrEnv::new(EnvConfig::for_scenario(s), 200 + case).unwrap();
                let n = env.n_debris();
                while !env.is_done() {
                    let r = env.replay();
                    for _ in 0..20 {
                        let len = rng.random_range(1..12);
                        let seq: Vec<usize> = (0..len).map(|_| rng.random_range(0..n)).collect();
                        tried += 1;
                        if r.must_fail(seq.iter().copied()) {
                            said += 1;
                            let mut x = r.clone();
                            let all_valid = seq.iter().all(|&a| x.step(a).is_some());
                            assert!(!all_valid, "{s:?}, case {case}, {seq:?}");
                        }
                    }
                    // a sequence through the station is judged only up to it
                    assert!(!r.must_fail([n, 0, 1]));
                    let valid: Vec<usize> = (0..=n).filter(|&a| env.action_masks()[a]).collect();
                    if valid.is_empty() {
                        break;
                    }
                    env.step(valid[rng.random_range(0..valid.len())]);
                }
            }
        }
        assert!(said > tried / 50 && said < tried, "{said} of {tried}");
    }

    #[test]
    fn replay_refuses_an_invalid_action_and_keeps_its_state() {
        let env = AdrEnv::new(EnvConfig::default(), 3).unwrap();
        let mut r = env.replay();
        let n = env.n_debris();
        // refuel before any visit, and an action out of range
        assert_eq!(r.step(n), None);
        assert_eq!(r.step(n + 1), None);
        let a = (0..n).find(|&a| env.action_masks()[a]).unwrap();
        assert!(r.step(a).is_some());
        let (t, dv) = (r.t_s(), r.dv_rem_km_s());
        assert_eq!(r.step(a), None, "a visited debris is refused");
        assert_eq!((r.t_s(), r.dv_rem_km_s(), r.visited_count()), (t, dv, 1));
    }
}
