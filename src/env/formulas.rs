//! The formulas and constants shared by the cached-row path ([`row`](super::row)) and the
//! sweep ([`sweep`](super::sweep)): the tolerances of spec §6 and the one [`Limits`] type that
//! applies them, per-object and per-(target, offset) statics, the time-dependent phase terms,
//! and the structure-of-arrays tables with the vectorised candidate formulas. Nothing here
//! knows a row or a sweep. Imports run one way: `formulas ← transfer` (the scalar reference
//! port, which borrows only the tolerances) `← row ← sweep`.

use super::config::Physics;
use crate::orbit::{self, CircularOrbit, NodeAngles, PlaneFrame, TWO_PI};

const PI: f64 = std::f64::consts::PI;
const INV_TWO_PI: f64 = 1.0 / TWO_PI;
/// Δv feasibility tolerance, km/s (spec §6).
pub const DV_TOL: f64 = 1e-12;
/// Time feasibility tolerance, s (spec §6).
pub const T_TOL: f64 = 1e-9;
/// Leg 1 is absent when |r_p − r_c| is at most this, km.
pub const LEG1_TOL_KM: f64 = 1e-6;
/// Options whose J differ by less than this (km/s, i.e. 1e-9 m/s) tie, and the lowest index wins.
///
/// Some ties are exact in real arithmetic but not in floating point: "direct" in mode A and in
/// mode B have the same Δv and, whenever mode A is valid, the same Δt (the mode-B wait is the
/// mode-A time to the node), and "direct" equals a fixed offset when the radius gap is exactly
/// that offset. The reference breaks these by rounding noise; spec §7.3 states that the lowest
/// index (direct/A) wins, which this tolerance makes deterministic.
pub const J_TIE_KM_S: f64 = 1e-12;

/// The resources an option must fit, with spec §6's tolerances applied once: an option of Δv
/// `dv` and duration `dt` fits when `dv ≤ dv_rem + DV_TOL` and `dt ≤ t_rem + T_TOL − extra`
/// (`extra`: the refuel dwell of a return to the station). Used by [`Row::evaluate`],
/// [`Row::feasible`] and the sweep; the scalar port
/// ([`evaluate_pair`](super::transfer::evaluate_pair)) keeps the reference's own arithmetic
/// (`dt + extra ≤ t_rem + T_TOL`).
///
/// [`Row::evaluate`]: super::row::Row::evaluate
/// [`Row::feasible`]: super::row::Row::feasible
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Limits {
    /// Largest Δv that fits, km/s.
    pub dv_km_s: f64,
    /// Longest duration that fits, s.
    pub t_s: f64,
}

impl Limits {
    /// The limits for `dv_rem_km_s` and `t_rem_s` left, of an option followed by `extra_s` of
    /// dwell.
    #[inline]
    pub fn new(dv_rem_km_s: f64, t_rem_s: f64, extra_s: f64) -> Self {
        Limits {
            dv_km_s: dv_rem_km_s + DV_TOL,
            t_s: t_rem_s + T_TOL - extra_s,
        }
    }

    /// Whether an option of Δv `dv` and duration `dt` fits (branch-free).
    #[inline]
    pub fn fits(&self, dv: f64, dt: f64) -> bool {
        (dv <= self.dv_km_s) & (dt <= self.t_s)
    }
}

/// The two phasing radii that depend on the chaser (candidates 0 and 1), km: the co-elliptic
/// fraction of the gap from `ra` to `rt`, and direct (`ra` itself).
pub(crate) fn chaser_phasing_radii(p: &Physics, ra: f64, rt: f64) -> [f64; 2] {
    [ra + p.coe_fraction * (rt - ra), ra]
}

/// Static data of one object (debris or station).
#[derive(Clone, Debug)]
pub struct ObjectStatic {
    /// The orbit.
    pub orbit: CircularOrbit,
    /// Mean motion, rad/s.
    pub n: f64,
    /// Circular speed, km/s.
    pub v: f64,
    /// Plane frame.
    pub frame: PlaneFrame,
    /// Terminal-phase Δv when this object is the target, km/s.
    pub dv_term: f64,
    /// Terminal-phase duration when this object is the target, s.
    pub t_term: f64,
    /// Return-to-station Δv lower bound from this orbit, km/s.
    pub lb_return: f64,
    /// sin(inclination), for the observation.
    pub sin_inc: f64,
}

/// Static data of one (target, phasing radius): all of a candidate that does not depend on
/// the chaser's own orbit (for the fixed offsets, shared by every chaser).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct OffsetStatic {
    pub r_p: f64,
    pub valid: bool,
    pub below: bool,
    /// Leg-2 Hohmann time r_p → r_t, s.
    pub t2: f64,
    /// Leg-2 Hohmann Δv, km/s.
    pub dvh2: f64,
    /// Circular speed at r_p, km/s.
    pub v_p: f64,
    pub inv_np: f64,
    pub inv_rho: f64,
    /// sqrt(2 r_p), for leg 1's Hohmann Δv.
    pub sqrt_2rp: f64,
    /// The part of k that depends only on the target and the radius:
    /// stand-off/r_t − u0_t − n_t·t2 + π.
    pub k_part: f64,
}

/// Time-dependent terms of one (chaser object, target) pair at one time.
#[derive(Clone, Copy)]
pub(crate) struct Phase {
    pub coplanar: bool,
    /// Chaser angle to the next node from the current orbit, rad.
    pub m0: f64,
    /// The same after a Hohmann half-ellipse (π further), rad.
    pub m1: f64,
    /// Mode-B wait for the node, s.
    pub w: f64,
    /// (n_t − n_c)·t.
    pub phi_a: f64,
    /// (n_t − n_c)·(t + w).
    pub phi_b: f64,
}

impl Phase {
    /// The terms at time `t_s` of a pair with node angles `g` and `dn` = n_t − n_c, for a
    /// chaser of mean motion `n_c` at argument of latitude `u_a`.
    #[inline]
    pub(crate) fn new(g: &NodeAngles, dn: f64, n_c: f64, u_a: f64, t_s: f64) -> Self {
        let (m0, m1, w) = if g.coplanar {
            (0.0, 0.0, 0.0)
        } else {
            let m0 = orbit::wrap_fast(g.u_node_chaser_rad - u_a, PI, 1.0 / PI);
            (
                m0,
                orbit::wrap_fast(g.u_node_chaser_rad - (u_a + PI), PI, 1.0 / PI),
                m0 / n_c,
            )
        };
        Phase {
            coplanar: g.coplanar,
            m0,
            m1,
            w,
            phi_a: dn * t_s,
            phi_b: dn * (t_s + w),
        }
    }
}

/// f64 lanes of an AVX2 vector.
pub(crate) const LANES: usize = 4;

/// Structure-of-arrays copy of the per-(target, fixed offset) statics, target-major.
/// Flags are 0.0 / 1.0 so that the candidate loop stays branch-free.
#[derive(Clone, Debug, Default)]
pub(crate) struct OffsetSoa {
    pub r_p: Vec<f64>,
    pub valid: Vec<f64>,
    pub below: Vec<f64>,
    pub t2: Vec<f64>,
    pub dvh2: Vec<f64>,
    pub v_p: Vec<f64>,
    pub inv_np: Vec<f64>,
    pub inv_rho: Vec<f64>,
    pub sqrt_2rp: Vec<f64>,
    pub k_part: Vec<f64>,
}

impl OffsetSoa {
    /// Entries per target of a table of `n_off` fixed offsets: `n_off` rounded up to whole
    /// AVX2 vectors (the rest are invalid: all zero).
    pub(crate) fn stride(n_off: usize) -> usize {
        n_off.next_multiple_of(LANES)
    }

    /// `n` entries, all zero (invalid), to be filled with [`fill_radii`].
    pub(crate) fn zeroed(n: usize) -> Self {
        let v = || vec![0.0; n];
        OffsetSoa {
            r_p: v(),
            valid: v(),
            below: v(),
            t2: v(),
            dvh2: v(),
            v_p: v(),
            inv_np: v(),
            inv_rho: v(),
            sqrt_2rp: v(),
            k_part: v(),
        }
    }

    /// Entry `i` back as a struct.
    pub(crate) fn get(&self, i: usize) -> OffsetStatic {
        OffsetStatic {
            r_p: self.r_p[i],
            valid: self.valid[i] > 0.5,
            below: self.below[i] > 0.5,
            t2: self.t2[i],
            dvh2: self.dvh2[i],
            v_p: self.v_p[i],
            inv_np: self.inv_np[i],
            inv_rho: self.inv_rho[i],
            sqrt_2rp: self.sqrt_2rp[i],
            k_part: self.k_part[i],
        }
    }

    /// Make every column `n` long.
    pub(crate) fn resize(&mut self, n: usize) {
        for v in [
            &mut self.r_p,
            &mut self.valid,
            &mut self.below,
            &mut self.t2,
            &mut self.dvh2,
            &mut self.v_p,
            &mut self.inv_np,
            &mut self.inv_rho,
            &mut self.sqrt_2rp,
            &mut self.k_part,
        ] {
            v.resize(n, 0.0);
        }
    }
}

/// Per-target inputs of [`fill_radii`].
pub(crate) struct TargetTerms {
    pub mu: f64,
    pub r_t: f64,
    pub v_t: f64,
    pub n_t: f64,
    pub u0_t: f64,
    pub stand_off_km: f64,
    pub min_drift_offset_km: f64,
    pub band_lo_km: f64,
    pub band_hi_km: f64,
}

impl TargetTerms {
    /// The target-side statics of phasing radius `rp` (the one formula for them). Valid when it
    /// drifts (|r_p − r_t| ≥ the minimum offset) and, if `band`, lies in the altitude band.
    #[inline(always)]
    pub(crate) fn radius(&self, rp: f64, band: bool) -> OffsetStatic {
        let rt = self.r_t;
        let in_band = (rp >= self.band_lo_km - 1e-9) & (rp <= self.band_hi_km + 1e-9);
        let vp = (self.mu / rp).sqrt();
        let np = vp / rp;
        let a = 0.5 * (rp + rt);
        let tof = PI * (a * a * a / self.mu).sqrt();
        let sum = rp + rt;
        OffsetStatic {
            r_p: rp,
            valid: ((rp - rt).abs() >= self.min_drift_offset_km) & (in_band | !band),
            below: rp < rt,
            t2: tof,
            dvh2: (vp * ((2.0 * rt / sum).sqrt() - 1.0)).abs()
                + (self.v_t * (1.0 - (2.0 * rp / sum).sqrt())).abs(),
            v_p: vp,
            inv_np: 1.0 / np,
            inv_rho: 1.0 / (np - self.n_t).abs(),
            sqrt_2rp: (2.0 * rp).sqrt(),
            k_part: self.stand_off_km / rt - self.u0_t - self.n_t * tof + PI,
        }
    }

    pub(crate) fn new(p: &Physics, t: &ObjectStatic) -> Self {
        TargetTerms {
            mu: p.mu,
            r_t: t.orbit.r_km,
            v_t: t.v,
            n_t: t.n,
            u0_t: t.orbit.u0_rad,
            stand_off_km: p.stand_off_km,
            min_drift_offset_km: p.min_drift_offset_km,
            band_lo_km: p.band_lo_km,
            band_hi_km: p.band_hi_km,
        }
    }
}

avx2_or_plain! {
    /// The target-side statics of phasing radii r_p = `r0` + `offsets[i]` to one target, written to
    /// `out[base..base + offsets.len()]` in one vectorisable loop. A radius is valid when it drifts
    /// (|r_p − r_t| ≥ the minimum offset) and, if `band`, lies in the altitude band (the fixed
    /// offsets; the co-elliptic and direct radii have no band test).
    pub(crate) fn fill_radii(
        t: &TargetTerms,
        r0: f64,
        offsets: &[f64],
        band: bool,
        out: &mut OffsetSoa,
        base: usize,
    ) {
        let n = offsets.len();
        let r = base..base + n;
        let (r_p, valid, below) = (
            &mut out.r_p[r.clone()],
            &mut out.valid[r.clone()],
            &mut out.below[r.clone()],
        );
        let (t2, dvh2, v_p) = (
            &mut out.t2[r.clone()],
            &mut out.dvh2[r.clone()],
            &mut out.v_p[r.clone()],
        );
        let (inv_np, inv_rho) = (&mut out.inv_np[r.clone()], &mut out.inv_rho[r.clone()]);
        let (sqrt_2rp, k_part) = (&mut out.sqrt_2rp[r.clone()], &mut out.k_part[r]);
        for i in 0..n {
            let e = t.radius(r0 + offsets[i], band);
            r_p[i] = e.r_p;
            valid[i] = if e.valid { 1.0 } else { 0.0 };
            below[i] = if e.below { 1.0 } else { 0.0 };
            t2[i] = e.t2;
            dvh2[i] = e.dvh2;
            v_p[i] = e.v_p;
            inv_np[i] = e.inv_np;
            inv_rho[i] = e.inv_rho;
            sqrt_2rp[i] = e.sqrt_2rp;
            k_part[i] = e.k_part;
        }
    }
}

/// What every candidate of one (chaser object, target) pair shares, fixed in time; with
/// [`candidate`](Self::candidate), the one formula for a candidate's statics that both the row
/// build and the sweep use.
#[derive(Clone, Copy)]
pub(crate) struct PairStatics {
    ra: f64,
    va: f64,
    sqrt_2ra: f64,
    /// π/sqrt(8μ): leg 1's Hohmann time π·sqrt(((ra + rp)/2)³/μ) is tof_coef·s·sqrt(s), s = ra + rp.
    tof_coef: f64,
    /// The chaser's argument of latitude at t = 0.
    u0_c: f64,
    /// 2 sin(θ/2).
    plane: f64,
    /// The chaser's part of k: its phase at t = 0 plus σ.
    k_chaser: f64,
    nt: f64,
    dv_term: f64,
    t_term: f64,
}

/// A candidate's statics from [`PairStatics::candidate`].
pub(crate) struct CandTerms {
    pub leg1: bool,
    pub fixed_t: f64,
    pub dv_a: f64,
    pub dv_b: f64,
    pub k: f64,
}

impl PairStatics {
    /// The chaser's part, the same for every target (computed once per chaser); complete it
    /// with [`to`](Self::to).
    pub(crate) fn chaser(mu: f64, ca: &ObjectStatic) -> Self {
        PairStatics {
            ra: ca.orbit.r_km,
            va: ca.v,
            sqrt_2ra: (2.0 * ca.orbit.r_km).sqrt(),
            tof_coef: PI / (8.0 * mu).sqrt(),
            u0_c: ca.orbit.u0_rad,
            plane: 0.0,
            k_chaser: 0.0,
            nt: 0.0,
            dv_term: 0.0,
            t_term: 0.0,
        }
    }

    /// The statics of the pair (this chaser, `tb`) with node angles `geom`.
    #[inline(always)]
    pub(crate) fn to(&self, tb: &ObjectStatic, geom: &NodeAngles) -> Self {
        PairStatics {
            plane: 2.0 * geom.sin_half,
            k_chaser: self.u0_c + geom.sigma_rad,
            nt: tb.n,
            dv_term: tb.dv_term,
            t_term: tb.t_term,
            ..*self
        }
    }

    /// Leg 1 present, fixed time t1 + t2 + t_term, total Δv of modes A and B, and the constant
    /// k of the phase equation, of the candidate with the given target-side statics.
    #[inline(always)]
    pub(crate) fn candidate(
        &self,
        rp: f64,
        sqrt_2rp: f64,
        v_p: f64,
        t2: f64,
        dvh2: f64,
        k_part: f64,
    ) -> CandTerms {
        let leg1 = (rp - self.ra).abs() > LEG1_TOL_KM;
        let sum = self.ra + rp;
        let q = sum.sqrt();
        let iq = 1.0 / q;
        let t1 = if leg1 { self.tof_coef * sum * q } else { 0.0 };
        let dvh1 = if leg1 {
            (self.va * (sqrt_2rp * iq - 1.0)).abs() + (v_p * (1.0 - self.sqrt_2ra * iq)).abs()
        } else {
            0.0
        };
        let a1 = if leg1 { PI } else { 0.0 };
        let dvh = dvh1 + dvh2 + self.dv_term;
        CandTerms {
            leg1,
            fixed_t: t1 + t2 + self.t_term,
            dv_a: self.plane * v_p + dvh,
            dv_b: self.plane * self.va + dvh,
            k: k_part + self.k_chaser - self.nt * t1 + a1,
        }
    }
}

/// One candidate's statics as the vectorised option loops read them (the row's columns, or the
/// sweep's candidate terms).
#[derive(Clone, Copy)]
pub(crate) struct OptionStatics {
    /// Constant part of the phase equation.
    pub k: f64,
    /// −1 where r_p < r_t (the coast gains on the target), else +1: the phase equation's
    /// sign, a factor so that the vectorised loops multiply instead of select.
    pub sign: f64,
    /// 1/ρ, s/rad.
    pub inv_rho: f64,
    /// 1/n_p, s/rad.
    pub inv_np: f64,
    /// Leg 1 present.
    pub leg1: bool,
    /// Radius valid.
    pub valid: bool,
    /// t1 + t2 + t_term, s.
    pub fixed_t: f64,
    /// Δv of modes A and B, km/s.
    pub dv_a: f64,
    pub dv_b: f64,
}

/// Both modes of one candidate: J (+∞ where the mode is invalid), J where the option fits the
/// limits (else +∞), and the duration.
#[derive(Clone, Copy)]
pub(crate) struct OptionCost {
    pub j_a: f64,
    pub jf_a: f64,
    pub d_a: f64,
    pub j_b: f64,
    pub jf_b: f64,
    pub d_b: f64,
}

impl Phase {
    /// Both modes of candidate `s` at this phase, branch-free, for the vectorised loops of the
    /// sweep and the row (one formula for both, so they agree to the bit): the scalar
    /// `dt_a` / `dt_b` with the sweep's [`wrap`].
    #[inline(always)]
    pub(crate) fn option_cost(&self, s: &OptionStatics, kappa: f64, lim: &Limits) -> OptionCost {
        let OptionTimes {
            tau_a,
            m_np,
            d_a,
            d_b,
        } = self.times(s);
        let ok_a = s.valid & (self.coplanar | (m_np <= tau_a));
        let j_a = if ok_a {
            s.dv_a + kappa * d_a
        } else {
            f64::INFINITY
        };
        let j_b = if s.valid {
            s.dv_b + kappa * d_b
        } else {
            f64::INFINITY
        };
        // J where the option fits the limits, else +∞
        let fitting = |dv: f64, d: f64, j: f64| if lim.fits(dv, d) { j } else { f64::INFINITY };
        OptionCost {
            j_a,
            jf_a: fitting(s.dv_a, d_a, j_a),
            d_a,
            j_b,
            jf_b: fitting(s.dv_b, d_b, j_b),
            d_b,
        }
    }
}

/// The time terms of one candidate at a [`Phase`] ([`Phase::times`]).
#[derive(Clone, Copy)]
pub(crate) struct OptionTimes {
    /// Mode A's coast to the phase, s (≥ 0).
    pub tau_a: f64,
    /// The chaser's time to the node (mode A must reach it within `tau_a`), s; 0 for a
    /// coplanar pair ([`Phase::new`]).
    pub m_np: f64,
    /// Duration of mode A, s.
    pub d_a: f64,
    /// Duration of mode B, s.
    pub d_b: f64,
}

impl Phase {
    /// Candidate `s`'s time terms at this phase, branch-free: the one formula behind
    /// [`option_cost`](Self::option_cost) and the row's fitting kernel, so that they agree to
    /// the bit.
    #[inline(always)]
    pub(crate) fn times(&self, s: &OptionStatics) -> OptionTimes {
        // × ±1 is the negation (or not) to the bit
        let tau_a = wrap((s.k - self.phi_a) * s.sign) * s.inv_rho;
        let tau_b = wrap((s.k - self.phi_b) * s.sign) * s.inv_rho;
        // both products, then the select: selecting the factor instead compiles to a table
        // lookup per lane (an extract of the mask) in the vectorised loops
        let m_np = if s.leg1 {
            self.m1 * s.inv_np
        } else {
            self.m0 * s.inv_np
        };
        OptionTimes {
            tau_a,
            m_np,
            d_a: tau_a + s.fixed_t,
            d_b: self.w + tau_b + s.fixed_t,
        }
    }
}

/// The vectorised paths' wrap into [0, 2π) and choice rule, shared by the sweep and the row.
#[inline(always)]
fn wrap(x: f64) -> f64 {
    // = orbit::wrap_fast(x, 2π, 1/2π): its truncate-and-correct is floor, which vectorises
    // here (AVX2 rounds in one instruction) but is a libm call in baseline x86-64 scalar code
    let q = (x * INV_TWO_PI).floor();
    let r = x - TWO_PI * q;
    if r < 0.0 {
        r + TWO_PI
    } else if r >= TWO_PI {
        r - TWO_PI
    } else {
        r
    }
}

/// The least of `v` ignoring NaN (+∞ if none), in four independent lanes so that it
/// vectorises; the minimum does not depend on the order.
#[inline(always)]
pub(crate) fn min_of(v: &[f64]) -> f64 {
    let mut m = [f64::INFINITY; 4];
    let mut chunks = v.chunks_exact(4);
    for c in &mut chunks {
        for k in 0..4 {
            m[k] = if c[k] < m[k] { c[k] } else { m[k] };
        }
    }
    for (k, &x) in chunks.remainder().iter().enumerate() {
        m[k] = if x < m[k] { x } else { m[k] };
    }
    let a = if m[1] < m[0] { m[1] } else { m[0] };
    let b = if m[3] < m[2] { m[3] } else { m[2] };
    if b < a { b } else { a }
}

/// How many of `v` are at most `bar`, in four lanes (vectorises).
#[inline(always)]
pub(crate) fn count_le(v: &[f64], bar: f64) -> u64 {
    let mut c4 = [0u64; 4];
    let mut chunks = v.chunks_exact(4);
    for c in &mut chunks {
        for k in 0..4 {
            c4[k] += u64::from(c[k] <= bar);
        }
    }
    let rest: u64 = chunks
        .remainder()
        .iter()
        .map(|&x| u64::from(x <= bar))
        .sum();
    c4.iter().sum::<u64>() + rest
}

/// [`pick`] over a whole fixed-size buffer (+∞ entries at its end change nothing): the usual
/// case, one entry within the tie tolerance of the least, is read off a bit mask of the
/// entries there (one compare per entry, in vectors, and no early-exit scan); any other goes
/// to [`pick`] itself.
#[inline(always)]
pub(crate) fn pick_fixed<const W: usize>(v: &[f64; W]) -> usize {
    const { assert!(W <= 64) };
    let m = min_of(v);
    if m == f64::INFINITY {
        return usize::MAX;
    }
    let bar = m + J_TIE_KM_S;
    let mut mask = 0u64;
    for (i, &x) in v.iter().enumerate() {
        mask |= u64::from(x <= bar) << i;
    }
    if mask.count_ones() == 1 {
        mask.trailing_zeros() as usize
    } else {
        pick(v)
    }
}

/// Index of the option the sequential tie rule chooses among `v` (`usize::MAX` if all are +∞).
#[inline(always)]
pub(crate) fn pick(v: &[f64]) -> usize {
    let m = min_of(v);
    if m == f64::INFINITY {
        return usize::MAX;
    }
    let bar = m + J_TIE_KM_S;
    if count_le(v, bar) == 1 {
        return v.iter().position(|&x| x <= bar).unwrap_or(usize::MAX);
    }
    let (mut best, mut at) = (f64::INFINITY, usize::MAX);
    for (i, &x) in v.iter().enumerate() {
        if x < best - J_TIE_KM_S {
            (best, at) = (x, i);
        }
    }
    at
}
