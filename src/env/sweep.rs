//! The whole transfer table from one object in one pass, for environments that read every
//! observation (training).
//!
//! [`Row::evaluate`](super::transfer::Row::evaluate) works from a cached row of per-candidate
//! statics: right for search, where thousands of clones share a row. A training environment
//! sits on each object once per episode, so caching buys nothing there and building the row
//! (816 candidates) cost as much as evaluating it. [`FieldTables::sweep`] fuses the two: per
//! target it computes the fixed-offset candidates in one branch-free loop over
//! structure-of-arrays tables (vectorised, with AVX2 where the CPU has it), then makes the
//! same index-ordered choice. It performs the same floating-point operations in the same order
//! as row build + evaluate, so the two give bit-identical tables (tested).

use super::config::Physics;
use super::transfer::{
    DV_TOL, FieldTables, J_TIE_KM_S, LEG1_TOL_KM, ObjectStatic, OffsetStatic, Phase, T_TOL,
    Transfer,
};
use crate::orbit::{NodeAngles, TWO_PI};

const PI: f64 = std::f64::consts::PI;
const INV_TWO_PI: f64 = 1.0 / TWO_PI;
/// f64 lanes of an AVX2 vector.
const LANES: usize = 4;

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

/// What every candidate of one (chaser, target) pair shares at one time.
#[derive(Clone, Copy)]
struct PairTerms {
    stat: PairStatics,
    kappa: f64,
    phase: Phase,
    /// The resources left (with their tolerances): an option fits when Δv ≤ `dv_lim` and
    /// Δt ≤ `t_lim`.
    dv_lim: f64,
    t_lim: f64,
}

/// Per-slot results: J (+∞ for an option that does not exist), Δv and Δt. Mode A's block of
/// `stride` slots, then mode B's; in a block, slots 0 and 1 hold the chaser-dependent
/// candidates and slots [`FIXED_AT`].. the fixed offsets; the slots between and after are
/// +∞ (never chosen). Slot order is option order, so the tie rule can run over slots.
///
/// The fixed offsets start on a vector boundary so that [`choose`] reads each vector that
/// `fill_lanes` wrote as one load: a load that straddles two stores cannot be forwarded from
/// them and stalls (that cost the choice about an eighth of its time).
#[derive(Default)]
struct Lanes {
    /// Candidates per mode (options are numbered `mode · c_n + candidate`).
    c_n: usize,
    /// Slots per mode.
    stride: usize,
    j: Vec<f64>,
    dv: Vec<f64>,
    dt: Vec<f64>,
    /// J where the option fits the resources left, else +∞.
    jf: Vec<f64>,
}

impl Lanes {
    /// Slots for `c_n` candidates (2 chaser-dependent, `c_n − 2` fixed offsets) per mode.
    fn resize(&mut self, c_n: usize) {
        if self.c_n == c_n && !self.j.is_empty() {
            return;
        }
        self.c_n = c_n;
        self.stride = FIXED_AT + OffsetSoa::stride(c_n - 2);
        for v in [&mut self.j, &mut self.dv, &mut self.dt, &mut self.jf] {
            v.clear();
            v.resize(2 * self.stride, f64::INFINITY);
        }
    }

    /// The option number of slot `s`.
    fn option(&self, s: usize) -> usize {
        // (no integer division: that showed in the profile, at ~40 cycles per target)
        let (first, c) = if s >= self.stride {
            (self.c_n, s - self.stride)
        } else {
            (0, s)
        };
        first + if c < FIXED_AT { c } else { c - FIXED_AT + 2 }
    }
}

/// The slot of a block's first fixed-offset candidate (one vector after the two
/// chaser-dependent ones).
const FIXED_AT: usize = LANES;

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

avx2_or_plain! {
    /// The candidates' J, Δv, Δt and validity, written to `out[base..]`; the formulas and their
    /// order are those of `build_row` and `Phase`.
    ///
    /// The ten columns are separate slice arguments on purpose: slice parameters tell the compiler
    /// they do not alias `out`, which the vectorised loop relies on. Passing them as one struct of
    /// slices, or as `&OffsetSoa` plus a range, made the sweep step 16 → 19.5–21 µs
    /// (`cargo bench --bench env -- "cold: sweep"`, interleaved).
    #[allow(clippy::too_many_arguments)]
    fn fill_lanes(
        p: &PairTerms,
        r_p: &[f64],
        valid: &[f64],
        below: &[f64],
        t2: &[f64],
        dvh2: &[f64],
        v_p: &[f64],
        inv_np: &[f64],
        inv_rho: &[f64],
        sqrt_2rp: &[f64],
        k_part: &[f64],
        out: &mut Lanes,
        base: usize,
    ) {
        let n = r_p.len();
        let (valid, below, t2, dvh2) = (&valid[..n], &below[..n], &t2[..n], &dvh2[..n]);
        let (v_p, inv_np, inv_rho) = (&v_p[..n], &inv_np[..n], &inv_rho[..n]);
        let (sqrt_2rp, k_part) = (&sqrt_2rp[..n], &k_part[..n]);
        let st = out.stride;
        let (ja, jb) = out.j.split_at_mut(st);
        let (dva, dvb) = out.dv.split_at_mut(st);
        let (dta, dtb) = out.dt.split_at_mut(st);
        let (jfa, jfb) = out.jf.split_at_mut(st);
        let (jfa, jfb) = (&mut jfa[base..base + n], &mut jfb[base..base + n]);
        let (ja, jb) = (&mut ja[base..base + n], &mut jb[base..base + n]);
        let (dva, dvb) = (&mut dva[base..base + n], &mut dvb[base..base + n]);
        let (dta, dtb) = (&mut dta[base..base + n], &mut dtb[base..base + n]);
        let ph = p.phase;
        for i in 0..n {
            let CandTerms {
                leg1,
                fixed_t,
                dv_a,
                dv_b,
                k,
            } = p
                .stat
                .candidate(r_p[i], sqrt_2rp[i], v_p[i], t2[i], dvh2[i], k_part[i]);
            let bl = below[i] > 0.5;
            let xa = k - ph.phi_a;
            let tau_a = wrap(if bl { -xa } else { xa }) * inv_rho[i];
            let xb = k - ph.phi_b;
            let tau_b = wrap(if bl { -xb } else { xb }) * inv_rho[i];
            let m = if leg1 { ph.m1 } else { ph.m0 };
            let ok = valid[i] > 0.5;
            let d_a = tau_a + fixed_t;
            let d_b = ph.w + tau_b + fixed_t;
            let ok_a = ok & (ph.coplanar | (m * inv_np[i] <= tau_a));
            let j_a = if ok_a {
                dv_a + p.kappa * d_a
            } else {
                f64::INFINITY
            };
            let j_b = if ok {
                dv_b + p.kappa * d_b
            } else {
                f64::INFINITY
            };
            let fits = |dv: f64, dt: f64| (dv <= p.dv_lim) & (dt <= p.t_lim);
            (ja[i], dva[i], dta[i]) = (j_a, dv_a, d_a);
            (jb[i], dvb[i], dtb[i]) = (j_b, dv_b, d_b);
            jfa[i] = if fits(dv_a, d_a) { j_a } else { f64::INFINITY };
            jfb[i] = if fits(dv_b, d_b) { j_b } else { f64::INFINITY };
        }
    }
}

avx2_or_plain! {
    /// The choice of [`Row::evaluate`](super::transfer::Row::evaluate) over the options in `l`:
    /// (whether a feasible option exists, slot of the chosen option or `usize::MAX` if none).
    ///
    /// The rule is sequential: in index order an option replaces the best when its J is lower by
    /// more than the tie tolerance. Its result always lies within the tolerance of the minimum J
    /// (after the minimiser is seen the best is at most min + tol, and it only decreases), so when
    /// the minimiser is the only option within min + tol it is the answer. That is found with
    /// branch-free passes (minimum, then count), vectorised; only true near-ties (direct in modes
    /// A and B, say) take the sequential scan.
    #[inline]
    fn choose(l: &Lanes) -> (bool, usize) {
        let feas = pick(&l.jf);
        if feas != usize::MAX {
            return (true, feas);
        }
        (false, pick(&l.j))
    }
}

/// The least of `v` ignoring NaN (+∞ if none), in four independent lanes so that it
/// vectorises; the minimum does not depend on the order.
#[inline(always)]
fn min_of(v: &[f64]) -> f64 {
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
fn count_le(v: &[f64], bar: f64) -> u64 {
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

/// Index of the option the sequential tie rule chooses among `v` (`usize::MAX` if all are +∞).
#[inline(always)]
fn pick(v: &[f64]) -> usize {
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

/// Scratch buffers of [`FieldTables::sweep`], reusable across calls.
#[derive(Default)]
pub struct SweepScratch {
    lanes: Lanes,
    near: OffsetSoa,
    angles: Vec<NodeAngles>,
}

impl FieldTables {
    /// The transfer to every target from object `a` at time `t_s` with `dv_rem` km/s and
    /// `t_rem` s left, written to `out` (cleared first): for each target `b`, `Transfer::SKIPPED`
    /// when `skip(b)`, else exactly `self.row(a).evaluate(self, b, t_s, dv_rem, t_rem, extra)`
    /// with the refuel dwell as `extra` for the station — without building or caching the row.
    #[allow(clippy::too_many_arguments)] // the state, as Row::evaluate takes it, plus buffers
    pub fn sweep(
        &self,
        a: usize,
        t_s: f64,
        dv_rem: f64,
        t_rem: f64,
        skip: impl Fn(usize) -> bool,
        scratch: &mut SweepScratch,
        out: &mut Vec<Transfer>,
    ) {
        let p = &*self.phys;
        let mu = p.mu;
        let ca = &self.objects[a];
        let ra = ca.orbit.r_km;
        let c_n = p.n_candidates();
        let stride = OffsetSoa::stride(p.offsets_km.len());
        let n_obj = self.objects.len();
        let u_a = ca.orbit.u0_rad + ca.n * t_s;
        let dv_lim = dv_rem + DV_TOL;
        let lanes = &mut scratch.lanes;
        lanes.resize(c_n);
        let near = &mut scratch.near;
        let chaser = PairStatics::chaser(mu, ca);
        // the node angles to every target in one vectorised pass
        NodeAngles::batch(&ca.frame, &self.frames, &mut scratch.angles);
        out.clear();
        for (b, tb) in self.objects.iter().enumerate() {
            if skip(b) {
                out.push(Transfer::SKIPPED);
                continue;
            }
            let extra = if b + 1 == n_obj {
                p.refuel_dwell_s
            } else {
                0.0
            };
            let t_lim = t_rem + T_TOL - extra;
            let geom = scratch.angles[b];
            let terms = PairTerms {
                stat: chaser.to(tb, &geom),
                kappa: p.kappa,
                phase: Phase::new(&geom, tb.n - ca.n, ca.n, u_a, t_s),
                dv_lim,
                t_lim,
            };
            // the two chaser-dependent radii, then the fixed offsets
            self.chaser_radii(ra, b, near);
            let n2 = &*near;
            fill_lanes(
                &terms,
                &n2.r_p,
                &n2.valid,
                &n2.below,
                &n2.t2,
                &n2.dvh2,
                &n2.v_p,
                &n2.inv_np,
                &n2.inv_rho,
                &n2.sqrt_2rp,
                &n2.k_part,
                lanes,
                0,
            );
            let s = &self.soa;
            let r = b * stride..(b + 1) * stride;
            fill_lanes(
                &terms,
                &s.r_p[r.clone()],
                &s.valid[r.clone()],
                &s.below[r.clone()],
                &s.t2[r.clone()],
                &s.dvh2[r.clone()],
                &s.v_p[r.clone()],
                &s.inv_np[r.clone()],
                &s.inv_rho[r.clone()],
                &s.sqrt_2rp[r.clone()],
                &s.k_part[r],
                lanes,
                FIXED_AT,
            );
            let (feasible, i) = choose(lanes);
            out.push(if i == usize::MAX {
                Transfer {
                    dv_km_s: 0.0,
                    dt_s: 0.0,
                    feasible,
                    option: u16::MAX,
                }
            } else {
                Transfer {
                    dv_km_s: lanes.dv[i],
                    dt_s: lanes.dt[i],
                    feasible,
                    option: lanes.option(i) as u16,
                }
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use rand::{Rng, SeedableRng};

    use crate::env::{DebrisField, EnvConfig, FieldTables};
    use crate::orbit::{CircularOrbit, DAY_S};

    use super::SweepScratch;

    /// Sweep and cached row agree bit for bit on random fields, times and budgets, including
    /// skipped targets, the station's dwell, empty tanks and a debris in the station's plane.
    #[test]
    fn sweep_equals_row_evaluation_bit_for_bit() {
        let cfg = EnvConfig::default();
        let p = Arc::new(cfg.physics());
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(21);
        let mut scratch = SweepScratch::default();
        let mut out = Vec::new();
        let (mut feasible, mut infeasible, mut skipped, mut coplanar) = (0, 0, 0, 0);
        for f in 0..30 {
            let mut field = DebrisField::sample(&mut rng, &cfg);
            if f % 3 == 0 {
                // coplanar with the station, and with another debris
                let s = p.station;
                field.debris[0] = CircularOrbit { u0_rad: 1.0, ..s };
                field.debris[1] = CircularOrbit {
                    r_km: s.r_km + 20.0,
                    ..field.debris[0]
                };
            }
            let tables = FieldTables::new(p.clone(), &field.debris);
            let n_obj = tables.n_objects();
            for j in 0..6 {
                // from the coplanar debris and from the station, then anywhere
                let a = match j {
                    0 => 0,
                    1 => n_obj - 1,
                    _ => rng.random_range(0..n_obj),
                };
                let t = rng.random_range(0.0..6.0 * DAY_S);
                let dv = [0.0, 0.02, rng.random_range(0.05..3.0)][rng.random_range(0..3)];
                let t_rem = rng.random_range(0.0..7.0 * DAY_S);
                let skip = |b: usize| b < n_obj - 1 && (b * 7 + a).is_multiple_of(5);
                tables.sweep(a, t, dv, t_rem, skip, &mut scratch, &mut out);
                assert_eq!(out.len(), n_obj);
                let row = tables.row(a);
                for (b, got) in out.iter().enumerate() {
                    if skip(b) {
                        assert_eq!(*got, crate::env::Transfer::SKIPPED);
                        skipped += 1;
                        continue;
                    }
                    let extra = if b == n_obj - 1 {
                        p.refuel_dwell_s
                    } else {
                        0.0
                    };
                    let want = row.evaluate(&tables, b, t, dv, t_rem, extra);
                    coplanar += usize::from(a != b && row.pairs[b].geom.coplanar);
                    assert_eq!(*got, want, "field {f}, from {a} to {b}");
                    assert_eq!(
                        tables.option_detail(a, b, want.option.min(31)),
                        row.option_detail(&tables, b, want.option.min(31))
                    );
                    if want.feasible {
                        feasible += 1;
                    } else {
                        infeasible += 1;
                    }
                }
            }
        }
        assert!(feasible > 1000 && infeasible > 1000 && skipped > 100);
        assert!(coplanar >= 20, "{coplanar} coplanar pairs");
    }
}
