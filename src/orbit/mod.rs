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
        let v = |x: &Vec3| [x.x, x.y, x.z];
        Self::from_vectors(c, v(&t.h), v(&t.e1), v(&t.e2))
    }

    /// The angles from `c` to every plane of `planes`, in order, into `out` (cleared first):
    /// the same values as [`between`](Self::between), computed in one vectorised loop.
    pub fn batch(c: &PlaneFrame, planes: &FrameSoa, out: &mut Vec<NodeAngles>) {
        out.clear();
        batch_any(c, planes, out)
    }

    /// The formula of [`between`](Self::between) without branches, so that loops over many
    /// planes vectorise. The node direction N = h_c × h_t is not normalised: atan2 does not
    /// depend on its length.
    #[inline(always)]
    fn from_vectors(c: &PlaneFrame, h: [f64; 3], e1: [f64; 3], e2: [f64; 3]) -> Self {
        let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
        let hc = [c.h.x, c.h.y, c.h.z];
        let n = [
            hc[1] * h[2] - hc[2] * h[1],
            hc[2] * h[0] - hc[0] * h[2],
            hc[0] * h[1] - hc[1] * h[0],
        ];
        let nn = dot(n, n).sqrt();
        let cos = dot(hc, h);
        // tan(1e-9) = 1e-9 to 27 digits
        let coplanar = (cos > 0.0) & (nn < COPLANAR_RAD * cos);
        let sin_half = if cos >= 0.0 {
            nn / (2.0 * (1.0 + cos)).sqrt()
        } else {
            (0.5 * (1.0 - cos)).sqrt()
        };
        let unc = atan2(
            dot(n, [c.e2.x, c.e2.y, c.e2.z]),
            dot(n, [c.e1.x, c.e1.y, c.e1.z]),
        );
        let unt = atan2(dot(n, e2), dot(n, e1));
        NodeAngles {
            coplanar,
            u_node_chaser_rad: if coplanar { 0.0 } else { unc },
            sigma_rad: if coplanar { 0.0 } else { unt - unc },
            sin_half,
        }
    }
}

/// Planes per block of `batch_any`: results go to stack arrays first, which the compiler
/// knows alias nothing, so that the loop vectorises.
const BATCH: usize = 32;

avx2_or_plain! {
    fn batch_any(c: &PlaneFrame, planes: &FrameSoa, out: &mut Vec<NodeAngles>) {
        let n = planes.len();
        for b0 in (0..n).step_by(BATCH) {
            let len = BATCH.min(n - b0);
            let r = b0..b0 + len;
            fn col(v: &[Vec<f64>; 3], r: std::ops::Range<usize>) -> [&[f64]; 3] {
                [&v[0][r.clone()], &v[1][r.clone()], &v[2][r]]
            }
            let (h, e1, e2) = (
                col(&planes.h, r.clone()),
                col(&planes.e1, r.clone()),
                col(&planes.e2, r),
            );
            let mut o = [[0.0f64; BATCH]; 4];
            for i in 0..len {
                let a = NodeAngles::from_vectors(
                    c,
                    [h[0][i], h[1][i], h[2][i]],
                    [e1[0][i], e1[1][i], e1[2][i]],
                    [e2[0][i], e2[1][i], e2[2][i]],
                );
                o[0][i] = if a.coplanar { 1.0 } else { 0.0 };
                (o[1][i], o[2][i], o[3][i]) = (a.u_node_chaser_rad, a.sigma_rad, a.sin_half);
            }
            out.extend((0..len).map(|i| NodeAngles {
                coplanar: o[0][i] > 0.5,
                u_node_chaser_rad: o[1][i],
                sigma_rad: o[2][i],
                sin_half: o[3][i],
            }));
        }
    }
}

/// Plane frames as structure of arrays (component k of h, e1, e2 in `h[k]`, `e1[k]`,
/// `e2[k]`), for [`NodeAngles::batch`].
#[derive(Clone, Debug, Default)]
pub struct FrameSoa {
    h: [Vec<f64>; 3],
    e1: [Vec<f64>; 3],
    e2: [Vec<f64>; 3],
}

impl FrameSoa {
    /// The columns of `frames`.
    pub fn new<'a>(frames: impl ExactSizeIterator<Item = &'a PlaneFrame>) -> Self {
        let n = frames.len();
        let col = || std::array::from_fn(|_| Vec::with_capacity(n));
        let mut s = FrameSoa {
            h: col(),
            e1: col(),
            e2: col(),
        };
        for f in frames {
            for (col, v) in [(&mut s.h, &f.h), (&mut s.e1, &f.e1), (&mut s.e2, &f.e2)] {
                col[0].push(v.x);
                col[1].push(v.y);
                col[2].push(v.z);
            }
        }
        s
    }

    /// Number of planes.
    pub fn len(&self) -> usize {
        self.h[0].len()
    }

    /// No planes.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// tan(π/8): above this ratio [`atan2`] reduces by π/4.
const TAN_PI_8: f64 = 0.414_213_562_373_095_03;

/// atan(t) = t + t·s·P(s), s = t², |t| ≤ tan(π/8): P's coefficients, highest degree first
/// (a Chebyshev fit of (atan t − t)/(t s) in 50-digit arithmetic; 0.58 ulp on the interval).
const ATAN_P: [f64; 11] = [
    -0.019_175_404_711_104_935,
    0.039_230_447_784_793_09,
    -0.050_854_078_345_894_844,
    0.058_581_409_048_663_28,
    -0.066_645_105_255_089_36,
    0.076_921_831_253_768_92,
    -0.090_909_045_753_064_9,
    0.111_111_110_151_870_18,
    -0.142_857_142_846_656_82,
    0.199_999_999_999_955_16,
    -0.333_333_333_333_333_3,
];

/// atan2(y, x) in (−π, π], within 2 ulp of the exact value (libm's is correctly rounded),
/// from operations that vectorise: one division and a polynomial, no branches. atan2(±0, x)
/// is ±0 or ±π as in libm; NaN in gives NaN out.
#[inline(always)]
pub fn atan2(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};
    let (ax, ay) = (x.abs(), y.abs());
    let swap = ay > ax;
    let (num, den) = if swap { (ax, ay) } else { (ay, ax) };
    // num/den ≤ 1; above tan(π/8), atan(z) = π/4 + atan((z − 1)/(z + 1))
    let big = num > TAN_PI_8 * den;
    let p = if big { num - den } else { num };
    let q = if big { num + den } else { den };
    // atan2(0, 0) = 0
    let t = p / if q == 0.0 { 1.0 } else { q };
    let s = t * t;
    let mut r = ATAN_P[0];
    for &k in &ATAN_P[1..] {
        r = r * s + k;
    }
    let a = t + t * s * r;
    let a = if big { FRAC_PI_4 + a } else { a };
    let a = if swap { FRAC_PI_2 - a } else { a };
    let a = if x.is_sign_negative() { PI - a } else { a };
    a.copysign(y)
}

/// π/2 in three parts for the Cody–Waite reduction of [`sin_cos`]: the first two have 33
/// significant bits, so k·part is exact for |k| < 2²⁰.
const PIO2: [f64; 3] = [
    1.570_796_326_734_125_6,
    6.077_100_506_303_966e-11,
    2.022_266_248_795_950_6e-21,
];

/// sin r = r + r·s·S(s) and cos r = 1 − s/2 + s²·C(s), s = r², |r| ≤ π/4: the coefficients,
/// highest degree first (Chebyshev fits in 50-digit arithmetic; 0.70 and 1.19 ulp).
const SIN_P: [f64; 7] = [
    -7.586_691_094_197_958e-13,
    1.605_853_151_679_775_8e-10,
    -2.505_210_623_180_283_7e-8,
    2.755_731_921_933_731_2e-6,
    -1.984_126_984_126_506_3e-4,
    8.333_333_333_333_331e-3,
    -0.166_666_666_666_666_66,
];
const COS_P: [f64; 7] = [
    4.745_868_553_081_665_6e-14,
    -1.147_046_083_079_530_4e-11,
    2.087_675_579_072_196_3e-9,
    -2.755_731_922_140_179e-7,
    2.480_158_730_158_464_5e-5,
    -1.388_888_888_888_888_7e-3,
    0.041_666_666_666_666_664,
];

/// Largest |x| for which [`sin_cos`] uses its own reduction (beyond it, libm's).
pub const SIN_COS_MAX_ARG: f64 = 1e5;

/// (sin x, cos x) within 2.3·10⁻¹⁶ (2 ulp of 1) of libm's for |x| ≤ [`SIN_COS_MAX_ARG`], from
/// operations that vectorise (no branches, no table); libm's beyond. For the observation,
/// whose f32 features it gives as libm does (tested).
#[inline(always)]
pub fn sin_cos(x: f64) -> (f64, f64) {
    let k = (x * std::f64::consts::FRAC_2_PI + 0.5).floor();
    let r = ((x - k * PIO2[0]) - k * PIO2[1]) - k * PIO2[2];
    let s = r * r;
    let mut p = SIN_P[0];
    for &c in &SIN_P[1..] {
        p = p * s + c;
    }
    let mut q = COS_P[0];
    for &c in &COS_P[1..] {
        q = q * s + c;
    }
    let (sv, cv) = (r + r * s * p, 1.0 - 0.5 * s + s * s * q);
    // the quadrant k mod 4, exactly
    let quad = k - 4.0 * (k * 0.25).floor();
    let (si, co) = if (quad == 1.0) | (quad == 3.0) {
        (cv, sv)
    } else {
        (sv, cv)
    };
    (
        if quad >= 2.0 { -si } else { si },
        if (quad == 1.0) | (quad == 2.0) {
            -co
        } else {
            co
        },
    )
}

/// [`sin_cos`] of every `x`, into `sin` and `cos` (same lengths), in one vectorised loop.
///
/// # Panics
/// If the lengths differ.
pub fn sin_cos_batch(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
    assert!(
        x.len() == sin.len() && x.len() == cos.len(),
        "sin_cos_batch lengths"
    );
    sin_cos_any(x, sin, cos)
}

avx2_or_plain! {
    fn sin_cos_any(x: &[f64], sin: &mut [f64], cos: &mut [f64]) {
        let n = x.len();
        let (sin, cos) = (&mut sin[..n], &mut cos[..n]);
        let mut far = false;
        for i in 0..n {
            (sin[i], cos[i]) = sin_cos(x[i]);
            far |= x[i].abs() > SIN_COS_MAX_ARG;
        }
        if far {
            for i in 0..n {
                if x[i].abs() > SIN_COS_MAX_ARG {
                    (sin[i], cos[i]) = x[i].sin_cos();
                }
            }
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
        let (mut worst, mut worst_u) = (0.0f64, 0.0f64);
        let mut frames = Vec::new();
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
            frames.push(t);
            let g = NodeGeometry::between(&c, &t);
            let a = NodeAngles::between(&c, &t);
            assert_eq!(a.coplanar, g.coplanar);
            // the polynomial atan2 (2 ulp) against libm's, on the same node direction
            let d = |x: f64, y: f64| (x - y).abs();
            worst_u = worst_u.max(d(a.u_node_chaser_rad, g.u_node_chaser_rad));
            worst_u = worst_u.max(d(a.sigma_rad, g.sigma_rad));
            worst = worst.max((a.sin_half - g.sin_half).abs());
        }
        assert!(worst < 1e-15, "sin(θ/2) differs by {worst:e}");
        assert!(worst_u < 4e-15, "angles differ by {worst_u:e} rad");
        let f = PlaneFrame::new(1.7, 0.3);
        let a = NodeAngles::between(&f, &f);
        assert!(a.coplanar && a.sin_half == 0.0 && a.sigma_rad == 0.0);
        // the batch gives the same bits as one pair at a time (the sweep and the row rely on it)
        let soa = FrameSoa::new(frames[..1000].iter());
        let mut out = Vec::new();
        for c in &frames[..20] {
            NodeAngles::batch(c, &soa, &mut out);
            assert_eq!(out.len(), 1000);
            for (o, t) in out.iter().zip(&frames) {
                assert_eq!(*o, NodeAngles::between(c, t));
            }
        }
        // the coplanar test compares with COPLANAR_RAD for tan(COPLANAR_RAD)
        assert_eq!(COPLANAR_RAD.tan(), COPLANAR_RAD);
    }

    /// The polynomial sin/cos against libm's: within 2.3e-16 (2 ulp of 1), the same f32 values, libm's
    /// beyond the reduction's range.
    #[test]
    fn sin_cos_within_two_ulp_of_libm_and_equal_in_f32() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let n = 300_000;
        let x: Vec<f64> = (0..n)
            .map(|k| match k % 3 {
                0 => rng.random_range(-7.0..7.0),
                1 => rng.random_range(-2000.0..2000.0),
                _ => rng.random_range(-SIN_COS_MAX_ARG..SIN_COS_MAX_ARG),
            })
            .chain([0.0, -0.0, 1e-300, 1e6, -3e7, 1e300])
            .collect();
        let (mut s, mut c) = (vec![0.0; x.len()], vec![0.0; x.len()]);
        sin_cos_batch(&x, &mut s, &mut c);
        let (mut worst, mut f32_diff) = (0.0f64, 0);
        for i in 0..x.len() {
            let (ws, wc) = x[i].sin_cos();
            let own = if x[i].abs() > SIN_COS_MAX_ARG {
                (ws, wc)
            } else {
                sin_cos(x[i])
            };
            assert_eq!((s[i], c[i]), own);
            worst = worst.max((s[i] - ws).abs()).max((c[i] - wc).abs());
            f32_diff += usize::from(s[i] as f32 != ws as f32 || c[i] as f32 != wc as f32);
        }
        assert!(worst <= 2.3e-16, "differs from libm by {worst:e}");
        // an f32 can differ only where the f64 lies within 2e-16 of a rounding boundary
        assert!(f32_diff <= 2, "{f32_diff} f32 values differ");
        assert_eq!(sin_cos(0.0), (0.0, 1.0));
    }

    /// The polynomial atan2 against libm's: within 2 ulp everywhere, the quadrants and signed
    /// zeros as libm has them.
    #[test]
    fn atan2_within_two_ulp_of_libm() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut worst = 0.0f64;
        for k in 0..400_000 {
            let mut y: f64 = rng.random_range(-1.0..1.0);
            let mut x: f64 = rng.random_range(-1.0..1.0);
            // tiny, huge and near-diagonal ratios
            match k % 5 {
                0 => y *= 1e-9,
                1 => x *= 1e-9,
                2 => y = x * rng.random_range(0.99..1.01),
                3 => (x, y) = (x * 1e3, y * 1e3),
                _ => {}
            }
            let (got, want) = (atan2(y, x), y.atan2(x));
            let ulp = f64::from_bits(want.abs().to_bits() + 1) - want.abs();
            worst = worst.max((got - want).abs() / ulp);
        }
        assert!(worst <= 2.0, "{worst} ulp");
        for (y, x) in [
            (0.0, 1.0),
            (-0.0, 1.0),
            (0.0, -1.0),
            (-0.0, -1.0),
            (1.0, 0.0),
            (-1.0, 0.0),
            (0.0, 0.0),
            (1.0, 1.0),
            (-1.0, -1.0),
            (3.0, -4.0),
        ] {
            let (got, want) = (atan2(y, x), f64::atan2(y, x));
            assert!(
                (got - want).abs() <= 4.5e-16 && got.is_sign_negative() == want.is_sign_negative(),
                "atan2({y}, {x}) = {got}, libm {want}"
            );
        }
        assert!(atan2(f64::NAN, 1.0).is_nan() && atan2(1.0, f64::NAN).is_nan());
    }
}
