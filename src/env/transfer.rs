//! The co-elliptic rendezvous model of spec §4: for a chaser and a target, 16
//! phasing radii × 2 plane-change modes, chosen by J = Δv + κ·Δt over the
//! feasible options with the lowest index winning ties.
//!
//! This file is the **scalar reference port**; three implementations of the same model:
//! - [`evaluate_pair`] (here): a literal scalar port of the reference's
//!   `evaluate_pair_scalar`, returning every option. Used by tests and tools.
//! - [`FieldTables`](super::row::FieldTables) + [`Row::evaluate`](super::row::Row::evaluate)
//!   (`row.rs`): the fast path of search. Everything
//!   that depends only on the two orbits (plane geometry, leg times and costs,
//!   the constant part of the phase equation) is computed once per (chaser
//!   object, target) pair, on first use, and shared by all clones through an
//!   `Arc`; a step then costs only the phase terms (one multiply-subtract and
//!   one wrap per option).
//! - [`FieldTables::sweep`](super::row::FieldTables::sweep) (`sweep.rs`): the whole table from one object in one
//!   fused pass without a row, for training envs, which sit on each object once
//!   per episode. Bit-identical to the row path (tested).
//!
//! The fast paths agree with the scalar port to rounding (tested). The tolerances and the
//! formulas the two fast paths share live in `formulas.rs`.

use super::config::Physics;
use super::formulas::{DV_TOL, J_TIE_KM_S, LEG1_TOL_KM, T_TOL};
use crate::orbit::{self, CircularOrbit, NodeGeometry, TWO_PI};

const PI: f64 = std::f64::consts::PI;

/// Where the plane change happens (spec §4.4).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum PlaneMode {
    /// During the phasing coast, at a node crossing.
    A,
    /// On the initial orbit, after waiting for the node.
    B,
}

impl PlaneMode {
    /// "A" or "B".
    pub fn as_str(self) -> &'static str {
        match self {
            PlaneMode::A => "A",
            PlaneMode::B => "B",
        }
    }
}

/// One fully described option of a transfer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TransferOption {
    /// Normative index mode·C + c.
    pub index: usize,
    /// Phasing radius r_p, km.
    pub r_coe_km: f64,
    /// Plane-change mode.
    pub mode: PlaneMode,
    /// Total Δv, km/s.
    pub dv_km_s: f64,
    /// Total duration, s.
    pub dt_s: f64,
    /// Wait on the initial orbit before leg 1 (mode B), s.
    pub wait_s: f64,
    /// Leg 1 time of flight, s (0 if absent).
    pub t1_s: f64,
    /// Phasing coast, s.
    pub tau_s: f64,
    /// Leg 2 time of flight, s.
    pub t2_s: f64,
    /// Terminal safety-ellipse phase, s.
    pub t_term_s: f64,
    /// Plane-change Δv, km/s.
    pub dv_pc_km_s: f64,
    /// Hohmann Δv of both legs, km/s.
    pub dv_h_km_s: f64,
    /// Terminal-phase Δv, km/s.
    pub dv_term_km_s: f64,
    /// Dihedral angle, rad.
    pub theta_rad: f64,
}

impl TransferOption {
    /// J = Δv + κ·Δt, km/s.
    pub fn cost(&self, kappa: f64) -> f64 {
        self.dv_km_s + kappa * self.dt_s
    }
}

/// Result of [`evaluate_pair`].
#[derive(Clone, Debug)]
pub struct PairEvaluation {
    /// Whether any option fits the remaining Δv and time.
    pub feasible: bool,
    /// The chosen option: min-J feasible, else min-J valid.
    pub chosen: TransferOption,
    /// Every valid option in normative order.
    pub options: Vec<TransferOption>,
}

/// Literal port of the reference's scalar pair evaluation (spec §4).
///
/// `chaser` gives the plane and radius of the chaser orbit, `u_c_rad` its argument of latitude at
/// `t_now_s`; the target's phase is `target.u0_rad + n_t·t`. `extra_s` is added to the duration
/// for the time feasibility test only (the refuel dwell).
#[allow(clippy::too_many_arguments)]
pub fn evaluate_pair(
    p: &Physics,
    chaser: &CircularOrbit,
    u_c_rad: f64,
    t_now_s: f64,
    target: &CircularOrbit,
    dv_avail_km_s: f64,
    t_avail_s: f64,
    extra_s: f64,
) -> PairEvaluation {
    let mu = p.mu;
    let (rc, rt) = (chaser.r_km, target.r_km);
    let nc = orbit::mean_motion(mu, rc);
    let nt = orbit::mean_motion(mu, rt);
    let g = NodeGeometry::between(&chaser.frame(), &target.frame());
    let cands = candidate_radii(p, rc, rt);
    let c_n = cands.len();
    let dv_term = 2.0 * nt * p.se_semi_major_km;
    let t_term = p.n_term_orbits * TWO_PI / nt;
    let mut options = Vec::new();
    let mut best: Option<(f64, TransferOption)> = None;
    let mut best_any: Option<(f64, TransferOption)> = None;
    for mode in [PlaneMode::A, PlaneMode::B] {
        for (c, &(rco, valid)) in cands.iter().enumerate() {
            if !valid {
                continue;
            }
            let leg1 = (rco - rc).abs() > LEG1_TOL_KM;
            let (t1, dvh1) = if leg1 {
                (
                    orbit::hohmann_tof(mu, rc, rco),
                    orbit::hohmann_dv(mu, rc, rco),
                )
            } else {
                (0.0, 0.0)
            };
            let t2 = orbit::hohmann_tof(mu, rco, rt);
            let dvh = dvh1 + orbit::hohmann_dv(mu, rco, rt);
            let ncoe = orbit::mean_motion(mu, rco);
            let rho = (ncoe - nt).abs();
            let a1 = if leg1 { PI } else { 0.0 };
            let wait = match mode {
                PlaneMode::A => 0.0,
                PlaneMode::B if g.coplanar => 0.0,
                PlaneMode::B => orbit::wrap(g.u_node_chaser_rad - u_c_rad, PI) / nc,
            };
            let d0 = (target.u0_rad + nt * (t_now_s + wait)) - (u_c_rad + nc * wait + g.sigma_rad);
            let d1 = d0 + nt * t1 - a1;
            let x = p.stand_off_km / rt - d1 - nt * t2 + PI;
            let tau = if rco < rt {
                orbit::wrap(-x, TWO_PI)
            } else {
                orbit::wrap(x, TWO_PI)
            } / rho;
            let dvpc = match mode {
                PlaneMode::A => {
                    if !g.coplanar {
                        let ttn = orbit::wrap(g.u_node_chaser_rad - (u_c_rad + a1), PI) / ncoe;
                        if ttn > tau {
                            continue;
                        }
                    }
                    2.0 * orbit::v_circ(mu, rco) * g.sin_half
                }
                PlaneMode::B => 2.0 * orbit::v_circ(mu, rc) * g.sin_half,
            };
            let opt = TransferOption {
                index: (mode as usize) * c_n + c,
                r_coe_km: rco,
                mode,
                dv_km_s: dvpc + dvh + dv_term,
                dt_s: wait + t1 + tau + t2 + t_term,
                wait_s: wait,
                t1_s: t1,
                tau_s: tau,
                t2_s: t2,
                t_term_s: t_term,
                dv_pc_km_s: dvpc,
                dv_h_km_s: dvh,
                dv_term_km_s: dv_term,
                theta_rad: g.theta_rad,
            };
            let j = opt.cost(p.kappa);
            if best_any.as_ref().is_none_or(|(bj, _)| j < *bj - J_TIE_KM_S) {
                best_any = Some((j, opt));
            }
            if opt.dv_km_s <= dv_avail_km_s + DV_TOL
                && opt.dt_s + extra_s <= t_avail_s + T_TOL
                && best.as_ref().is_none_or(|(bj, _)| j < *bj - J_TIE_KM_S)
            {
                best = Some((j, opt));
            }
            options.push(opt);
        }
    }
    match best {
        Some((_, chosen)) => PairEvaluation {
            feasible: true,
            chosen,
            options,
        },
        None => PairEvaluation {
            feasible: false,
            chosen: best_any
                .expect("mode B of the fixed offsets is always valid")
                .1,
            options,
        },
    }
}

/// The phasing radii of spec §4.5 in normative order, each with its validity.
pub fn candidate_radii(p: &Physics, rc: f64, rt: f64) -> Vec<(f64, bool)> {
    let mut v = Vec::with_capacity(p.n_candidates());
    v.push(rc + p.coe_fraction * (rt - rc));
    v.push(rc);
    v.extend(p.offsets_km.iter().map(|o| rt + o));
    v.iter()
        .enumerate()
        .map(|(c, &r)| {
            let mut ok = (r - rt).abs() >= p.min_drift_offset_km;
            if c >= 2 {
                ok &= r >= p.band_lo_km - 1e-9 && r <= p.band_hi_km + 1e-9;
            }
            (r, ok)
        })
        .collect()
}

/// Lower bound of the Δv to return from orbit `o` to the station: plane change + Hohmann +
/// the station's terminal Δv, no phasing (spec §5.2).
pub fn return_dv_lower_bound(p: &Physics, o: &CircularOrbit) -> f64 {
    let s = &p.station;
    let th = orbit::dihedral_angle(o.inc_rad, o.raan_rad, s.inc_rad, s.raan_rad);
    orbit::plane_change_dv(orbit::v_circ(p.mu, o.r_km), th)
        + orbit::hohmann_dv(p.mu, o.r_km, s.r_km)
        + 2.0 * orbit::mean_motion(p.mu, s.r_km) * p.se_semi_major_km
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::env::config::EnvConfig;
    use crate::env::row::FieldTables;
    use crate::orbit::{DAY_S, DEG, RE_KM};
    use std::sync::Arc;

    fn phys() -> Physics {
        EnvConfig::default().physics()
    }

    struct Case {
        chaser: CircularOrbit,
        u: f64,
        t0: f64,
        target: CircularOrbit,
    }

    fn orb(h: f64, i: f64, o: f64, u0_rad: f64) -> CircularOrbit {
        CircularOrbit {
            r_km: RE_KM + h,
            inc_rad: i * DEG,
            raan_rad: o * DEG,
            u0_rad,
        }
    }

    /// The six worked transfers of spec §7.2.
    fn cases() -> Vec<Case> {
        let mu = crate::orbit::MU_KM3_S2;
        let u0_e6 = (1.2 - 5.0 * DEG - crate::orbit::mean_motion(mu, RE_KM + 735.0) * 7200.0)
            .rem_euclid(TWO_PI);
        vec![
            Case {
                chaser: orb(700.0, 96.0, 0.0, 0.0),
                u: 0.0,
                t0: 0.0,
                target: orb(750.0, 97.0, 0.5, 40.0 * DEG),
            },
            Case {
                chaser: orb(700.0, 96.0, 0.0, 0.0),
                u: 0.0,
                t0: 0.0,
                target: orb(750.0, 97.0, 0.5, -60.0 * DEG),
            },
            Case {
                chaser: orb(780.0, 95.0, -0.6, 0.0),
                u: 1.0,
                t0: 3600.0,
                target: orb(720.0, 95.5, -0.2, 2.0),
            },
            Case {
                chaser: orb(700.0, 96.0, 0.0, 0.0),
                u: 0.0,
                t0: 0.0,
                target: orb(800.0, 96.0, 0.0, 10.0 * DEG),
            },
            Case {
                chaser: orb(760.0, 97.5, 0.4, 0.0),
                u: 0.3,
                t0: 36000.0,
                target: orb(700.0, 96.0, 0.0, 0.0),
            },
            Case {
                chaser: orb(740.0, 95.8, 0.1, 0.0),
                u: 1.2,
                t0: 7200.0,
                target: orb(735.0, 96.1, -0.2, u0_e6),
            },
        ]
    }

    fn eval(c: &Case, dv: f64) -> PairEvaluation {
        evaluate_pair(
            &phys(),
            &c.chaser,
            c.u,
            c.t0,
            &c.target,
            dv,
            7.0 * DAY_S,
            0.0,
        )
    }

    fn close(a: f64, b: f64, tol: f64, what: &str) {
        assert!((a - b).abs() <= tol, "{what}: {a} vs {b}");
    }

    #[test]
    fn worked_transfers_e1_to_e6_match_spec_7_2() {
        // (theta deg, h_p km, mode, dv_pc, dvH m/s, t1, tau, t2, t_term s, dv m/s, dt s)
        let expect = [
            (
                1.116597,
                650.0,
                PlaneMode::A,
                146.7628,
                79.6576,
                2947.504,
                27350.575,
                2963.190,
                4491.964,
                228.5186,
                37753.233,
            ),
            (
                1.116597,
                850.0,
                PlaneMode::A,
                144.7181,
                130.1788,
                3010.411,
                46032.120,
                3026.207,
                4491.964,
                276.9950,
                56560.702,
            ),
            (
                0.639265,
                820.0,
                PlaneMode::A,
                83.0261,
                72.9972,
                3026.207,
                63713.874,
                3007.255,
                4463.636,
                158.1347,
                74210.972,
            ),
            (
                0.0,
                700.0,
                PlaneMode::A,
                0.0,
                52.4545,
                0.0,
                6414.939,
                2994.643,
                4539.310,
                54.5308,
                13948.892,
            ),
            (
                1.551702,
                650.0,
                PlaneMode::A,
                203.9489,
                84.8973,
                2966.330,
                13737.422,
                2947.504,
                4444.784,
                290.9666,
                24096.040,
            ),
            (
                0.423123,
                810.0,
                PlaneMode::A,
                54.9925,
                75.6805,
                3010.411,
                2158.018,
                3008.833,
                4477.793,
                132.7778,
                12655.055,
            ),
        ];
        for (i, (c, e)) in cases().iter().zip(expect).enumerate() {
            let r = eval(c, 3.0);
            let o = r.chosen;
            let w = format!("E{}", i + 1);
            assert!(r.feasible, "{w}");
            close(o.theta_rad / DEG, e.0, 5e-7, &w);
            close(o.r_coe_km - RE_KM, e.1, 1e-9, &w);
            assert_eq!(o.mode, e.2, "{w}");
            close(o.dv_pc_km_s * 1e3, e.3, 5e-5, &w);
            close(o.dv_h_km_s * 1e3, e.4, 5e-5, &w);
            close(o.t1_s, e.5, 5e-4, &w);
            close(o.tau_s, e.6, 5e-4, &w);
            close(o.t2_s, e.7, 5e-4, &w);
            close(o.t_term_s, e.8, 5e-4, &w);
            close(o.dv_km_s * 1e3, e.9, 5e-5, &w);
            close(o.dt_s, e.10, 5e-4, &w);
        }
    }

    #[test]
    fn e4_intermediates_match_spec() {
        let p = phys();
        let c = &cases()[3];
        let nc = crate::orbit::mean_motion(p.mu, c.chaser.r_km);
        let nt = crate::orbit::mean_motion(p.mu, c.target.r_km);
        close(nc, 1.060206448451e-3, 5e-16, "n_c");
        close(nt, 1.038128881280e-3, 5e-16, "n_t");
        close(nc - nt, 2.207756717e-5, 5e-15, "rho");
        let o = eval(c, 3.0).chosen;
        close(o.tau_s, 6414.938891, 5e-6, "tau");
    }

    #[test]
    fn feasibility_filter_at_150_m_s_matches_spec_7_2() {
        let cs = cases();
        let r3 = eval(&cs[2], 0.150);
        assert!(r3.feasible);
        close(r3.chosen.r_coe_km - RE_KM, 795.0, 1e-9, "E3 h_p");
        close(r3.chosen.dv_km_s * 1e3, 132.3670, 5e-5, "E3 dv");
        close(r3.chosen.dt_s, 96074.052, 5e-4, "E3 dt");
        close(r3.chosen.dt_s / 3600.0, 26.6872, 5e-5, "E3 dt h");
        for i in [0, 1, 4] {
            let r = eval(&cs[i], 0.150);
            assert!(!r.feasible, "E{} must be infeasible", i + 1);
            // the features still report the min-J option, identical to the unconstrained choice
            assert_eq!(r.chosen, eval(&cs[i], 3.0).chosen);
        }
        for i in [3, 5] {
            let r = eval(&cs[i], 0.150);
            assert!(r.feasible);
            assert_eq!(r.chosen, eval(&cs[i], 3.0).chosen);
        }
    }

    #[test]
    fn e1_candidate_rows_match_spec_7_3() {
        let p = phys();
        let r = eval(&cases()[0], 3.0);
        let find = |idx: usize| r.options.iter().find(|o| o.index == idx).copied().unwrap();
        // (index, dv m/s, dt h, J m/s)
        for (idx, dv, dt, j) in [
            (0, 174.3213, 70.4255, 2991.3411),
            (1, 174.7071, 19.0501, 936.7125),
            (6, 174.7071, 19.0501, 936.7125),
            (7, 201.5414, 13.3415, 735.2011),
            (8, 228.5186, 10.4870, 647.9989),
            (9, 179.3848, 1413.2646, 56709.9696),
            (15, 276.9950, 73.8127, 3229.5038),
            (16 + 8, 227.9993, 10.5479, 649.9145),
            (16, 174.7071, 70.0603, 2977.1179),
        ] {
            let o = find(idx);
            close(o.dv_km_s * 1e3, dv, 5e-5, &format!("dv[{idx}]"));
            close(o.dt_s / 3600.0, dt, 5e-5, &format!("dt[{idx}]"));
            close(o.cost(p.kappa) * 1e3, j, 5e-5, &format!("J[{idx}]"));
        }
        assert_eq!(r.options.len(), 32, "all 32 options of E1 are valid");
        close(find(16).wait_s, 434.431, 5e-4, "mode B wait");
        assert_eq!(r.chosen.index, 8);
        // with 200 m/s, "direct"/A wins its exact tie with below50/A by the lowest index
        let r200 = eval(&cases()[0], 0.2);
        assert!(r200.feasible);
        assert_eq!(r200.chosen.index, 1);
        close(r200.chosen.dv_km_s * 1e3, 174.7071, 5e-5, "direct dv");
        close(r200.chosen.dt_s / 3600.0, 19.0501, 5e-5, "direct dt");
        assert_eq!(find(1).cost(p.kappa), find(6).cost(p.kappa));
    }

    #[test]
    fn arrival_is_stand_off_behind_the_target_and_plane_change_on_the_node() {
        // Independent 3-D check (spec §4.9): rebuild the chaser position at the plane change,
        // fly the remaining arcs in the target plane, compare with the target at arrival.
        use rand::{Rng, SeedableRng};
        let p = phys();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let (mut worst_sep, mut worst_node) = (0.0f64, 0.0f64);
        for _ in 0..300 {
            let chaser = orb(
                rng.random_range(700.0..800.0),
                rng.random_range(94.0..98.0),
                rng.random_range(-1.0..1.0),
                0.0,
            );
            let target = orb(
                rng.random_range(700.0..800.0),
                rng.random_range(94.0..98.0),
                rng.random_range(-0.5..0.5),
                rng.random_range(0.0..TWO_PI),
            );
            let u = rng.random_range(0.0..TWO_PI);
            let t0 = rng.random_range(0.0..5.0 * DAY_S);
            let r = evaluate_pair(&p, &chaser, u, t0, &target, 10.0, 30.0 * DAY_S, 0.0);
            let o = r.chosen;
            let cf = chaser.frame();
            let tf = target.frame();
            let g = NodeGeometry::between(&cf, &tf);
            if g.coplanar {
                continue;
            }
            let nc = crate::orbit::mean_motion(p.mu, chaser.r_km);
            let ncoe = crate::orbit::mean_motion(p.mu, o.r_coe_km);
            let leg1 = o.t1_s > 0.0;
            let a1 = if leg1 { PI } else { 0.0 };
            let (u_pc, r_pc, rest) = match o.mode {
                PlaneMode::B => (u + nc * o.wait_s, chaser.r_km, a1 + ncoe * o.tau_s + PI),
                PlaneMode::A => {
                    let ttn = (g.u_node_chaser_rad - (u + a1)).rem_euclid(PI) / ncoe;
                    (u + a1 + ncoe * ttn, o.r_coe_km, ncoe * (o.tau_s - ttn) + PI)
                }
            };
            let p_pc = cf.position(r_pc, u_pc);
            let nvec = cf.h.cross(&tf.h).normalize();
            worst_node = worst_node.max(p_pc.cross(&nvec).norm());
            let u_t_pc = p_pc.dot(&tf.e2).atan2(p_pc.dot(&tf.e1));
            let pc = tf.position(target.r_km, u_t_pc + rest);
            let ta = t0 + o.dt_s - o.t_term_s;
            let pt = tf.position(target.r_km, target.u_at(p.mu, ta));
            worst_sep = worst_sep.max(((pt - pc).norm() - p.stand_off_km).abs());
        }
        assert!(worst_sep < 1e-6, "separation error {worst_sep} km");
        assert!(worst_node < 1e-8, "node error {worst_node} km");
    }

    #[test]
    fn fast_tables_agree_with_the_scalar_port() {
        use rand::{Rng, SeedableRng};
        let p = Arc::new(phys());
        let cfg = EnvConfig::default();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut worst_dv, mut worst_dt) = (0.0f64, 0.0f64);
        for _ in 0..20 {
            let field = crate::env::field::DebrisField::sample(&mut rng, &cfg);
            let tables = FieldTables::new(p.clone(), &field.debris);
            for _ in 0..5 {
                let a = rng.random_range(0..tables.n_objects());
                let t = rng.random_range(0.0..5.0 * DAY_S);
                let dv = rng.random_range(0.05..3.0);
                let trem = rng.random_range(3.0 * 3600.0..7.0 * DAY_S);
                let row = tables.row(a);
                let ca = tables.objects[a].orbit;
                let u_a = ca.u0_rad + tables.objects[a].n * t;
                for b in 0..tables.n_objects() {
                    let extra = if b == tables.n_objects() - 1 {
                        p.refuel_dwell_s
                    } else {
                        0.0
                    };
                    let fast = row.evaluate(&tables, b, t, dv, trem, extra);
                    let slow =
                        evaluate_pair(&p, &ca, u_a, t, &tables.objects[b].orbit, dv, trem, extra);
                    assert_eq!(fast.feasible, slow.feasible);
                    assert_eq!(fast.option as usize, slow.chosen.index);
                    worst_dv = worst_dv.max((fast.dv_km_s - slow.chosen.dv_km_s).abs() * 1e3);
                    worst_dt =
                        worst_dt.max((fast.dt_s - slow.chosen.dt_s).abs() / slow.chosen.dt_s);
                }
            }
        }
        assert!(worst_dv < 1e-9, "worst Δv disagreement {worst_dv} m/s");
        assert!(worst_dt < 1e-9, "worst relative Δt disagreement {worst_dt}");
    }
}
