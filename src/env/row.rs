//! The cached-row path of the transfer model, for search: [`FieldTables`] holds what depends
//! only on the field, and a [`Row`] everything that depends only on the two orbits of a
//! (chaser object, target) pair (plane geometry, leg times and costs, the constant part of the
//! phase equation), computed when the chaser first sits on that object and shared by all
//! clones through an `Arc`. A step then costs only the phase terms: [`Row::evaluate`] (one
//! multiply-subtract and one wrap per option). Agrees with the scalar port to rounding and
//! with the sweep bit for bit (tested).

use std::sync::{Arc, OnceLock};

use super::config::Physics;
use super::formulas::{
    J_TIE_KM_S, Limits, ObjectStatic, OffsetSoa, OffsetStatic, PairStatics, Phase, TargetTerms,
    chaser_phasing_radii, fill_radii,
};
use super::transfer::{PlaneMode, return_dv_lower_bound};
use crate::orbit::{self, CircularOrbit, FrameSoa, NodeAngles, TWO_PI};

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

/// The running choice of [`Row::evaluate`]: (J, Δv, Δt, option) of the best feasible option
/// and of the best option at all.
struct Pick {
    best: (f64, f64, f64, u16),
    best_any: (f64, f64, f64, u16),
    kappa: f64,
    lim: Limits,
}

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
    /// `pairs.len() × C` candidates, target-major.
    pub cands: Vec<CandStatic>,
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
        let mut cands = Vec::with_capacity(self.objects.len() * c_n);
        let chaser = PairStatics::chaser(p.mu, ca);
        for (b, tb) in self.objects.iter().enumerate() {
            let geom = NodeAngles::between(&ca.frame, &tb.frame);
            let ps = chaser.to(tb, &geom);
            let mut push = |o: &OffsetStatic| {
                if !o.valid {
                    cands.push(CandStatic::default());
                    return;
                }
                let c = ps.candidate(o.r_p, o.sqrt_2rp, o.v_p, o.t2, o.dvh2, o.k_part);
                cands.push(CandStatic {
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
                });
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
        }
        Row {
            from: a,
            pairs,
            cands,
        }
    }
}

impl Row {
    /// Evaluate the transfer to target `b` from this row's object at time `t_s` with the given
    /// resources; `extra_s` is added to the duration in the time test (refuel dwell).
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
        let c_n = tables.n_candidates();
        let ph = self.phase(tables, b, t_s);
        let kappa = tables.phys.kappa;
        let cands = &self.cands[b * c_n..(b + 1) * c_n];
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

    /// The option [`evaluate`](Self::evaluate) picks when one fits, else `None`: the same
    /// choice (the fitting options in index order, the same tie rule), without the phase terms
    /// of options whose Δv or fixed time alone does not fit (plan replays, which need only the
    /// option taken).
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
        let c_n = tables.n_candidates();
        let lim = Limits::new(dv_rem, t_rem, extra_s);
        let ph = self.phase(tables, b, t_s);
        let kappa = tables.phys.kappa;
        let cands = &self.cands[b * c_n..(b + 1) * c_n];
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
    /// [`evaluate`](Self::evaluate)'s `feasible`, stopping at the first option that fits.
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
        let c_n = tables.n_candidates();
        let lim = Limits::new(dv_rem, t_rem, extra_s);
        let ph = self.phase(tables, b, t_s);
        self.cands[b * c_n..(b + 1) * c_n].iter().any(|s| {
            s.valid
                && s.fixed_t <= lim.t_s
                && ((s.dv_a <= lim.dv_km_s && ph.dt_a(s).is_some_and(|dt| dt <= lim.t_s))
                    || (s.dv_b <= lim.dv_km_s && ph.dt_b(s) <= lim.t_s))
        })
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
        (self.cands[b * c_n + o % c_n].r_p, mode)
    }
}
