//! The cached-row path of the transfer model, for search: [`FieldTables`] holds what depends
//! only on the field, and a [`Row`] everything that depends only on the two orbits of a
//! (chaser object, target) pair (plane geometry, leg times and costs, the constant part of the
//! phase equation), computed when the chaser first sits on that object and shared by all
//! clones through an `Arc`. A step then costs only the phase terms: [`Row::evaluate`] (one
//! multiply-subtract and one wrap per option, all options of a target in one vectorised pass
//! over the row's columns, then the sweep's choice rule, `formulas::pick`). Agrees with the
//! scalar port to rounding, with the sweep and with the scalar loops it replaced bit for bit
//! (tested).

use std::sync::{Arc, OnceLock};

use super::config::Physics;
#[cfg(test)]
use super::formulas::J_TIE_KM_S;
use super::formulas::{
    LANES, Limits, ObjectStatic, OffsetSoa, OffsetStatic, OptionStatics, PairStatics, Phase,
    TargetTerms, chaser_phasing_radii, fill_radii, min_of, pick, pick_fixed,
};
use super::transfer::{PlaneMode, return_dv_lower_bound};
use crate::orbit::{self, CircularOrbit, FrameSoa, NodeAngles, TWO_PI};

#[cfg(test)]
const INV_TWO_PI: f64 = 1.0 / TWO_PI;

/// Static data of one (chaser object, target, candidate) option pair (both modes).
#[derive(Clone, Copy, Debug, Default)]
pub struct CandStatic {
    /// Phasing radius, km.
    pub r_p: f64,
    /// Radius validity of spec §4.5.
    pub valid: bool,
    /// Leg 1 present.
    pub leg1: bool,
    /// r_p < r_t: the coast gains on the target.
    pub below: bool,
    /// Constant part of X = k − (n_t − n_c)(t + w).
    pub k: f64,
    /// 1/ρ, s/rad.
    pub inv_rho: f64,
    /// 1/n_p, s/rad (time to the node on the coast).
    pub inv_np: f64,
    /// t1 + t2 + t_term, s.
    pub fixed_t: f64,
    /// Total Δv of mode A, km/s.
    pub dv_a: f64,
    /// Total Δv of mode B, km/s.
    pub dv_b: f64,
}

/// Static data of one (chaser object, target) pair.
#[derive(Clone, Debug)]
pub struct PairStatic {
    /// Node angles from chaser object to target.
    pub geom: NodeAngles,
    /// n_t − n_c, rad/s.
    pub dn: f64,
}

/// The scalar option formulas (the reference of the vectorised [`option_costs`], in tests).
#[cfg(test)]
impl Phase {
    #[inline]
    fn tau(s: &CandStatic, phi: f64) -> f64 {
        let x = s.k - phi;
        orbit::wrap_fast(if s.below { -x } else { x }, TWO_PI, INV_TWO_PI) * s.inv_rho
    }

    /// Duration of mode A, or `None` when the coast holds no node crossing (or the radius is invalid).
    #[inline]
    fn dt_a(&self, s: &CandStatic) -> Option<f64> {
        if !s.valid {
            return None;
        }
        let tau = Self::tau(s, self.phi_a);
        let m = if s.leg1 { self.m1 } else { self.m0 };
        (self.coplanar || m * s.inv_np <= tau).then_some(tau + s.fixed_t)
    }

    /// Duration of mode B (always valid for a valid radius).
    #[inline]
    fn dt_b(&self, s: &CandStatic) -> f64 {
        self.w + Self::tau(s, self.phi_b) + s.fixed_t
    }
}

/// The running choice of the scalar reference (`Row::evaluate_scalar`): (J, Δv, Δt, option)
/// of the best feasible option and of the best option at all.
#[cfg(test)]
struct Pick {
    best: (f64, f64, f64, u16),
    best_any: (f64, f64, f64, u16),
    kappa: f64,
    lim: Limits,
}

#[cfg(test)]
impl Pick {
    #[inline]
    fn consider(&mut self, idx: usize, dv: f64, dt: f64) {
        let j = dv + self.kappa * dt;
        if j < self.best_any.0 - J_TIE_KM_S {
            self.best_any = (j, dv, dt, idx as u16);
        }
        if self.lim.fits(dv, dt) && j < self.best.0 - J_TIE_KM_S {
            self.best = (j, dv, dt, idx as u16);
        }
    }
}

/// All pairs from one chaser object, computed when the chaser first sits on that object.
#[derive(Clone, Debug)]
pub struct Row {
    /// Index of the chaser object.
    pub from: usize,
    /// One per target object (N debris, then the station).
    pub pairs: Vec<PairStatic>,
    /// The candidates, as columns for the vectorised choice.
    cols: RowCols,
    /// Per target, the least Δv (km/s) and the least fixed duration (s) of its valid options
    /// (+∞ where none is valid): what any transfer to it costs at least, at any time (the
    /// phase waits only add to the fixed part). Bounds for searches ([`Replay::must_fail`]),
    /// and the test before the fitting kernel (`Row::may_fit`).
    ///
    /// [`Replay::must_fail`]: super::Replay::must_fail
    pub least: Vec<(f64, f64)>,
}

/// A row's candidates as columns in one buffer, target-major (all columns of one target, then
/// the next target's), each target's `C` entries padded with invalid ones to whole AVX2
/// vectors (`stride` per column). Flags are 0.0 / 1.0 and the phase equation's direction a
/// factor ±1 (0 in padding), so that the option loop stays branch-free; an invalid slot has
/// infinite Δv ([`RowCols::zeroed`]). One target's columns are one contiguous block (1.3 KB
/// with the default 16 candidates) because a search reads rows in no order and a whole row
/// is larger than L2: column-major, one evaluation touched ten blocks 8 KB apart.
#[derive(Clone, Debug)]
struct RowCols {
    stride: usize,
    data: Vec<f64>,
}

impl RowCols {
    // the columns the fitting kernel reads first, contiguous (1 KB with 16 candidates)
    const K: usize = 0;
    const SIGN: usize = 1;
    const INV_RHO: usize = 2;
    const INV_NP: usize = 3;
    const LEG1: usize = 4;
    const FIXED_T: usize = 5;
    const DV_A: usize = 6;
    const DV_B: usize = 7;
    const VALID: usize = 8;
    const R_P: usize = 9;
    const COLUMNS: usize = 10;

    /// Columns for `targets` targets of `c_n` candidates each, all invalid: zeros, but an
    /// infinite Δv in both modes, so that an invalid slot never fits any limits (the fitting
    /// kernel, [`fitting_costs`], needs no validity test; [`Phase::option_cost`] gives +∞ for
    /// it either way).
    fn zeroed(targets: usize, c_n: usize) -> Self {
        let stride = c_n.next_multiple_of(LANES);
        let mut data = vec![0.0; Self::COLUMNS * targets * stride];
        for block in data.chunks_exact_mut(Self::COLUMNS * stride) {
            block[Self::DV_A * stride..(Self::DV_A + 1) * stride].fill(f64::INFINITY);
            block[Self::DV_B * stride..(Self::DV_B + 1) * stride].fill(f64::INFINITY);
        }
        RowCols { stride, data }
    }

    /// Store candidate `i` of target `b`.
    fn set(&mut self, b: usize, i: usize, s: &CandStatic) {
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        for (c, v) in [
            (Self::K, s.k),
            (Self::SIGN, if s.below { -1.0 } else { 1.0 }),
            (Self::INV_RHO, s.inv_rho),
            (Self::INV_NP, s.inv_np),
            (Self::LEG1, flag(s.leg1)),
            (Self::VALID, flag(s.valid)),
            (Self::FIXED_T, s.fixed_t),
            (Self::DV_A, s.dv_a),
            (Self::DV_B, s.dv_b),
            (Self::R_P, s.r_p),
        ] {
            self.data[(b * Self::COLUMNS + c) * self.stride + i] = v;
        }
    }

    /// Column `c` of target `b` (`stride` entries).
    #[inline]
    fn col(&self, c: usize, b: usize) -> &[f64] {
        let at = (b * Self::COLUMNS + c) * self.stride;
        &self.data[at..at + self.stride]
    }

    /// All columns of target `b` (`COLUMNS` × `stride` entries).
    #[inline]
    fn block(&self, b: usize) -> &[f64] {
        let w = Self::COLUMNS * self.stride;
        &self.data[b * w..(b + 1) * w]
    }

    /// Candidate `i` of target `b` as stored (the scalar reference of the tests reads this).
    #[cfg(test)]
    fn cand(&self, b: usize, i: usize) -> CandStatic {
        let v = |c: usize| self.col(c, b)[i];
        CandStatic {
            r_p: v(Self::R_P),
            valid: v(Self::VALID) > 0.5,
            leg1: v(Self::LEG1) > 0.5,
            below: v(Self::SIGN) < 0.0,
            k: v(Self::K),
            inv_rho: v(Self::INV_RHO),
            inv_np: v(Self::INV_NP),
            fixed_t: v(Self::FIXED_T),
            dv_a: v(Self::DV_A),
            dv_b: v(Self::DV_B),
        }
    }

    /// The `C` candidates of target `b` (tests).
    #[cfg(test)]
    fn cands(&self, b: usize, c_n: usize) -> Vec<CandStatic> {
        (0..c_n).map(|i| self.cand(b, i)).collect()
    }
}

/// One target's columns as the option kernels read them, `n` entries each (separate slices,
/// as in the sweep, tell the compiler nothing aliases).
#[derive(Clone, Copy)]
struct TargetCols<'a> {
    k: &'a [f64],
    sign: &'a [f64],
    inv_rho: &'a [f64],
    inv_np: &'a [f64],
    leg1: &'a [f64],
    valid: &'a [f64],
    fixed_t: &'a [f64],
    dv_a: &'a [f64],
    dv_b: &'a [f64],
}

impl<'a> TargetCols<'a> {
    /// The first `n` entries of each column of a target's `block` (`stride` per column).
    #[inline(always)]
    fn of_block(block: &'a [f64], stride: usize, n: usize) -> Self {
        let col = |c: usize| &block[c * stride..c * stride + n];
        TargetCols {
            k: col(RowCols::K),
            sign: col(RowCols::SIGN),
            inv_rho: col(RowCols::INV_RHO),
            inv_np: col(RowCols::INV_NP),
            leg1: col(RowCols::LEG1),
            valid: col(RowCols::VALID),
            fixed_t: col(RowCols::FIXED_T),
            dv_a: col(RowCols::DV_A),
            dv_b: col(RowCols::DV_B),
        }
    }

    /// Entry `i` as the formulas take it.
    #[inline(always)]
    fn at(&self, i: usize) -> OptionStatics {
        OptionStatics {
            k: self.k[i],
            sign: self.sign[i],
            inv_rho: self.inv_rho[i],
            inv_np: self.inv_np[i],
            leg1: self.leg1[i] > 0.5,
            valid: self.valid[i] > 0.5,
            fixed_t: self.fixed_t[i],
            dv_a: self.dv_a[i],
            dv_b: self.dv_b[i],
        }
    }
}

/// Per-thread output of [`option_costs`]: per slot (mode A's `stride` slots, then mode B's)
/// J, J where the option fits (else +∞) and the duration.
#[derive(Default)]
struct OptionCosts {
    j: Vec<f64>,
    jf: Vec<f64>,
    dt: Vec<f64>,
}

thread_local! {
    static COSTS: std::cell::RefCell<OptionCosts> = Default::default();
}

avx2_or_plain! {
    /// Every option's J, fitting J and duration for one target (its columns), written to
    /// `j`, `jf`, `dt` (mode A's slots, then mode B's), and what `ask` asks: the option the
    /// sequential tie rule chooses among those that fit (else among all), or only whether one
    /// fits (the sweep's rule, [`pick`]: the same choice as the scalar loop, see there); the
    /// formulas are the sweep's ([`Phase::option_cost`], the scalar `dt_a` and `dt_b` with a
    /// wrap that gives the same values), so the choice is the scalar loop's to the bit
    /// (tested).
    #[allow(clippy::too_many_arguments)]
    fn option_costs(
        ph: &Phase,
        kappa: f64,
        lim: &Limits,
        cols: TargetCols<'_>,
        j: &mut [f64],
        jf: &mut [f64],
        dt: &mut [f64],
        ask: Ask,
    ) -> Choice {
        let n = cols.k.len();
        let (ja, jb) = j[..2 * n].split_at_mut(n);
        let (jfa, jfb) = jf[..2 * n].split_at_mut(n);
        let (dta, dtb) = dt[..2 * n].split_at_mut(n);
        for i in 0..n {
            let c = ph.option_cost(&cols.at(i), kappa, lim);
            (ja[i], dta[i], jfa[i]) = (c.j_a, c.d_a, c.jf_a);
            (jb[i], dtb[i], jfb[i]) = (c.j_b, c.d_b, c.jf_b);
        }
        // the choice in the same (vectorised) function
        if ask == Ask::Exists {
            return if min_of(&jf[..2 * n]) < f64::INFINITY {
                Choice::Exists
            } else {
                Choice::None
            };
        }
        let f = pick(&jf[..2 * n]);
        if f != usize::MAX {
            Choice::Fits(f)
        } else if ask == Ask::FitsOrBest {
            match pick(&j[..2 * n]) {
                usize::MAX => Choice::None,
                s => Choice::Best(s),
            }
        } else {
            Choice::None
        }
    }
}

/// Most slots per mode that [`fitting_costs`]' stack buffer holds: the default 16 candidates
/// (the buffer is filled before each use, so it is kept small); rows with more candidates per
/// target (longer offset lists) take [`option_costs`]' thread-local buffers instead.
const FIT_STRIDE_MAX: usize = 16;

avx2_or_plain! {
    /// [`option_costs`] for the questions that need only the options that fit (plan replays
    /// and feasibility tests), on one target's block of columns (`stride` per column, see
    /// [`RowCols`]): each option's fitting J (+∞ where it does not fit), in a stack buffer of
    /// mode A's slots then mode B's, then the slot the tie rule chooses among them
    /// (`usize::MAX` if none fits) and its duration, or with `exists` only whether one fits
    /// (slot `0` or `usize::MAX`). The same time terms as [`Phase::option_cost`]
    /// ([`Phase::times`]) and the same choice rule ([`pick_fixed`] is [`pick`]), so the same
    /// choice to the bit (tested, with the default 16 candidates, fewer and more); without
    /// the J and duration stores that only the best-at-all fallback reads, and without the
    /// validity tests that the columns make redundant (see the loop). These made a plan
    /// replay about a fifth faster than `option_cost` itself did (fewer instructions per
    /// call under callgrind: 370 against 605).
    fn fitting_costs(
        ph: &Phase,
        kappa: f64,
        lim: &Limits,
        block: &[f64],
        stride: usize,
        exists: bool,
    ) -> (usize, f64) {
        // the default 16 candidates with every offset a constant (no bounds checks left)
        if stride == FIT_STRIDE_MAX {
            fitting_kernel(ph, kappa, lim, block, FIT_STRIDE_MAX, exists)
        } else {
            fitting_kernel(ph, kappa, lim, block, stride, exists)
        }
    }
}

/// [`fitting_costs`]' body, inlined into both of its calls (one with a constant stride).
#[inline(always)]
fn fitting_kernel(
    ph: &Phase,
    kappa: f64,
    lim: &Limits,
    block: &[f64],
    stride: usize,
    exists: bool,
) -> (usize, f64) {
    let n = stride.min(FIT_STRIDE_MAX);
    let block = &block[..RowCols::COLUMNS * stride];
    let cols = TargetCols::of_block(block, stride, n);
    let mut jf = [f64::INFINITY; 2 * FIT_STRIDE_MAX];
    let (jfa, jfb) = jf[..2 * n].split_at_mut(n);
    for i in 0..n {
        let s = cols.at(i);
        let t = ph.times(&s);
        // `option_cost`'s fitting J with its two validity tests folded away: an invalid
        // slot has infinite Δv (`RowCols::zeroed`), so it fails the Δv limit, and a
        // coplanar pair's node time is 0 (`Phase::new`), never more than the coast (≥ 0)
        let fa = (t.m_np <= t.tau_a) & lim.fits(s.dv_a, t.d_a);
        jfa[i] = if fa {
            s.dv_a + kappa * t.d_a
        } else {
            f64::INFINITY
        };
        jfb[i] = if lim.fits(s.dv_b, t.d_b) {
            s.dv_b + kappa * t.d_b
        } else {
            f64::INFINITY
        };
    }
    // the whole buffer: its entries past 2n are +∞
    if exists {
        return (
            if min_of(&jf) < f64::INFINITY {
                0
            } else {
                usize::MAX
            },
            0.0,
        );
    }
    let slot = pick_fixed(&jf);
    if slot == usize::MAX {
        return (slot, 0.0);
    }
    // the chosen option's duration, by the same formula, for that option alone
    let t = ph.times(&cols.at(if slot < n { slot } else { slot - n }));
    (slot, if slot < n { t.d_a } else { t.d_b })
}

/// What [`option_costs`] is asked for.
#[derive(Clone, Copy, PartialEq)]
enum Ask {
    /// Whether some option fits.
    Exists,
    /// The best option that fits.
    Fits,
    /// The best option that fits, else the best option at all.
    FitsOrBest,
}

/// What [`option_costs`] chose: the slot of the best option that fits; else (when asked) the
/// slot of the best option at all; some option fits (asked only that); none.
#[derive(Clone, Copy)]
enum Choice {
    Fits(usize),
    Best(usize),
    Exists,
    None,
}

/// The dynamic result for one target: what the planner pays.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Transfer {
    /// Δv of the chosen option, km/s.
    pub dv_km_s: f64,
    /// Duration of the chosen option, s (refuel dwell not included).
    pub dt_s: f64,
    /// Whether the chosen option fits the remaining resources.
    pub feasible: bool,
    /// Normative index of the chosen option (mode·C + c); `u16::MAX` if not computed.
    pub option: u16,
}

impl Transfer {
    /// Marker for targets not computed (visited debris).
    pub const SKIPPED: Transfer = Transfer {
        dv_km_s: f64::INFINITY,
        dt_s: f64::INFINITY,
        feasible: false,
        option: u16::MAX,
    };

    /// Greedy-ratio's cost of this transfer (spec §8.1): its share of the Δv left plus its share
    /// of the time left.
    #[inline]
    pub fn ratio(&self, dv_rem_km_s: f64, t_rem_s: f64) -> f64 {
        self.dv_km_s / dv_rem_km_s.max(1e-6) + self.dt_s / t_rem_s.max(1.0)
    }
}

/// Per-field tables shared by an environment and all its clones.
#[derive(Debug)]
pub struct FieldTables {
    /// The constants.
    pub phys: Arc<Physics>,
    /// N debris then the station.
    pub objects: Vec<ObjectStatic>,
    /// Per target and fixed offset, as structure of arrays (target-major), each target's
    /// entries padded with invalid ones to [`OffsetSoa::stride`] so that the sweep's loop
    /// over them runs in whole vectors.
    pub(crate) soa: OffsetSoa,
    /// The objects' plane frames as structure of arrays.
    pub(crate) frames: FrameSoa,
    rows: Vec<OnceLock<Row>>,
}

impl FieldTables {
    /// Precompute the per-object and per-(target, offset) tables of `debris` plus the station.
    pub fn new(phys: Arc<Physics>, debris: &[CircularOrbit]) -> Self {
        let mu = phys.mu;
        let objects: Vec<ObjectStatic> = debris
            .iter()
            .chain(std::iter::once(&phys.station))
            .map(|o| {
                let n = orbit::mean_motion(mu, o.r_km);
                ObjectStatic {
                    orbit: *o,
                    n,
                    v: orbit::v_circ(mu, o.r_km),
                    frame: o.frame(),
                    dv_term: 2.0 * n * phys.se_semi_major_km,
                    t_term: phys.n_term_orbits * TWO_PI / n,
                    lb_return: return_dv_lower_bound(&phys, o),
                    sin_inc: o.inc_rad.sin(),
                }
            })
            .collect();
        let stride = OffsetSoa::stride(phys.offsets_km.len());
        let mut soa = OffsetSoa::zeroed(objects.len() * stride);
        for (k, t) in objects.iter().enumerate() {
            let terms = TargetTerms::new(&phys, t);
            fill_radii(
                &terms,
                t.orbit.r_km,
                &phys.offsets_km,
                true,
                &mut soa,
                k * stride,
            );
        }
        let rows = (0..objects.len()).map(|_| OnceLock::new()).collect();
        FieldTables {
            frames: FrameSoa::new(objects.iter().map(|o| &o.frame)),
            phys,
            objects,
            soa,
            rows,
        }
    }

    /// The statics of the two chaser-dependent phasing radii to target `b` from a chaser at
    /// radius `ra` — the co-elliptic fraction of the gap, and direct — as entries 0 and 1 of
    /// `out` (resized to 2).
    pub(crate) fn chaser_radii(&self, ra: f64, b: usize, out: &mut OffsetSoa) {
        let p = &*self.phys;
        let tb = &self.objects[b];
        let rt = tb.orbit.r_km;
        out.resize(2);
        let radii = chaser_phasing_radii(p, ra, rt);
        fill_radii(&TargetTerms::new(p, tb), 0.0, &radii, false, out, 0);
    }

    /// Phasing radius (km) and mode of option `option` from object `a` to target `b`, without
    /// the row (the same value as [`Row::option_detail`]).
    pub fn option_detail(&self, a: usize, b: usize, option: u16) -> (f64, PlaneMode) {
        let p = &*self.phys;
        let c_n = p.n_candidates();
        let o = option as usize;
        let mode = if o >= c_n { PlaneMode::B } else { PlaneMode::A };
        let ra = self.objects[a].orbit.r_km;
        let rt = self.objects[b].orbit.r_km;
        let r_p = match o % c_n {
            c @ (0 | 1) => chaser_phasing_radii(p, ra, rt)[c],
            c => self.soa.r_p[b * OffsetSoa::stride(p.offsets_km.len()) + c - 2],
        };
        (r_p, mode)
    }

    /// Number of objects (N debris + the station).
    pub fn n_objects(&self) -> usize {
        self.objects.len()
    }

    /// Candidates per target and mode.
    pub fn n_candidates(&self) -> usize {
        self.phys.n_candidates()
    }

    /// The row of chaser object `a` if some clone has already built it.
    pub fn cached_row(&self, a: usize) -> Option<&Row> {
        self.rows[a].get()
    }

    /// The row of chaser object `a`, computed on first use.
    pub fn row(&self, a: usize) -> &Row {
        self.rows[a].get_or_init(|| self.build_row(a))
    }

    fn build_row(&self, a: usize) -> Row {
        let p = &*self.phys;
        let ca = &self.objects[a];
        let ra = ca.orbit.r_km;
        let c_n = p.n_candidates();
        let n_off = p.offsets_km.len();
        let stride = OffsetSoa::stride(n_off);
        let mut pairs = Vec::with_capacity(self.objects.len());
        let mut cols = RowCols::zeroed(self.objects.len(), c_n);
        let chaser = PairStatics::chaser(p.mu, ca);
        let mut least = Vec::with_capacity(self.objects.len());
        for (b, tb) in self.objects.iter().enumerate() {
            let geom = NodeAngles::between(&ca.frame, &tb.frame);
            let ps = chaser.to(tb, &geom);
            let mut i = 0;
            let (mut dv_min, mut t_min) = (f64::INFINITY, f64::INFINITY);
            let mut push = |o: &OffsetStatic| {
                i += 1;
                if !o.valid {
                    return;
                }
                let c = ps.candidate(o.r_p, o.sqrt_2rp, o.v_p, o.t2, o.dvh2, o.k_part);
                dv_min = dv_min.min(c.dv_a).min(c.dv_b);
                t_min = t_min.min(c.fixed_t);
                cols.set(
                    b,
                    i - 1,
                    &CandStatic {
                        r_p: o.r_p,
                        valid: true,
                        leg1: c.leg1,
                        below: o.below,
                        k: c.k,
                        inv_rho: o.inv_rho,
                        inv_np: o.inv_np,
                        fixed_t: c.fixed_t,
                        dv_a: c.dv_a,
                        dv_b: c.dv_b,
                    },
                );
            };
            let tt = TargetTerms::new(p, tb);
            for rp in chaser_phasing_radii(p, ra, tb.orbit.r_km) {
                push(&tt.radius(rp, false));
            }
            for i in b * stride..b * stride + n_off {
                push(&self.soa.get(i));
            }
            pairs.push(PairStatic {
                geom,
                dn: tb.n - ca.n,
            });
            least.push((dv_min, t_min));
        }
        Row {
            from: a,
            pairs,
            cols,
            least,
        }
    }
}

impl Row {
    /// Evaluate the transfer to target `b` from this row's object at time `t_s` with the given
    /// resources; `extra_s` is added to the duration in the time test (refuel dwell).
    ///
    /// The options, in index order, each replace the best when its J is lower by more than the
    /// tie tolerance; every option is computed in one vectorised pass and the rule applied by
    /// the sweep's rule, `pick` (the same choice, see there).
    #[inline]
    pub fn evaluate(
        &self,
        tables: &FieldTables,
        b: usize,
        t_s: f64,
        dv_rem: f64,
        t_rem: f64,
        extra_s: f64,
    ) -> Transfer {
        let lim = Limits::new(dv_rem, t_rem, extra_s);
        let ph = self.phase(tables, b, t_s);
        self.with_costs(tables, b, &ph, &lim, Ask::FitsOrBest, |o, s, c| match c {
            Choice::Fits(slot) => self.slot_transfer(tables, b, s, slot, o.dt[slot], true),
            Choice::Best(slot) => self.slot_transfer(tables, b, s, slot, o.dt[slot], false),
            // no valid option at all (the scalar rule's untouched start); `Exists` is not asked
            Choice::None | Choice::Exists => Transfer {
                dv_km_s: 0.0,
                dt_s: 0.0,
                feasible: false,
                option: u16::MAX,
            },
        })
    }

    /// The option [`evaluate`](Self::evaluate) picks when one fits, else `None` (plan
    /// replays, which need only the option taken).
    #[inline]
    pub fn pick_feasible(
        &self,
        tables: &FieldTables,
        b: usize,
        t_s: f64,
        dv_rem: f64,
        t_rem: f64,
        extra_s: f64,
    ) -> Option<Transfer> {
        let lim = Limits::new(dv_rem, t_rem, extra_s);
        if !self.may_fit(b, &lim) {
            return None;
        }
        let ph = self.phase(tables, b, t_s);
        // (slot, duration) comes back in registers and the transfer is built once: a transfer
        // built on each of two paths merged through the stack (a store-forwarding stall)
        let (slot, dt) = self.fitting_slot(tables, b, &ph, &lim, false);
        (slot != usize::MAX)
            .then(|| self.slot_transfer(tables, b, self.cols.stride, slot, dt, true))
    }

    /// Whether any option to target `b` fits the resources; the same test as
    /// [`evaluate`](Self::evaluate)'s `feasible`.
    #[inline]
    pub fn feasible(
        &self,
        tables: &FieldTables,
        b: usize,
        t_s: f64,
        dv_rem: f64,
        t_rem: f64,
        extra_s: f64,
    ) -> bool {
        let lim = Limits::new(dv_rem, t_rem, extra_s);
        if !self.may_fit(b, &lim) {
            return false;
        }
        let ph = self.phase(tables, b, t_s);
        self.fitting_slot(tables, b, &ph, &lim, true).0 != usize::MAX
    }

    /// Whether the target's least Δv and least fixed duration ([`least`](Self::least)) fit
    /// `lim`. Every option costs at least those (its waits are non-negative), so where they do
    /// not, no option fits: the fitting kernel's answer without its work, and without the
    /// phase terms (2 % of the instructions of the 1 600 000-plan row on a held-out nominal
    /// field, the same plans).
    #[inline]
    fn may_fit(&self, b: usize, lim: &Limits) -> bool {
        let (dv_min, t_min) = self.least[b];
        lim.fits(dv_min, t_min)
    }

    /// The slot of the option to target `b` that fits and its duration (slot `usize::MAX`:
    /// none; with `exists`, any slot: some option fits): [`fitting_costs`], or for rows with
    /// more than [`FIT_STRIDE_MAX`] slots per mode [`fitting_slot_wide`](Self::fitting_slot_wide).
    #[inline]
    fn fitting_slot(
        &self,
        tables: &FieldTables,
        b: usize,
        ph: &Phase,
        lim: &Limits,
        exists: bool,
    ) -> (usize, f64) {
        let c = &self.cols;
        if c.stride > FIT_STRIDE_MAX {
            return self.fitting_slot_wide(tables, b, ph, lim, exists);
        }
        fitting_costs(ph, tables.phys.kappa, lim, c.block(b), c.stride, exists)
    }

    /// [`fitting_slot`](Self::fitting_slot) for rows wider than its stack buffer, through
    /// [`option_costs`].
    #[cold]
    #[inline(never)]
    fn fitting_slot_wide(
        &self,
        tables: &FieldTables,
        b: usize,
        ph: &Phase,
        lim: &Limits,
        exists: bool,
    ) -> (usize, f64) {
        let ask = if exists { Ask::Exists } else { Ask::Fits };
        self.with_costs(tables, b, ph, lim, ask, |o, _, c| match c {
            Choice::Fits(slot) => (slot, o.dt[slot]),
            Choice::Exists => (0, 0.0),
            Choice::Best(_) | Choice::None => (usize::MAX, 0.0),
        })
    }

    /// Run [`option_costs`] for target `b` at phase `ph` into this thread's buffers and hand
    /// them, the slots per mode and the choice to `f`.
    #[inline]
    fn with_costs<R>(
        &self,
        tables: &FieldTables,
        b: usize,
        ph: &Phase,
        lim: &Limits,
        ask: Ask,
        f: impl FnOnce(&OptionCosts, usize, Choice) -> R,
    ) -> R {
        let c = &self.cols;
        let s = c.stride;
        COSTS.with_borrow_mut(|o| {
            if o.j.len() < 2 * s {
                for v in [&mut o.j, &mut o.jf, &mut o.dt] {
                    v.resize(2 * s, f64::INFINITY);
                }
            }
            let choice = option_costs(
                ph,
                tables.phys.kappa,
                lim,
                TargetCols::of_block(c.block(b), s, s),
                &mut o.j,
                &mut o.jf,
                &mut o.dt,
                ask,
            );
            f(o, s, choice)
        })
    }

    /// The transfer of slot `slot` (of `s` per mode) to target `b`.
    #[inline]
    fn slot_transfer(
        &self,
        tables: &FieldTables,
        b: usize,
        s: usize,
        slot: usize,
        dt_s: f64,
        feasible: bool,
    ) -> Transfer {
        let c = &self.cols;
        let (dv, option) = if slot < s {
            (c.col(RowCols::DV_A, b)[slot], slot)
        } else {
            (
                c.col(RowCols::DV_B, b)[slot - s],
                tables.n_candidates() + slot - s,
            )
        };
        Transfer {
            dv_km_s: dv,
            dt_s,
            feasible,
            option: option as u16,
        }
    }

    /// The time-dependent terms shared by every option to target `b` at time `t_s`.
    #[inline]
    fn phase(&self, tables: &FieldTables, b: usize, t_s: f64) -> Phase {
        let ca = &tables.objects[self.from];
        let pair = &self.pairs[b];
        let u_a = ca.orbit.u0_rad + ca.n * t_s;
        Phase::new(&pair.geom, pair.dn, ca.n, u_a, t_s)
    }

    /// Phasing radius (km) and mode of option `option` to target `b`.
    pub fn option_detail(&self, tables: &FieldTables, b: usize, option: u16) -> (f64, PlaneMode) {
        let c_n = tables.n_candidates();
        let o = option as usize;
        let mode = if o >= c_n { PlaneMode::B } else { PlaneMode::A };
        (self.cols.col(RowCols::R_P, b)[o % c_n], mode)
    }
}

/// The scalar loops the vectorised choice replaced, kept as its reference in tests.
#[cfg(test)]
impl Row {
    /// Evaluate the transfer to target `b` from this row's object at time `t_s` with the given
    /// resources; `extra_s` is added to the duration in the time test (refuel dwell).
    #[inline]
    pub(crate) fn evaluate_scalar(
        &self,
        tables: &FieldTables,
        b: usize,
        t_s: f64,
        dv_rem: f64,
        t_rem: f64,
        extra_s: f64,
    ) -> Transfer {
        let c_n = tables.n_candidates();
        let ph = self.phase(tables, b, t_s);
        let kappa = tables.phys.kappa;
        let cands = self.cols.cands(b, c_n);
        let mut pk = Pick {
            best: (f64::INFINITY, 0.0, 0.0, u16::MAX),
            best_any: (f64::INFINITY, 0.0, 0.0, u16::MAX),
            kappa,
            lim: Limits::new(dv_rem, t_rem, extra_s),
        };
        // options in index order, each replacing the best when its J is lower by more than the
        // tie tolerance
        for (c, s) in cands.iter().enumerate() {
            if let Some(dt) = ph.dt_a(s) {
                pk.consider(c, s.dv_a, dt);
            }
        }
        for (c, s) in cands.iter().enumerate() {
            if s.valid {
                pk.consider(c_n + c, s.dv_b, ph.dt_b(s));
            }
        }
        let (best, best_any) = (pk.best, pk.best_any);
        let (feasible, pick) = if best.3 != u16::MAX {
            (true, best)
        } else {
            (false, best_any)
        };
        Transfer {
            dv_km_s: pick.1,
            dt_s: pick.2,
            feasible,
            option: pick.3,
        }
    }

    /// The option `evaluate_scalar` picks when one fits, else `None`: the same
    /// choice (the fitting options in index order, the same tie rule), without the phase terms
    /// of options whose Δv or fixed time alone does not fit (plan replays, which need only the
    /// option taken).
    #[inline]
    pub(crate) fn pick_feasible_scalar(
        &self,
        tables: &FieldTables,
        b: usize,
        t_s: f64,
        dv_rem: f64,
        t_rem: f64,
        extra_s: f64,
    ) -> Option<Transfer> {
        let c_n = tables.n_candidates();
        let lim = Limits::new(dv_rem, t_rem, extra_s);
        let ph = self.phase(tables, b, t_s);
        let kappa = tables.phys.kappa;
        let cands = self.cols.cands(b, c_n);
        let mut best = (f64::INFINITY, 0.0, 0.0, u16::MAX);
        let mut consider = |idx: usize, dv: f64, dt: f64| {
            let j = dv + kappa * dt;
            if lim.fits(dv, dt) && j < best.0 - J_TIE_KM_S {
                best = (j, dv, dt, idx as u16);
            }
        };
        // a duration is its fixed part plus non-negative waits, so `fixed_t` alone can rule out
        for (c, s) in cands.iter().enumerate() {
            if s.dv_a <= lim.dv_km_s
                && s.fixed_t <= lim.t_s
                && let Some(dt) = ph.dt_a(s)
            {
                consider(c, s.dv_a, dt);
            }
        }
        for (c, s) in cands.iter().enumerate() {
            if s.valid && s.dv_b <= lim.dv_km_s && s.fixed_t <= lim.t_s {
                consider(c_n + c, s.dv_b, ph.dt_b(s));
            }
        }
        (best.3 != u16::MAX).then_some(Transfer {
            dv_km_s: best.1,
            dt_s: best.2,
            feasible: true,
            option: best.3,
        })
    }

    /// Whether any option to target `b` fits the resources; the same test as
    /// `evaluate_scalar`'s `feasible`, stopping at the first option that fits.
    #[inline]
    pub(crate) fn feasible_scalar(
        &self,
        tables: &FieldTables,
        b: usize,
        t_s: f64,
        dv_rem: f64,
        t_rem: f64,
        extra_s: f64,
    ) -> bool {
        let c_n = tables.n_candidates();
        let lim = Limits::new(dv_rem, t_rem, extra_s);
        let ph = self.phase(tables, b, t_s);
        self.cols.cands(b, c_n).iter().any(|s| {
            s.valid
                && s.fixed_t <= lim.t_s
                && ((s.dv_a <= lim.dv_km_s && ph.dt_a(s).is_some_and(|dt| dt <= lim.t_s))
                    || (s.dv_b <= lim.dv_km_s && ph.dt_b(s) <= lim.t_s))
        })
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::env::EnvConfig;
    use crate::env::field::DebrisField;
    use crate::orbit::DAY_S;

    /// The vectorised choice (`evaluate`, `pick_feasible`, `feasible`) against the scalar loops it
    /// replaced, bit for bit, on random fields, chasers, times and resources: resources from
    /// ample down to scarce (where the fit test decides) and a few coplanar pairs (a debris on
    /// the station's plane). Run with `ADR_SIMD=plain` too, as CI does. Also on rows wider
    /// than the fits-only kernel's stack buffer (more phasing offsets: its fallback).
    #[test]
    fn vectorised_choice_equals_the_scalar_loops_bit_for_bit() {
        let wide = EnvConfig {
            coe_offsets_km: vec![5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 50.0, 75.0, 100.0],
            ..Default::default()
        };
        assert!(wide.physics().n_candidates() > FIT_STRIDE_MAX);
        // fewer candidates than the fitting kernel's constant-stride path (10: stride 12)
        let narrow = EnvConfig {
            coe_offsets_km: vec![10.0, 30.0, 50.0, 75.0],
            ..Default::default()
        };
        assert!(narrow.physics().n_candidates().next_multiple_of(LANES) < FIT_STRIDE_MAX);
        for cfg in [EnvConfig::default(), wide, narrow] {
            choice_equals_the_scalar_loops(&cfg);
        }
    }

    fn choice_equals_the_scalar_loops(cfg: &EnvConfig) {
        let p = Arc::new(cfg.physics());
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let (mut picks, mut infeasible) = (0usize, 0usize);
        for f in 0..25 {
            let mut field = DebrisField::sample(&mut rng, cfg);
            if f % 5 == 0 {
                // coplanar with the station: no node, mode A always valid
                field.debris[0].inc_rad = p.station.inc_rad;
                field.debris[0].raan_rad = p.station.raan_rad;
            }
            let tables = FieldTables::new(p.clone(), &field.debris);
            let n = tables.n_objects();
            for _ in 0..8 {
                let a = rng.random_range(0..n);
                let t = rng.random_range(0.0..6.0 * DAY_S);
                let dv = [3.0, 0.5, 0.2, 0.08][rng.random_range(0..4)];
                let trem = [7.0 * DAY_S, 2.0 * DAY_S, 12.0 * 3600.0][rng.random_range(0..3)];
                let row = tables.row(a);
                for b in 0..n {
                    let extra = if b == n - 1 { p.refuel_dwell_s } else { 0.0 };
                    let v = row.evaluate(&tables, b, t, dv, trem, extra);
                    let s = row.evaluate_scalar(&tables, b, t, dv, trem, extra);
                    let at = format!("field {f}, {a} -> {b}, t {t}, dv {dv}, t_rem {trem}");
                    assert_eq!(v.option, s.option, "{at}");
                    assert_eq!(v.feasible, s.feasible, "{at}");
                    assert_eq!(v.dv_km_s.to_bits(), s.dv_km_s.to_bits(), "{at}");
                    assert_eq!(v.dt_s.to_bits(), s.dt_s.to_bits(), "{at}");
                    let pv = row.pick_feasible(&tables, b, t, dv, trem, extra);
                    let ps = row.pick_feasible_scalar(&tables, b, t, dv, trem, extra);
                    assert_eq!(pv, ps, "{at}");
                    assert_eq!(pv.is_some(), v.feasible, "{at}");
                    let fv = row.feasible(&tables, b, t, dv, trem, extra);
                    assert_eq!(
                        fv,
                        row.feasible_scalar(&tables, b, t, dv, trem, extra),
                        "{at}"
                    );
                    assert_eq!(fv, v.feasible, "{at}");
                    picks += 1;
                    infeasible += usize::from(!v.feasible);
                }
            }
        }
        // both sides of the fit test were exercised
        assert!(
            infeasible > picks / 10 && infeasible < picks * 9 / 10,
            "{infeasible} of {picks}"
        );
    }
}
