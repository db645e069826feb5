//! Two-body maths for circular orbits: speeds, mean motion, Hohmann transfers,
//! plane geometry and relative nodes (spec §2 and §4.2).
//!
//! Pure functions of `f64` in km, s, rad and km/s, inertial frame. This module
//! knows nothing of episodes, rewards, random numbers or the MDP.

use serde::{Deserialize, Serialize};

/// Earth's gravitational parameter μ, km³/s².
pub const MU_KM3_S2: f64 = 398_600.441_8;
/// Earth's equatorial radius, km (WGS-84).
pub const RE_KM: f64 = 6378.137;
/// 2π.
pub const TWO_PI: f64 = std::f64::consts::TAU;
/// Degrees to radians.
pub const DEG: f64 = std::f64::consts::PI / 180.0;
/// Seconds per hour.
pub const HOUR_S: f64 = 3600.0;
/// Seconds per day.
pub const DAY_S: f64 = 86_400.0;
/// Dihedral angles below this (rad) count as coplanar (spec §6 tolerances).
pub const COPLANAR_RAD: f64 = 1e-9;

/// Circular speed v(r) = sqrt(μ/r), km/s, for radius `r_km`.
#[inline]
pub fn v_circ(mu: f64, r_km: f64) -> f64 {
    (mu / r_km).sqrt()
}

/// Mean motion n(r) = sqrt(μ/r³), rad/s.
#[inline]
pub fn mean_motion(mu: f64, r_km: f64) -> f64 {
    (mu / (r_km * r_km * r_km)).sqrt()
}

/// Orbital period T(r) = 2π/n(r), s.
#[inline]
pub fn period(mu: f64, r_km: f64) -> f64 {
    TWO_PI / mean_motion(mu, r_km)
}

/// The two impulses (km/s) of a Hohmann transfer between circular radii `r1_km` and `r2_km`.
#[inline]
pub fn hohmann_dv_split(mu: f64, r1_km: f64, r2_km: f64) -> (f64, f64) {
    let s = r1_km + r2_km;
    let dv1 = ((mu / r1_km).sqrt() * ((2.0 * r2_km / s).sqrt() - 1.0)).abs();
    let dv2 = ((mu / r2_km).sqrt() * (1.0 - (2.0 * r1_km / s).sqrt())).abs();
    (dv1, dv2)
}

/// Total Δv (km/s) of a two-impulse Hohmann transfer between circular radii.
#[inline]
pub fn hohmann_dv(mu: f64, r1_km: f64, r2_km: f64) -> f64 {
    let (a, b) = hohmann_dv_split(mu, r1_km, r2_km);
    a + b
}

/// [`hohmann_dv`] when the circular speeds `v1 = v(r1)`, `v2 = v(r2)` (km/s) are already known.
#[inline]
pub fn hohmann_dv_with_speeds(v1: f64, v2: f64, r1_km: f64, r2_km: f64) -> f64 {
    let s = r1_km + r2_km;
    (v1 * ((2.0 * r2_km / s).sqrt() - 1.0)).abs() + (v2 * (1.0 - (2.0 * r1_km / s).sqrt())).abs()
}

/// Time of flight (s) of a Hohmann half-ellipse between circular radii.
#[inline]
pub fn hohmann_tof(mu: f64, r1_km: f64, r2_km: f64) -> f64 {
    let a = 0.5 * (r1_km + r2_km);
    std::f64::consts::PI * (a * a * a / mu).sqrt()
}

/// Δv (km/s) of a pure plane change by `theta_rad` at speed `v_km_s`: 2 v sin(θ/2).
#[inline]
pub fn plane_change_dv(v_km_s: f64, theta_rad: f64) -> f64 {
    2.0 * v_km_s * (0.5 * theta_rad).sin()
}

/// Euclidean remainder of `x` by `m`, into `[0, m)`.
#[inline]
pub fn wrap(x: f64, m: f64) -> f64 {
    x.rem_euclid(m)
}

/// [`wrap`] by a multiply, a truncation and a correction instead of `fmod`: several times
/// faster, and equal to it within a few ulps of `x` (the result stays in `[0, m)`).
/// For |x| below 2⁵² · m.
#[inline]
pub fn wrap_fast(x: f64, m: f64, inv_m: f64) -> f64 {
    let t = x * inv_m;
    let mut q = t as i64 as f64;
    if q > t {
        q -= 1.0;
    }
    let mut r = x - m * q;
    if r < 0.0 {
        r += m;
    } else if r >= m {
        r -= m;
    }
    r
}

/// A 3-vector in the inertial frame.
pub type Vec3 = nalgebra::Vector3<f64>;

/// Orientation of a circular orbit's plane: normal and in-plane basis (spec §2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneFrame {
    /// Unit normal h(i, Ω) = (sin i sin Ω, −sin i cos Ω, cos i).
    pub h: Vec3,
    /// Unit vector to the ascending node, e1 = (cos Ω, sin Ω, 0).
    pub e1: Vec3,
    /// e2 = h × e1, 90° ahead of e1 in the plane.
    pub e2: Vec3,
}

impl PlaneFrame {
    /// Frame of the plane with inclination `inc_rad` and right ascension of the ascending node `raan_rad`.
    pub fn new(inc_rad: f64, raan_rad: f64) -> Self {
        let (si, ci) = inc_rad.sin_cos();
        let (so, co) = raan_rad.sin_cos();
        PlaneFrame {
            h: Vec3::new(si * so, -si * co, ci),
            e1: Vec3::new(co, so, 0.0),
            e2: Vec3::new(-so * ci, co * ci, si),
        }
    }

    /// Position (km) at argument of latitude `u_rad` on a circle of radius `r_km`.
    pub fn position(&self, r_km: f64, u_rad: f64) -> Vec3 {
        let (s, c) = u_rad.sin_cos();
        r_km * (c * self.e1 + s * self.e2)
    }
}

/// Dihedral angle (rad) between two orbit planes, by the accurate atan2 form:
/// θ = atan2(|h₁ × h₂|, h₁ · h₂).
pub fn dihedral_angle(inc1_rad: f64, raan1_rad: f64, inc2_rad: f64, raan2_rad: f64) -> f64 {
    let a = PlaneFrame::new(inc1_rad, raan1_rad);
    let b = PlaneFrame::new(inc2_rad, raan2_rad);
    a.h.cross(&b.h).norm().atan2(a.h.dot(&b.h))
}

/// Relative-node geometry between a chaser plane and a target plane (spec §4.2).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeGeometry {
    /// Dihedral angle θ, rad.
    pub theta_rad: f64,
    /// True when θ < [`COPLANAR_RAD`]: no node, σ = 0, no wait.
    pub coplanar: bool,
    /// Argument of latitude of the relative node N in the chaser plane, rad (0 if coplanar).
    pub u_node_chaser_rad: f64,
    /// Argument of latitude of N in the target plane, rad (0 if coplanar).
    pub u_node_target_rad: f64,
    /// σ = uN_t − uN_c: add to a chaser angle to express it in the target plane, rad.
    pub sigma_rad: f64,
    /// sin(θ/2).
    pub sin_half: f64,
}

impl NodeGeometry {
    /// Geometry from the chaser frame `c` to the target frame `t`.
    pub fn between(c: &PlaneFrame, t: &PlaneFrame) -> Self {
        let n = c.h.cross(&t.h);
        let nn = n.norm();
        let theta = nn.atan2(c.h.dot(&t.h));
        let coplanar = theta < COPLANAR_RAD;
        let (unc, unt) = if coplanar {
            (0.0, 0.0)
        } else {
            let n = n / nn;
            (
                n.dot(&c.e2).atan2(n.dot(&c.e1)),
                n.dot(&t.e2).atan2(n.dot(&t.e1)),
            )
        };
        NodeGeometry {
            theta_rad: theta,
            coplanar,
            u_node_chaser_rad: unc,
            u_node_target_rad: unt,
            sigma_rad: if coplanar { 0.0 } else { unt - unc },
            sin_half: (0.5 * theta).sin(),
        }
    }
}

/// The part of [`NodeGeometry`] the fast transfer tables need, without θ itself: one `atan2`
/// fewer and no sine. sin(θ/2) comes from sin θ = |h_c × h_t| and cos θ = h_c · h_t as
/// sin θ / (2 cos(θ/2)) = |N| / sqrt(2 (1 + cos θ)) (no cancellation below 90°; above,
/// sqrt((1 − cos θ)/2)); θ < [`COPLANAR_RAD`] becomes |N| < tan(COPLANAR_RAD)·cos θ.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeAngles {
    /// No relative node: σ = 0, no wait.
    pub coplanar: bool,
    /// Argument of latitude of the relative node in the chaser plane, rad (0 if coplanar).
    pub u_node_chaser_rad: f64,
    /// σ = uN_t − uN_c, rad (0 if coplanar).
    pub sigma_rad: f64,
    /// sin(θ/2).
    pub sin_half: f64,
}

impl NodeAngles {
    /// Angles from the chaser frame `c` to the target frame `t`.
    #[inline]
    pub fn between(c: &PlaneFrame, t: &PlaneFrame) -> Self {
        let n = c.h.cross(&t.h);
        let nn = n.norm();
        let cos = c.h.dot(&t.h);
        // tan(1e-9) = 1e-9 to 27 digits
        let coplanar = cos > 0.0 && nn < COPLANAR_RAD.tan() * cos;
        let sin_half = if cos >= 0.0 {
            nn / (2.0 * (1.0 + cos)).sqrt()
        } else {
            (0.5 * (1.0 - cos)).sqrt()
        };
        if coplanar {
            return NodeAngles {
                coplanar,
                u_node_chaser_rad: 0.0,
                sigma_rad: 0.0,
                sin_half,
            };
        }
        let n = n / nn;
        let unc = n.dot(&c.e2).atan2(n.dot(&c.e1));
        let unt = n.dot(&t.e2).atan2(n.dot(&t.e1));
        NodeAngles {
            coplanar,
            u_node_chaser_rad: unc,
            sigma_rad: unt - unc,
            sin_half,
        }
    }
}

/// A circular orbit (r, i, Ω, u₀) with u(t) = u₀ + n t (spec §2).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CircularOrbit {
    /// Radius, km.
    pub r_km: f64,
    /// Inclination, rad.
    pub inc_rad: f64,
    /// Right ascension of the ascending node, rad.
    pub raan_rad: f64,
    /// Argument of latitude at t = 0, rad.
    pub u0_rad: f64,
}

impl CircularOrbit {
    /// Orbit from altitude (km) and angles in degrees.
    pub fn from_deg(alt_km: f64, inc_deg: f64, raan_deg: f64, u0_deg: f64) -> Self {
        CircularOrbit {
            r_km: RE_KM + alt_km,
            inc_rad: inc_deg * DEG,
            raan_rad: raan_deg * DEG,
            u0_rad: u0_deg * DEG,
        }
    }

    /// Altitude above the equatorial radius, km.
    pub fn altitude_km(&self) -> f64 {
        self.r_km - RE_KM
    }

    /// Argument of latitude at time `t_s`, rad (not wrapped).
    pub fn u_at(&self, mu: f64, t_s: f64) -> f64 {
        self.u0_rad + mean_motion(mu, self.r_km) * t_s
    }

    /// The plane's frame.
    pub fn frame(&self) -> PlaneFrame {
        PlaneFrame::new(self.inc_rad, self.raan_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MU: f64 = MU_KM3_S2;
    fn r(h: f64) -> f64 {
        RE_KM + h
    }
    fn close(a: f64, b: f64, tol: f64) {
        assert!((a - b).abs() <= tol, "{a} vs {b} (tol {tol})");
    }

    #[test]
    fn circular_speed_mean_motion_period_match_spec_7_1() {
        close(v_circ(MU, r(700.0)) * 1000.0, 7504.286490, 5e-7);
        close(v_circ(MU, r(800.0)) * 1000.0, 7451.831333, 5e-7);
        close(mean_motion(MU, r(700.0)), 1.060206448e-3, 5e-13);
        close(period(MU, r(700.0)), 5926.379071, 5e-7);
        close(period(MU, r(800.0)) / 60.0, 100.873559, 5e-7);
    }

    #[test]
    fn hohmann_700_800_and_leo_geo_match_spec_7_1() {
        let (a, b) = hohmann_dv_split(MU, r(700.0), r(800.0));
        close(a * 1000.0, 26.273249, 5e-7);
        close(b * 1000.0, 26.181262, 5e-7);
        close(hohmann_dv(MU, r(700.0), r(800.0)) * 1000.0, 52.454512, 5e-7);
        close(hohmann_tof(MU, r(700.0), r(800.0)), 2994.642901, 5e-7);
        let (a, b) = hohmann_dv_split(MU, 6678.0, 42164.0);
        close(a, 2.425769, 5e-7);
        close(b, 1.466839, 5e-7);
        close(a + b, 3.892608, 5e-7);
        close(hohmann_tof(MU, 6678.0, 42164.0) / HOUR_S, 5.275014, 5e-7);
        let (v7, v8) = (v_circ(MU, r(700.0)), v_circ(MU, r(800.0)));
        assert_eq!(
            hohmann_dv_with_speeds(v7, v8, r(700.0), r(800.0)),
            hohmann_dv(MU, r(700.0), r(800.0))
        );
        // symmetric in direction
        close(
            hohmann_dv(MU, r(800.0), r(700.0)),
            hohmann_dv(MU, r(700.0), r(800.0)),
            1e-15,
        );
    }

    #[test]
    fn plane_change_and_dihedral_match_spec_7_1() {
        let v = v_circ(MU, r(700.0));
        close(plane_change_dv(v, 1.0 * DEG) * 1000.0, 130.972845, 5e-7);
        close(plane_change_dv(v, 2.0 * DEG) * 1000.0, 261.935716, 5e-7);
        close(plane_change_dv(v, 4.0 * DEG) * 1000.0, 523.791643, 5e-7);
        close(
            dihedral_angle(96.0 * DEG, 0.0, 97.0 * DEG, 1.0 * DEG) / DEG,
            1.409666157,
            5e-10,
        );
        close(
            dihedral_angle(96.0 * DEG, 0.0, 96.0 * DEG, 1.0 * DEG) / DEG,
            0.994521757,
            5e-10,
        );
        // the atan2 form is exact for coplanar planes, where acos would give ~1e-6 deg
        assert_eq!(dihedral_angle(96.0 * DEG, 0.3, 96.0 * DEG, 0.3), 0.0);
    }

    #[test]
    fn drift_rates_synodic_periods_and_terminal_dv_match_spec_7_1() {
        let n0 = mean_motion(MU, r(700.0));
        for (dh, rate_deg_h, syn_h) in [
            (10.0, 0.462617, 778.1817),
            (50.0, 2.296877, 156.7346),
            (100.0, 4.553825, 79.0544),
        ] {
            let rate = n0 - mean_motion(MU, r(700.0 + dh));
            close(rate / DEG * HOUR_S, rate_deg_h, 5e-7);
            close(TWO_PI / rate / HOUR_S, syn_h, 5e-5);
        }
        close(
            2.0 * mean_motion(MU, r(700.0)) * 1.0 * 1000.0,
            2.120413,
            5e-7,
        );
    }

    #[test]
    fn spec_4_3_closed_forms_at_750_km() {
        // drift ≈ 3/2 n Δh / r, round-trip Hohmann cost of an offset
        let rt = r(750.0);
        let nt = mean_motion(MU, rt);
        for (dh, deg_h, rt_cost) in [
            (10.0, 0.456, 10.5),
            (50.0, 2.297, 52.7),
            (100.0, 4.635, 106.0),
        ] {
            let rho = mean_motion(MU, rt - dh) - nt;
            close(rho / DEG * HOUR_S, deg_h, 5e-4);
            let approx = 1.5 * nt * dh / rt;
            assert!((rho - approx).abs() / rho < 0.04);
            close(2.0 * hohmann_dv(MU, rt, rt - dh) * 1000.0, rt_cost, 0.05);
        }
    }

    #[test]
    fn wrap_fast_agrees_with_rem_euclid() {
        let (m, inv) = (TWO_PI, 1.0 / TWO_PI);
        for i in -20_000..20_000 {
            let x = i as f64 * 0.0731 + 1e-3 * (i as f64).sin();
            let (a, b) = (wrap(x, m), wrap_fast(x, m, inv));
            assert!((0.0..m).contains(&b));
            assert!(
                (a - b).abs() < 1e-12 || (a - b).abs() > m - 1e-12,
                "{x}: {a} vs {b}"
            );
        }
        assert!((0.0..m).contains(&wrap_fast(-1e-300, m, inv)));
    }

    #[test]
    fn node_geometry_places_the_node_on_both_planes() {
        let c = PlaneFrame::new(95.0 * DEG, -0.6 * DEG);
        let t = PlaneFrame::new(95.5 * DEG, -0.2 * DEG);
        let g = NodeGeometry::between(&c, &t);
        assert!(!g.coplanar);
        // the node direction expressed in each plane is the same inertial vector
        let pc = c.position(1.0, g.u_node_chaser_rad);
        let pt = t.position(1.0, g.u_node_target_rad);
        assert!((pc - pt).norm() < 1e-12);
        close(g.u_node_target_rad - g.u_node_chaser_rad, g.sigma_rad, 0.0);
        // and on the opposite node the shift σ is the same
        let pc2 = c.position(1.0, g.u_node_chaser_rad + std::f64::consts::PI);
        let pt2 = t.position(
            1.0,
            g.u_node_chaser_rad + std::f64::consts::PI + g.sigma_rad,
        );
        assert!((pc2 - pt2).norm() < 1e-12);
        let g0 = NodeGeometry::between(&c, &c);
        assert!(g0.coplanar && g0.sigma_rad == 0.0 && g0.sin_half == 0.0);
    }

    #[test]
    fn node_angles_agree_with_node_geometry() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(8);
        let mut worst = 0.0f64;
        for k in 0..20_000 {
            use std::f64::consts::PI;
            let (i1, o1) = (rng.random_range(0.0..PI), rng.random_range(0.0..TWO_PI));
            // near-coplanar, moderately tilted and beyond 90°
            let (i2, o2) = match k % 3 {
                0 => (
                    i1 + rng.random_range(-1e-6..1e-6),
                    o1 + rng.random_range(-1e-6..1e-6),
                ),
                1 => (
                    i1 + rng.random_range(-0.1..0.1),
                    o1 + rng.random_range(-0.1..0.1),
                ),
                _ => (rng.random_range(0.0..PI), rng.random_range(0.0..TWO_PI)),
            };
            let (c, t) = (PlaneFrame::new(i1, o1), PlaneFrame::new(i2, o2));
            let g = NodeGeometry::between(&c, &t);
            let a = NodeAngles::between(&c, &t);
            assert_eq!(a.coplanar, g.coplanar);
            assert_eq!(a.u_node_chaser_rad, g.u_node_chaser_rad);
            assert_eq!(a.sigma_rad, g.sigma_rad);
            worst = worst.max((a.sin_half - g.sin_half).abs());
        }
        assert!(worst < 1e-15, "sin(θ/2) differs by {worst:e}");
        let f = PlaneFrame::new(1.7, 0.3);
        let a = NodeAngles::between(&f, &f);
        assert!(a.coplanar && a.sin_half == 0.0 && a.sigma_rad == 0.0);
    }
}
