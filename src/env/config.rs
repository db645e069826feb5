//! Environment constants (spec §6) and mission scenarios (spec §5.6–5.7).
//!
//! [`EnvConfig`] is what users write in TOML, in the units people read (km, deg,
//! m/s per hour, hours, days). [`Physics`] is the same set converted once to the
//! internal units km, s, rad, km/s.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::orbit::{CircularOrbit, DAY_S, DEG, HOUR_S, MU_KM3_S2, RE_KM};

/// One of the study's three mission settings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Scenario {
    /// 3 km/s, 7 days.
    #[default]
    Nominal,
    /// 3 km/s, 3 days.
    #[serde(alias = "time")]
    ReducedTime,
    /// 1 km/s, 7 days.
    #[serde(alias = "fuel")]
    ReducedFuel,
}

impl Scenario {
    /// All three, in the study's order.
    pub const ALL: [Scenario; 3] = [
        Scenario::Nominal,
        Scenario::ReducedTime,
        Scenario::ReducedFuel,
    ];

    /// Short name used on the command line and in tables: `nominal`, `time`, `fuel`.
    pub fn name(self) -> &'static str {
        match self {
            Scenario::Nominal => "nominal",
            Scenario::ReducedTime => "time",
            Scenario::ReducedFuel => "fuel",
        }
    }

    /// The Δv budget and duration of this scenario.
    pub fn mission(self) -> Mission {
        match self {
            Scenario::Nominal => Mission {
                dv_max_km_s: 3.0,
                duration_s: 7.0 * DAY_S,
            },
            Scenario::ReducedTime => Mission {
                dv_max_km_s: 3.0,
                duration_s: 3.0 * DAY_S,
            },
            Scenario::ReducedFuel => Mission {
                dv_max_km_s: 1.0,
                duration_s: 7.0 * DAY_S,
            },
        }
    }

    /// Parse `nominal` / `time` / `fuel` (also `reduced-time`, `reduced-fuel`).
    ///
    /// # Errors
    /// [`Error::UnknownName`] for anything else.
    pub fn parse(s: &str) -> Result<Self> {
        match s.trim() {
            "nominal" => Ok(Scenario::Nominal),
            "time" | "reduced-time" => Ok(Scenario::ReducedTime),
            "fuel" | "reduced-fuel" => Ok(Scenario::ReducedFuel),
            other => Err(Error::UnknownName {
                kind: "scenario",
                name: other.to_string(),
                expected: "nominal, time, fuel".into(),
            }),
        }
    }
}

/// A mission's resources: tank capacity and duration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Mission {
    /// Tank capacity (refillable), km/s.
    pub dv_max_km_s: f64,
    /// Mission duration, s.
    pub duration_s: f64,
}

/// Domain randomisation of spec §5.7: at every reset, dv_max ~ U[lo, hi], then duration ~ U[lo, hi].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Randomization {
    /// Range of the tank capacity, km/s.
    pub dv_max_km_s: [f64; 2],
    /// Range of the mission duration, days.
    pub duration_days: [f64; 2],
}

impl Default for Randomization {
    fn default() -> Self {
        Randomization {
            dv_max_km_s: [1.0, 3.5],
            duration_days: [1.0, 7.0],
        }
    }
}

/// All environment constants of spec §6 plus the mission setting. Defaults are the spec's.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EnvConfig {
    /// Number of debris objects N (the observation has 14 + 12·(N+1) floats).
    pub n_debris: usize,
    /// Mission preset used when no override is given.
    pub scenario: Scenario,
    /// Override of the scenario's tank capacity, km/s.
    pub dv_max_km_s: Option<f64>,
    /// Override of the scenario's duration, days.
    pub duration_days: Option<f64>,
    /// Draw dv_max and duration at every reset (spec §5.7) instead of using the scenario.
    pub randomize: bool,
    /// Ranges of the domain randomisation.
    pub randomization: Randomization,
    /// Gravitational parameter, km³/s².
    pub mu_km3_s2: f64,
    /// Equatorial radius, km.
    pub re_km: f64,
    /// Refuelling station altitude, km.
    pub station_altitude_km: f64,
    /// Station inclination, deg.
    pub station_inclination_deg: f64,
    /// Station RAAN, deg.
    pub station_raan_deg: f64,
    /// Station argument of latitude at t = 0, deg.
    pub station_u0_deg: f64,
    /// Debris altitude range, km.
    pub debris_altitude_km: [f64; 2],
    /// Debris inclination range, deg.
    pub debris_inclination_deg: [f64; 2],
    /// Debris RAAN half-width around the station's RAAN, deg.
    pub debris_raan_half_width_deg: f64,
    /// Phasing offsets Δh below and above the target, km.
    pub coe_offsets_km: Vec<f64>,
    /// The "natural" co-elliptic point as a fraction of the radius gap.
    pub coe_fraction: f64,
    /// Allowed phasing-orbit altitudes for the fixed offsets, km.
    pub phase_band_km: [f64; 2],
    /// Δv–time exchange rate κ, m/s per hour.
    pub kappa_m_s_per_h: f64,
    /// |r_p − r_t| below this is no drift orbit, km.
    pub min_drift_offset_km: f64,
    /// Along-track stand-off after leg 2, km.
    pub stand_off_km: f64,
    /// Safety-ellipse semi-major axis A_se, km.
    pub se_semi_major_km: f64,
    /// Safety-ellipse aspect ratio (stored as data, enters neither Δv nor Δt; spec §4.6).
    pub se_aspect: f64,
    /// Terminal phase length in target periods.
    pub n_term_orbits: f64,
    /// Docked time to refill, hours.
    pub refuel_dwell_h: f64,
    /// Reward per debris visit.
    pub reward_visit: f64,
    /// Reward per refuelling trip.
    pub reward_refuel: f64,
    /// Mask debris whose visit would leave less Δv than the return lower bound (spec §5.2).
    pub reserve_return: bool,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            n_debris: 50,
            scenario: Scenario::Nominal,
            dv_max_km_s: None,
            duration_days: None,
            randomize: false,
            randomization: Randomization::default(),
            mu_km3_s2: MU_KM3_S2,
            re_km: RE_KM,
            station_altitude_km: 700.0,
            station_inclination_deg: 96.0,
            station_raan_deg: 0.0,
            station_u0_deg: 0.0,
            debris_altitude_km: [700.0, 800.0],
            debris_inclination_deg: [94.0, 98.0],
            debris_raan_half_width_deg: 0.5,
            coe_offsets_km: vec![5.0, 10.0, 20.0, 30.0, 50.0, 75.0, 100.0],
            coe_fraction: 0.75,
            phase_band_km: [650.0, 850.0],
            kappa_m_s_per_h: 40.0,
            min_drift_offset_km: 1.0,
            stand_off_km: 1.0,
            se_semi_major_km: 1.0,
            se_aspect: 3.0,
            n_term_orbits: 0.75,
            refuel_dwell_h: 12.0,
            reward_visit: 1.0,
            reward_refuel: -0.5,
            reserve_return: false,
        }
    }
}

/// Altitudes the transfer model holds for (km): above the sensible atmosphere (orbits below
/// ~160 km decay within days) and inside the near-circular low-Earth-orbit regime (LEO ends at
/// 2,000 km) that the drift and Hohmann formulas assume. Field CSVs and every altitude setting
/// are checked against it.
pub const ALTITUDE_DOMAIN_KM: [f64; 2] = [160.0, 2000.0];

/// Largest Δv budget accepted (km/s): well above any LEO servicer (the study's is 3 km/s) and
/// small enough that budgets stay meaningful in single precision observations.
pub const DV_MAX_LIMIT_KM_S: f64 = 20.0;

/// Longest mission accepted (days): one year.
pub const DURATION_LIMIT_DAYS: f64 = 365.0;

/// `v` in `[lo, hi]` and finite, else an error naming `field`, the value and the domain.
fn within(field: &str, v: f64, lo: f64, hi: f64, what: &str) -> Result<()> {
    if v.is_finite() && (lo..=hi).contains(&v) {
        Ok(())
    } else {
        Err(Error::config(
            field,
            format!("{v} is outside [{lo}, {hi}] ({what})"),
        ))
    }
}

fn positive(field: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::config(
            field,
            format!("must be a positive number, got {v}"),
        ))
    }
}

fn range(field: &str, r: [f64; 2], must_be_positive: bool) -> Result<()> {
    if !(r[0].is_finite() && r[1].is_finite()) || r[0] > r[1] {
        return Err(Error::config(
            field,
            format!("must be [lo, hi] with lo <= hi, got {r:?}"),
        ));
    }
    if must_be_positive && r[0] <= 0.0 {
        return Err(Error::config(
            field,
            format!("lower bound must be positive, got {}", r[0]),
        ));
    }
    Ok(())
}

/// The configurations the env's tests sweep: the three scenarios, domain randomisation, and
/// reduced fuel with the return reserve in the mask.
#[cfg(test)]
pub(crate) fn every_variant() -> Vec<EnvConfig> {
    let mut cfgs: Vec<EnvConfig> = Scenario::ALL.map(EnvConfig::for_scenario).into();
    cfgs.push(EnvConfig {
        randomize: true,
        ..Default::default()
    });
    cfgs.push(EnvConfig {
        reserve_return: true,
        scenario: Scenario::ReducedFuel,
        ..Default::default()
    });
    cfgs
}

impl EnvConfig {
    /// The default constants with the mission of `scenario`.
    pub fn for_scenario(scenario: Scenario) -> Self {
        EnvConfig {
            scenario,
            ..Default::default()
        }
    }

    /// The mission used when not randomising: the scenario with any overrides applied.
    pub fn mission(&self) -> Mission {
        let m = self.scenario.mission();
        Mission {
            dv_max_km_s: self.dv_max_km_s.unwrap_or(m.dv_max_km_s),
            duration_s: self.duration_days.map_or(m.duration_s, |d| d * DAY_S),
        }
    }

    /// Observation length for this debris count: 14 + 12·(N+1).
    pub fn obs_size(&self) -> usize {
        crate::env::obs_size(self.n_debris)
    }

    /// Check every field; `prefix` is prepended to field names in errors (e.g. `env.`).
    ///
    /// # Errors
    /// [`Error::Config`] naming the first offending field.
    pub fn validate(&self, prefix: &str) -> Result<()> {
        let f = |name: &str| format!("{prefix}{name}");
        if self.n_debris == 0 {
            return Err(Error::config(f("n_debris"), "must be at least 1"));
        }
        if self.n_debris > 4096 {
            return Err(Error::config(f("n_debris"), "must be at most 4096"));
        }
        let dv_what = "Δv budget in km/s";
        let days_what = "mission duration in days";
        if let Some(v) = self.dv_max_km_s {
            positive(&f("dv_max_km_s"), v)?;
            within(&f("dv_max_km_s"), v, 0.0, DV_MAX_LIMIT_KM_S, dv_what)?;
        }
        if let Some(v) = self.duration_days {
            positive(&f("duration_days"), v)?;
            within(&f("duration_days"), v, 0.0, DURATION_LIMIT_DAYS, days_what)?;
        }
        let r = self.randomization;
        range(&f("randomization.dv_max_km_s"), r.dv_max_km_s, true)?;
        within(
            &f("randomization.dv_max_km_s"),
            r.dv_max_km_s[1],
            0.0,
            DV_MAX_LIMIT_KM_S,
            dv_what,
        )?;
        range(&f("randomization.duration_days"), r.duration_days, true)?;
        within(
            &f("randomization.duration_days"),
            r.duration_days[1],
            0.0,
            DURATION_LIMIT_DAYS,
            days_what,
        )?;
        positive(&f("mu_km3_s2"), self.mu_km3_s2)?;
        positive(&f("re_km"), self.re_km)?;
        let [alt_lo, alt_hi] = ALTITUDE_DOMAIN_KM;
        let alt_what = "altitude in km the near-circular LEO transfer model holds for";
        within(
            &f("station_altitude_km"),
            self.station_altitude_km,
            alt_lo,
            alt_hi,
            alt_what,
        )?;
        range(&f("debris_altitude_km"), self.debris_altitude_km, false)?;
        for v in self.debris_altitude_km {
            within(&f("debris_altitude_km"), v, alt_lo, alt_hi, alt_what)?;
        }
        range(
            &f("debris_inclination_deg"),
            self.debris_inclination_deg,
            false,
        )?;
        for v in self.debris_inclination_deg {
            within(
                &f("debris_inclination_deg"),
                v,
                0.0,
                180.0,
                "inclination in degrees",
            )?;
        }
        within(
            &f("station_inclination_deg"),
            self.station_inclination_deg,
            0.0,
            180.0,
            "inclination in degrees",
        )?;
        if !(self.station_raan_deg.is_finite() && self.station_u0_deg.is_finite()) {
            return Err(Error::config(
                f("station_raan_deg"),
                "station angles must be finite",
            ));
        }
        if !(self.debris_raan_half_width_deg >= 0.0 && self.debris_raan_half_width_deg.is_finite())
        {
            return Err(Error::config(
                f("debris_raan_half_width_deg"),
                "must be >= 0",
            ));
        }
        if self
            .coe_offsets_km
            .iter()
            .any(|&o| !(o.is_finite() && o > 0.0))
        {
            return Err(Error::config(
                f("coe_offsets_km"),
                "every offset must be positive",
            ));
        }
        if !(0.0..=1.0).contains(&self.coe_fraction) {
            return Err(Error::config(f("coe_fraction"), "must lie in [0, 1]"));
        }
        range(&f("phase_band_km"), self.phase_band_km, false)?;
        if !(self.kappa_m_s_per_h >= 0.0 && self.kappa_m_s_per_h.is_finite()) {
            return Err(Error::config(f("kappa_m_s_per_h"), "must be >= 0"));
        }
        positive(&f("min_drift_offset_km"), self.min_drift_offset_km)?;
        if self.stand_off_km.is_nan() || self.stand_off_km < 0.0 {
            return Err(Error::config(f("stand_off_km"), "must be >= 0"));
        }
        if self.se_semi_major_km.is_nan() || self.se_semi_major_km < 0.0 {
            return Err(Error::config(f("se_semi_major_km"), "must be >= 0"));
        }
        if self.n_term_orbits.is_nan() || self.n_term_orbits < 0.0 {
            return Err(Error::config(f("n_term_orbits"), "must be >= 0"));
        }
        if self.refuel_dwell_h.is_nan() || self.refuel_dwell_h < 0.0 {
            return Err(Error::config(f("refuel_dwell_h"), "must be >= 0"));
        }
        if !self.reward_visit.is_finite() || !self.reward_refuel.is_finite() {
            return Err(Error::config(f("reward_visit"), "rewards must be finite"));
        }
        Ok(())
    }

    /// The station's orbit.
    pub fn station_orbit(&self) -> CircularOrbit {
        CircularOrbit {
            r_km: self.re_km + self.station_altitude_km,
            inc_rad: self.station_inclination_deg * DEG,
            raan_rad: self.station_raan_deg * DEG,
            u0_rad: self.station_u0_deg * DEG,
        }
    }

    /// Convert to internal units.
    pub fn physics(&self) -> Physics {
        let mut cand = self.coe_offsets_km.iter().map(|&o| -o).collect::<Vec<_>>();
        cand.extend(self.coe_offsets_km.iter().copied());
        Physics {
            mu: self.mu_km3_s2,
            re: self.re_km,
            n_debris: self.n_debris,
            station: self.station_orbit(),
            offsets_km: cand,
            coe_fraction: self.coe_fraction,
            band_lo_km: self.re_km + self.phase_band_km[0],
            band_hi_km: self.re_km + self.phase_band_km[1],
            kappa: self.kappa_m_s_per_h / 1000.0 / HOUR_S,
            min_drift_offset_km: self.min_drift_offset_km,
            stand_off_km: self.stand_off_km,
            se_semi_major_km: self.se_semi_major_km,
            n_term_orbits: self.n_term_orbits,
            refuel_dwell_s: self.refuel_dwell_h * HOUR_S,
            reward_visit: self.reward_visit,
            reward_refuel: self.reward_refuel,
            reserve_return: self.reserve_return,
        }
    }
}

/// [`EnvConfig`]'s constants in internal units (km, s, rad, km/s).
#[derive(Clone, Debug, PartialEq)]
pub struct Physics {
    /// μ, km³/s².
    pub mu: f64,
    /// R_E, km.
    pub re: f64,
    /// Number of debris.
    pub n_debris: usize,
    /// Station orbit.
    pub station: CircularOrbit,
    /// Signed fixed offsets in the normative order: first −Δh for each Δh, then +Δh.
    pub offsets_km: Vec<f64>,
    /// Natural co-elliptic fraction.
    pub coe_fraction: f64,
    /// Lowest allowed phasing radius, km.
    pub band_lo_km: f64,
    /// Highest allowed phasing radius, km.
    pub band_hi_km: f64,
    /// κ, km/s per s.
    pub kappa: f64,
    /// Minimum drift offset, km.
    pub min_drift_offset_km: f64,
    /// Stand-off, km.
    pub stand_off_km: f64,
    /// Safety ellipse semi-major axis, km.
    pub se_semi_major_km: f64,
    /// Terminal phase in target periods.
    pub n_term_orbits: f64,
    /// Refuel dwell, s.
    pub refuel_dwell_s: f64,
    /// Reward per visit.
    pub reward_visit: f64,
    /// Reward per refuel.
    pub reward_refuel: f64,
    /// Reserve-return masking.
    pub reserve_return: bool,
}

impl Physics {
    /// The reward of valid action `a` on a field of `n_debris` debris: a visit's, or a
    /// refuel's (the station, `a == n_debris`).
    pub fn action_reward(&self, a: usize, n_debris: usize) -> f64 {
        if a < n_debris {
            self.reward_visit
        } else {
            self.reward_refuel
        }
    }

    /// Number of phasing candidates per target and mode: 2 + 2·(number of offsets).
    pub fn n_candidates(&self) -> usize {
        2 + self.offsets_km.len()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_spec_constants() {
        let c = EnvConfig::default();
        c.validate("").unwrap();
        let p = c.physics();
        assert_eq!(p.n_candidates(), 16);
        assert!((p.kappa - 1.1111e-5).abs() < 1e-9);
        assert_eq!(p.refuel_dwell_s, 43_200.0);
        assert_eq!(
            c.mission(),
            Mission {
                dv_max_km_s: 3.0,
                duration_s: 7.0 * DAY_S
            }
        );
        assert_eq!(Scenario::ReducedTime.mission().duration_s, 3.0 * DAY_S);
        assert_eq!(Scenario::ReducedFuel.mission().dv_max_km_s, 1.0);
    }

    #[test]
    fn bad_values_name_their_field() {
        let bad = |c: EnvConfig, field: &str| {
            let e = c.validate("env.").unwrap_err().to_string();
            assert!(e.contains(field), "{e} should name {field}");
        };
        bad(
            EnvConfig {
                n_debris: 0,
                ..Default::default()
            },
            "env.n_debris",
        );
        bad(
            EnvConfig {
                dv_max_km_s: Some(0.0),
                ..Default::default()
            },
            "env.dv_max_km_s",
        );
        bad(
            EnvConfig {
                dv_max_km_s: Some(-1.0),
                ..Default::default()
            },
            "env.dv_max_km_s",
        );
        bad(
            EnvConfig {
                duration_days: Some(0.0),
                ..Default::default()
            },
            "env.duration_days",
        );
        bad(
            EnvConfig {
                randomization: Randomization {
                    dv_max_km_s: [2.0, 1.0],
                    ..Default::default()
                },
                ..Default::default()
            },
            "env.randomization.dv_max_km_s",
        );
    }

    #[test]
    fn toml_unknown_key_is_rejected_and_missing_keys_default() {
        let c: EnvConfig = toml::from_str("scenario = \"fuel\"\nn_debris = 20\n").unwrap();
        assert_eq!(c.n_debris, 20);
        assert_eq!(c.mission().dv_max_km_s, 1.0);
        let e = toml::from_str::<EnvConfig>("n_debriss = 20\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("n_debriss"), "{e}");
    }
}
