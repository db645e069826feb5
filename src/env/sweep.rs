//! The whole transfer table from one object in one pass, for environments that read every
//! observation (training).
//!
//! [`Row::evaluate`](super::row::Row::evaluate) works from a cached row of per-candidate
//! statics: right for search, where thousands of clones share a row. A training environment
//! sits on each object once per episode, so caching buys nothing there and building the row
//! (816 candidates) cost as much as evaluating it. [`FieldTables::sweep`] fuses the two: per
//! target it computes the fixed-offset candidates in one branch-free loop over
//! structure-of-arrays tables (vectorised, with AVX2 where the CPU has it), then makes the
//! same index-ordered choice. It performs the same floating-point operations in the same order
//! as row build + evaluate, so the two give bit-identical tables (tested).
//!
//! Dependencies run one way: this file builds on `formulas.rs` and `row.rs` (for
//! [`FieldTables`] and [`Transfer`]); neither imports it.

use super::formulas::{
    CandTerms, LANES, Limits, OffsetSoa, OptionStatics, PairStatics, Phase, pick,
};
use super::row::{FieldTables, Transfer};
use crate::orbit::NodeAngles;

/// What every candidate of one (chaser, target) pair shares at one time.
#[derive(Clone, Copy)]
struct PairTerms {
    stat: PairStatics,
    kappa: f64,
    phase: Phase,
    /// The resources left, tolerances applied.
    lim: Limits,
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
            let c = ph.option_cost(
                &OptionStatics {
                    k,
                    sign: if below[i] > 0.5 { -1.0 } else { 1.0 },
                    inv_rho: inv_rho[i],
                    inv_np: inv_np[i],
                    leg1,
                    valid: valid[i] > 0.5,
                    fixed_t,
                    dv_a,
                    dv_b,
                },
                p.kappa,
                &p.lim,
            );
            (ja[i], dva[i], dta[i], jfa[i]) = (c.j_a, dv_a, c.d_a, c.jf_a);
            (jb[i], dvb[i], dtb[i], jfb[i]) = (c.j_b, dv_b, c.d_b, c.jf_b);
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
            let geom = scratch.angles[b];
            let terms = PairTerms {
                stat: chaser.to(tb, &geom),
                kappa: p.kappa,
                phase: Phase::new(&geom, tb.n - ca.n, ca.n, u_a, t_s),
                lim: Limits::new(dv_rem, t_rem, extra),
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
