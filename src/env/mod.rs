//! The ADR mission as an MDP (spec §5): [`AdrEnv`], its action mask and
//! observation, and the vectorized [`VecEnv`].
//!
//! The chaser always sits on one of the N+1 objects (a debris it visited or the
//! station), so the state is (object index, t, Δv left, visited set, refuel
//! counters) and all plane geometry is static: per-field tables live in an
//! `Arc<FieldTables>` shared by clones, and a clone costs a few small copies.
//! This module knows orbits and masks, never tensors, burn or PPO.

pub mod config;
pub mod field;
pub mod formulas;
pub(crate) mod helper;
pub mod lookahead;
pub mod replay;
pub mod row;
pub mod sweep;
pub mod transfer;
pub mod vec_env;

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use config::{EnvConfig, Mission, Physics, Randomization, Scenario};
pub use field::{DebrisField, case_seed};
pub use lookahead::{N_LOOKAHEAD, ObsLayout};
pub use replay::{Replay, TransferMemo};
pub use row::{FieldTables, Transfer};
pub use transfer::PlaneMode;
pub use vec_env::{EpisodeStats, VecEnv, VecEnvSnapshot};

use crate::error::Result;
use crate::orbit::{self, DAY_S, DEG};

/// Global features at the start of the observation (spec §5.5, indices 0–8).
pub const N_GLOBAL: usize = 9;
/// Chaser orbital elements (indices 9–13).
pub const N_CHASER: usize = 5;
/// Features per object row.
pub const N_PER_OBJECT: usize = 12;
/// Δv normaliser, km/s (the top of the DR range).
pub const DVN_KM_S: f64 = 3.5;
/// Time normaliser, s (7 days).
pub const TN_S: f64 = 7.0 * DAY_S;

/// Observation length for `n_debris` debris: 14 + 12·(N+1) (626 for N = 50).
pub const fn obs_size(n_debris: usize) -> usize {
    ObsLayout::Spec.obs_size(n_debris)
}

/// Steps after which an episode of `n_debris` debris is truncated (spec §5.4).
pub const fn max_steps(n_debris: usize) -> usize {
    2 * n_debris + 2
}

/// Number of actions for `n_debris` debris: one per debris plus refuel (51 for N = 50).
pub const fn n_actions(n_debris: usize) -> usize {
    n_debris + 1
}

/// Everything `step` reports beside reward and flags (spec §5.8).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepInfo {
    /// Δv spent by the step, km/s.
    pub dv_used_km_s: f64,
    /// Transfer duration of the step, s (the refuel dwell not included).
    pub dt_used_s: f64,
    /// Altitude of the co-elliptic phasing orbit used, km.
    pub h_coe_km: f64,
    /// Where the plane change happened.
    pub plane_mode: PlaneMode,
    /// Mission time after the step, s.
    pub t_s: f64,
    /// Δv left after the step, km/s.
    pub dv_rem_km_s: f64,
    /// Debris visited so far.
    pub visited_count: usize,
    /// Refuels so far.
    pub n_refuel: usize,
    /// The action was not in the mask (or out of range): nothing changed and the episode ended.
    pub invalid_action: bool,
}

/// What [`AdrEnv::step`] returns.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// +1 per visit, −0.5 per refuel, 0 for an invalid action.
    pub reward: f64,
    /// All debris visited, no valid action left, or an invalid action.
    pub terminated: bool,
    /// Step cap 2N+2 reached (a safety guard, unreachable with masking).
    pub truncated: bool,
    /// Details.
    pub info: StepInfo,
}

/// Where an episode stands: what a step changes. [`AdrEnv`] and [`Replay`] each hold one and
/// change it through [`Progress::advance`], so a replayed plan moves exactly as the env does.
#[derive(Debug)]
pub(crate) struct Progress {
    /// The object the chaser sits on (N: the station).
    at: usize,
    /// Mission time elapsed, s.
    t: f64,
    /// Δv left, km/s.
    dv_rem: f64,
    visited: Vec<bool>,
    n_visited: usize,
    /// Debris visited since the last refuel (or the start).
    since_refuel: usize,
    n_refuel: usize,
    steps: usize,
}

impl Clone for Progress {
    fn clone(&self) -> Self {
        Progress {
            visited: self.visited.clone(),
            ..*self
        }
    }

    /// Reuses `self`'s visited buffer (local search copies states in its inner loop).
    fn clone_from(&mut self, other: &Self) {
        let mut visited = std::mem::take(&mut self.visited);
        visited.clone_from(&other.visited);
        *self = Progress { visited, ..*other };
    }
}

impl Progress {
    /// The mask's test that needs no transfer: debris `b` not yet visited, or (b = N) the
    /// station after at least one visit since the last refuel.
    fn may_target(&self, b: usize) -> bool {
        match self.visited.get(b) {
            Some(&v) => !v,
            None => self.since_refuel >= 1,
        }
    }

    /// Take valid action `a` by transfer `tr` (spec §5.3): pay its Δv and time, mark the debris
    /// visited or refuel (dwell, full tank). Returns the step's reward.
    fn advance(&mut self, a: usize, tr: &Transfer, phys: &Physics, mission: &Mission) -> f64 {
        self.dv_rem -= tr.dv_km_s;
        self.t += tr.dt_s;
        if a < self.visited.len() {
            self.visited[a] = true;
            self.n_visited += 1;
            self.since_refuel += 1;
        } else {
            self.t += phys.refuel_dwell_s;
            self.dv_rem = mission.dv_max_km_s;
            self.since_refuel = 0;
            self.n_refuel += 1;
        }
        let reward = phys.action_reward(a, self.visited.len());
        self.at = a;
        self.steps += 1;
        reward
    }
}

/// The multi-debris rendezvous environment.
#[derive(Clone, Debug)]
pub struct AdrEnv {
    cfg: Arc<EnvConfig>,
    tables: Arc<FieldTables>,
    mission: Mission,
    p: Progress,
    done: bool,
    /// The full transfer table of the current state, computed on first use (the mask alone is
    /// cheaper: its scan stops at the first feasible option, which is what search rollouts need).
    transfers: std::cell::OnceCell<Vec<Transfer>>,
    mask: Vec<bool>,
    eager: bool,
    rng: ChaCha8Rng,
}

impl AdrEnv {
    /// A validated environment whose reset RNG is seeded with `seed`, already reset once.
    ///
    /// # Errors
    /// [`crate::Error::Config`] if `cfg` fails validation.
    pub fn new(cfg: EnvConfig, seed: u64) -> Result<Self> {
        cfg.validate("env.")?;
        let cfg = Arc::new(cfg);
        let phys = Arc::new(cfg.physics());
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (mission, field) = draw_episode(&cfg, &mut rng);
        let tables = Arc::new(FieldTables::new(phys, &field.debris));
        let mut env = AdrEnv {
            mission,
            p: Progress {
                at: 0,
                t: 0.0,
                dv_rem: 0.0,
                visited: vec![false; cfg.n_debris],
                n_visited: 0,
                since_refuel: 0,
                n_refuel: 0,
                steps: 0,
            },
            done: false,
            transfers: std::cell::OnceCell::new(),
            mask: vec![false; cfg.n_debris + 1],
            eager: false,
            cfg,
            tables,
            rng,
        };
        env.start();
        Ok(env)
    }

    /// New episode from the env's own RNG: (DR draws if randomising, then) a new field.
    pub fn reset(&mut self) {
        let (mission, field) = draw_episode(&self.cfg, &mut self.rng);
        self.install(mission, &field);
    }

    /// Reseed the RNG with `seed`, then [`reset`](Self::reset).
    pub fn reset_seeded(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.reset();
    }

    /// New episode on a given field and mission (evaluation on fixed cases, CSV fields).
    ///
    /// # Panics
    /// If the field's size differs from the config's `n_debris`.
    pub fn reset_with(&mut self, field: &DebrisField, mission: Mission) {
        assert_eq!(
            field.len(),
            self.cfg.n_debris,
            "field size must match env.n_debris"
        );
        self.install(mission, field);
    }

    fn install(&mut self, mission: Mission, field: &DebrisField) {
        self.mission = mission;
        self.tables = Arc::new(FieldTables::new(self.tables.phys.clone(), &field.debris));
        self.start();
    }

    fn start(&mut self) {
        self.p.at = self.cfg.n_debris;
        self.p.t = 0.0;
        self.p.dv_rem = self.mission.dv_max_km_s;
        self.p.visited.iter_mut().for_each(|v| *v = false);
        self.p.n_visited = 0;
        self.p.since_refuel = 0;
        self.p.n_refuel = 0;
        self.p.steps = 0;
        self.done = false;
        self.refresh();
    }

    /// Recompute the mask for the current state and forget the transfer table.
    fn refresh(&mut self) {
        self.transfers = std::cell::OnceCell::new();
        let tables = &*self.tables;
        let phys = &tables.phys;
        if phys.reserve_return || self.eager {
            // the reserve test needs the chosen option's Δv, and an eager env wants the table
            // a row some clone already built is the cheapest source; otherwise an eager env
            // (one visit per object per episode) sweeps rather than building a row
            let tr = if self.eager && tables.cached_row(self.p.at).is_none() {
                self.sweep_transfers()
            } else {
                self.compute_transfers()
            };
            let n = self.cfg.n_debris;
            for (b, t) in tr.iter().enumerate() {
                self.mask[b] = self.p.may_target(b)
                    && t.feasible
                    && (b == n
                        || !phys.reserve_return
                        || self.p.dv_rem - t.dv_km_s >= tables.objects[b].lb_return);
            }
            let _ = self.transfers.set(tr);
            return;
        }
        let row = tables.row(self.p.at);
        let n = self.cfg.n_debris;
        let t_rem = self.t_rem_s();
        for b in 0..=n {
            let extra = if b < n { 0.0 } else { phys.refuel_dwell_s };
            self.mask[b] = self.p.may_target(b)
                && row.feasible(tables, b, self.p.t, self.p.dv_rem, t_rem, extra);
        }
    }

    fn transfer_to(&self, b: usize) -> Transfer {
        let tables = &*self.tables;
        let n = self.cfg.n_debris;
        if b < n && self.p.visited[b] {
            return Transfer::SKIPPED;
        }
        let extra = if b == n {
            tables.phys.refuel_dwell_s
        } else {
            0.0
        };
        tables
            .row(self.p.at)
            .evaluate(tables, b, self.p.t, self.p.dv_rem, self.t_rem_s(), extra)
    }

    /// The same table as [`compute_transfers`](Self::compute_transfers), in one fused pass that
    /// neither builds nor caches the row (an env on each object once per episode).
    fn sweep_transfers(&self) -> Vec<Transfer> {
        thread_local! {
            static SCRATCH: std::cell::RefCell<sweep::SweepScratch> = Default::default();
        }
        let n = self.cfg.n_debris;
        let mut out = Vec::with_capacity(n + 1);
        SCRATCH.with_borrow_mut(|s| {
            self.tables.sweep(
                self.p.at,
                self.p.t,
                self.p.dv_rem,
                self.t_rem_s(),
                |b| b < n && self.p.visited[b],
                s,
                &mut out,
            )
        });
        out
    }

    fn compute_transfers(&self) -> Vec<Transfer> {
        (0..=self.cfg.n_debris)
            .map(|b| self.transfer_to(b))
            .collect()
    }

    /// Take action `a` (0..N−1: debris a; N: refuel). An action outside the mask (or out of
    /// range) leaves the state unchanged, gives reward 0 and terminates (spec §5.4).
    pub fn step(&mut self, a: usize) -> Step {
        let n = self.cfg.n_debris;
        if self.done || a > n || !self.mask[a] {
            self.done = true;
            return Step {
                reward: 0.0,
                terminated: true,
                truncated: false,
                info: self.info(0.0, 0.0, f64::NAN, PlaneMode::A, true),
            };
        }
        let tr = self
            .transfers
            .get()
            .map_or_else(|| self.transfer_to(a), |t| t[a]);
        let (r_p, mode) = self.tables.option_detail(self.p.at, a, tr.option);
        let reward = self.p.advance(a, &tr, &self.tables.phys, &self.mission);
        self.refresh();
        let terminated = self.p.n_visited == n || !self.mask.iter().any(|&m| m);
        let truncated = !terminated && self.p.steps >= max_steps(n);
        self.done = terminated || truncated;
        let h_coe = r_p - self.cfg.re_km;
        Step {
            reward,
            terminated,
            truncated,
            info: self.info(tr.dv_km_s, tr.dt_s, h_coe, mode, false),
        }
    }

    fn info(
        &self,
        dv: f64,
        dt: f64,
        h_coe_km: f64,
        plane_mode: PlaneMode,
        invalid_action: bool,
    ) -> StepInfo {
        StepInfo {
            dv_used_km_s: dv,
            dt_used_s: dt,
            h_coe_km,
            plane_mode,
            t_s: self.p.t,
            dv_rem_km_s: self.p.dv_rem,
            visited_count: self.p.n_visited,
            n_refuel: self.p.n_refuel,
            invalid_action,
        }
    }

    /// Compute the full transfer table at every step (and the mask from it) instead of on first
    /// use. Right when every step's observation is read (training); the default (lazy) suits
    /// search, whose rollouts read only the mask.
    pub fn set_eager_transfers(&mut self, eager: bool) {
        self.eager = eager;
        self.refresh();
    }

    /// The action mask (spec §5.2), length N+1.
    pub fn action_masks(&self) -> &[bool] {
        &self.mask
    }

    /// Alias of [`action_masks`](Self::action_masks), for parity with the paper's `valid_action_mask()`.
    pub fn valid_action_mask(&self) -> &[bool] {
        &self.mask
    }

    /// The transfer table of the current state: what each action would cost (visited debris: [`Transfer::SKIPPED`]).
    pub fn transfers(&self) -> &[Transfer] {
        self.transfers.get_or_init(|| self.compute_transfers())
    }

    /// Write the observation of spec §5.5 into `out`.
    ///
    /// # Panics
    /// If `out.len() != obs_size(N)`.
    pub fn write_observation(&self, out: &mut [f32]) {
        let n = self.cfg.n_debris;
        assert_eq!(out.len(), obs_size(n), "observation buffer length");
        let tables = &*self.tables;
        let ch = &tables.objects[self.p.at];
        let u_c = ch.orbit.u0_rad + ch.n * self.p.t;
        let t_rem = self.t_rem_s();
        let refuel_ok = self.p.since_refuel >= 1;
        let f = |b: bool| if b { 1.0 } else { 0.0 };
        let g = [
            self.p.dv_rem / DVN_KM_S,
            self.p.dv_rem / self.mission.dv_max_km_s,
            self.mission.dv_max_km_s / DVN_KM_S,
            t_rem / TN_S,
            self.p.t / self.mission.duration_s,
            f(refuel_ok),
            f(self.p.at == n),
            self.p.n_visited as f64 / n as f64,
            self.p.n_refuel.min(10) as f64 / 10.0,
            (ch.orbit.r_km - self.cfg.re_km - 750.0) / 50.0,
            (ch.orbit.inc_rad - 96.0 * DEG) / (2.0 * DEG),
            (ch.orbit.raan_rad - tables.phys.station.raan_rad) / (2.0 * DEG),
            u_c.sin(),
            u_c.cos(),
        ];
        for (o, v) in out.iter_mut().zip(g) {
            *o = v as f32;
        }
        let dv_den = self.p.dv_rem.max(1e-6);
        let t_den = t_rem.max(1.0);
        let transfers = self.transfers();
        // the phase angle features of a block of objects at a time, in one vectorised call
        const BLOCK: usize = 64;
        let (mut arg, mut sin, mut cos) = ([0.0; BLOCK], [0.0; BLOCK], [0.0; BLOCK]);
        for (k0, block) in tables.objects.chunks(BLOCK).enumerate() {
            let m = block.len();
            for (a, obj) in arg.iter_mut().zip(block) {
                *a = obj.orbit.u0_rad + obj.n * self.p.t - u_c;
            }
            orbit::sin_cos_batch(&arg[..m], &mut sin[..m], &mut cos[..m]);
            for (i, obj) in block.iter().enumerate() {
                let k = k0 * BLOCK + i;
                let row = &mut out[N_GLOBAL + N_CHASER + N_PER_OBJECT * k..][..N_PER_OBJECT];
                if k < n && self.p.visited[k] {
                    row.fill(0.0);
                    row[0] = 1.0;
                    continue;
                }
                let tr = &transfers[k];
                let vals = [
                    f(if k < n { self.p.visited[k] } else { refuel_ok }),
                    f(self.mask[k]),
                    tr.dv_km_s.clamp(0.0, 5.0),
                    (tr.dt_s / DAY_S).clamp(0.0, 5.0),
                    (tr.dv_km_s / dv_den).clamp(0.0, 2.0),
                    (tr.dt_s / t_den).clamp(0.0, 2.0),
                    obj.lb_return.clamp(0.0, 5.0),
                    (obj.orbit.r_km - ch.orbit.r_km) / 100.0,
                    (obj.orbit.inc_rad - ch.orbit.inc_rad) / (4.0 * DEG),
                    (obj.orbit.raan_rad - ch.orbit.raan_rad) * obj.sin_inc / (4.0 * DEG),
                    sin[i],
                    cos[i],
                ];
                for (o, v) in row.iter_mut().zip(vals) {
                    *o = v as f32;
                }
            }
        }
    }

    /// The observation as a new vector.
    pub fn observation(&self) -> Vec<f32> {
        let mut v = vec![0.0; obs_size(self.cfg.n_debris)];
        self.write_observation(&mut v);
        v
    }

    /// The reward valid action `a` earns (its step's reward; the same in every state).
    pub fn action_reward(&self, a: usize) -> f64 {
        self.tables.phys.action_reward(a, self.n_debris())
    }

    /// The configuration.
    pub fn config(&self) -> &EnvConfig {
        &self.cfg
    }

    /// The shared per-field tables.
    pub fn tables(&self) -> &FieldTables {
        &self.tables
    }

    /// The debris field of the current episode (index k = action k).
    pub fn field(&self) -> DebrisField {
        DebrisField {
            debris: self.tables.objects[..self.cfg.n_debris]
                .iter()
                .map(|o| o.orbit)
                .collect(),
        }
    }

    /// The current mission (after any DR draw).
    pub fn mission(&self) -> Mission {
        self.mission
    }

    /// Number of debris N.
    pub fn n_debris(&self) -> usize {
        self.cfg.n_debris
    }

    /// Number of actions N+1.
    pub fn n_actions(&self) -> usize {
        self.cfg.n_debris + 1
    }

    /// Observation length.
    pub fn obs_size(&self) -> usize {
        obs_size(self.cfg.n_debris)
    }

    /// Index of the object the chaser sits on (N = the station).
    pub fn current_object(&self) -> usize {
        self.p.at
    }

    /// Mission time, s.
    pub fn t_s(&self) -> f64 {
        self.p.t
    }

    /// Time left, s.
    pub fn t_rem_s(&self) -> f64 {
        self.mission.duration_s - self.p.t
    }

    /// Δv left in the tank, km/s.
    pub fn dv_rem_km_s(&self) -> f64 {
        self.p.dv_rem
    }

    /// Visited flags of the debris.
    pub fn visited(&self) -> &[bool] {
        &self.p.visited
    }

    /// Number of debris visited.
    pub fn visited_count(&self) -> usize {
        self.p.n_visited
    }

    /// Number of refuels.
    pub fn n_refuel(&self) -> usize {
        self.p.n_refuel
    }

    /// Visits since the last refuel (refuelling needs at least one).
    pub fn since_refuel(&self) -> usize {
        self.p.since_refuel
    }

    /// Steps taken this episode.
    pub fn steps(&self) -> usize {
        self.p.steps
    }

    /// Play `actions` on a copy of this env: the sum of their rewards, or `Err(i)` when action
    /// `i` is not valid where it comes (the episode has ended, or its mask entry is false or
    /// missing). The check every replayed plan goes through before it is trusted.
    pub fn play(&self, actions: &[usize]) -> std::result::Result<f64, usize> {
        self.play_out(actions).map(|(reward, _)| reward)
    }

    /// [`play`](Self::play), also returning the env where the actions leave it.
    pub fn play_out(&self, actions: &[usize]) -> std::result::Result<(f64, AdrEnv), usize> {
        let mut e = self.clone();
        let mut reward = 0.0;
        for (i, &a) in actions.iter().enumerate() {
            if e.is_done() || !e.mask.get(a).copied().unwrap_or(false) {
                return Err(i);
            }
            reward += e.step(a).reward;
        }
        Ok((reward, e))
    }

    /// Whether the episode has ended.
    pub fn is_done(&self) -> bool {
        self.done
    }

    /// Return-to-station Δv lower bound from object `k`, km/s.
    pub fn return_lower_bound(&self, k: usize) -> f64 {
        self.tables.objects[k].lb_return
    }
}

/// Draw one episode's mission and field from `rng`: with DR, dv_max then duration, then the field.
pub fn draw_episode<R: Rng + ?Sized>(cfg: &EnvConfig, rng: &mut R) -> (Mission, DebrisField) {
    let mission = if cfg.randomize {
        let r = &cfg.randomization;
        let u = |rng: &mut R, [lo, hi]: [f64; 2]| {
            if hi > lo {
                rng.random_range(lo..hi)
            } else {
                lo
            }
        };
        let dv = u(rng, r.dv_max_km_s);
        let days = u(rng, r.duration_days);
        Mission {
            dv_max_km_s: dv,
            duration_s: days * DAY_S,
        }
    } else {
        cfg.mission()
    };
    (mission, DebrisField::sample(rng, cfg))
}

/// Serializable state of a seedable RNG: seed, stream and word position (exact).
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RngState {
    /// The 32-byte seed, hex.
    pub seed: String,
    /// Stream id.
    pub stream: u64,
    /// Word position, decimal (a u128).
    pub word_pos: String,
}

impl RngState {
    /// Capture `rng`.
    pub fn capture(rng: &ChaCha8Rng) -> Self {
        RngState {
            seed: rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }

    /// Rebuild the RNG.
    ///
    /// # Errors
    /// [`crate::Error::Other`] if the strings are malformed.
    pub fn restore(&self) -> Result<ChaCha8Rng> {
        let bad = || crate::Error::Other("malformed RNG state".into());
        if self.seed.len() != 64 {
            return Err(bad());
        }
        let mut seed = [0u8; 32];
        for (i, b) in seed.iter_mut().enumerate() {
            *b = u8::from_str_radix(&self.seed[2 * i..2 * i + 2], 16).map_err(|_| bad())?;
        }
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(self.word_pos.parse::<u128>().map_err(|_| bad())?);
        Ok(rng)
    }
}

/// Everything needed to rebuild an [`AdrEnv`] exactly (for resumable training).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EnvSnapshot {
    /// Mission.
    pub mission: Mission,
    /// Debris orbits.
    pub debris: Vec<crate::orbit::CircularOrbit>,
    /// Current object.
    pub at: usize,
    /// Time, s.
    pub t: f64,
    /// Δv left, km/s.
    pub dv_rem: f64,
    /// Visited flags.
    pub visited: Vec<bool>,
    /// Visits since refuel.
    pub since_refuel: usize,
    /// Refuels.
    pub n_refuel: usize,
    /// Steps.
    pub steps: usize,
    /// Done flag.
    pub done: bool,
    /// Reset RNG.
    pub rng: RngState,
}

impl AdrEnv {
    /// Capture the full state.
    pub fn snapshot(&self) -> EnvSnapshot {
        EnvSnapshot {
            mission: self.mission,
            debris: self.tables.objects[..self.cfg.n_debris]
                .iter()
                .map(|o| o.orbit)
                .collect(),
            at: self.p.at,
            t: self.p.t,
            dv_rem: self.p.dv_rem,
            visited: self.p.visited.clone(),
            since_refuel: self.p.since_refuel,
            n_refuel: self.p.n_refuel,
            steps: self.p.steps,
            done: self.done,
            rng: RngState::capture(&self.rng),
        }
    }

    /// Restore a state captured by [`snapshot`](Self::snapshot) from an env of the same config.
    ///
    /// # Errors
    /// [`crate::Error::Other`] if the snapshot does not fit this env's debris count.
    pub fn restore(&mut self, s: &EnvSnapshot) -> Result<()> {
        let n = self.cfg.n_debris;
        if s.debris.len() != n || s.visited.len() != n || s.at > n {
            return Err(crate::Error::Other(
                "environment snapshot does not match n_debris".into(),
            ));
        }
        self.mission = s.mission;
        self.tables = Arc::new(FieldTables::new(self.tables.phys.clone(), &s.debris));
        self.p.at = s.at;
        self.p.t = s.t;
        self.p.dv_rem = s.dv_rem;
        self.p.visited.clone_from(&s.visited);
        self.p.n_visited = s.visited.iter().filter(|&&v| v).count();
        self.p.since_refuel = s.since_refuel;
        self.p.n_refuel = s.n_refuel;
        self.p.steps = s.steps;
        self.done = s.done;
        self.rng = s.rng.restore()?;
        self.refresh();
        Ok(())
    }
}

#[cfg(test)]
mod tests;
