//! Debris fields: sampling (spec §3), the per-case seed rule, and CSV I/O in the
//! format of `itest_seed1000_field.csv` (altitude km, inclination deg, RAAN deg, u₀ deg).

use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::env::config::{ALTITUDE_DOMAIN_KM, EnvConfig};
use crate::error::{Error, Result};
use crate::orbit::{CircularOrbit, DEG, TWO_PI};

/// The debris of one episode, each on a circular orbit with its phase at t = 0.
#[derive(Clone, Debug, PartialEq)]
pub struct DebrisField {
    /// The debris orbits, index k = action k.
    pub debris: Vec<CircularOrbit>,
}

/// The seed of test case `k` under base seed `base`: `base + k` (wrapping).
///
/// Every planner of an evaluation sees the field `DebrisField::sample(&mut ChaCha8Rng::seed_from_u64(case_seed(base, k)), cfg)`
/// for case k, so the same `--seed` gives the same fields on every machine.
pub fn case_seed(base: u64, k: u64) -> u64 {
    base.wrapping_add(k)
}

impl DebrisField {
    /// Draw a field: the N altitudes, then the N inclinations, the N RAANs, the N u₀ (spec §3 order).
    pub fn sample<R: Rng + ?Sized>(rng: &mut R, cfg: &EnvConfig) -> Self {
        let n = cfg.n_debris;
        let uni = |rng: &mut R, lo: f64, hi: f64| {
            if hi > lo {
                rng.random_range(lo..hi)
            } else {
                lo
            }
        };
        let alt: Vec<f64> = (0..n)
            .map(|_| uni(rng, cfg.debris_altitude_km[0], cfg.debris_altitude_km[1]))
            .collect();
        let inc: Vec<f64> = (0..n)
            .map(|_| {
                uni(
                    rng,
                    cfg.debris_inclination_deg[0],
                    cfg.debris_inclination_deg[1],
                ) * DEG
            })
            .collect();
        let w = cfg.debris_raan_half_width_deg;
        let raan: Vec<f64> = (0..n)
            .map(|_| (cfg.station_raan_deg + uni(rng, -w, w)) * DEG)
            .collect();
        let u0: Vec<f64> = (0..n).map(|_| uni(rng, 0.0, TWO_PI)).collect();
        DebrisField {
            debris: (0..n)
                .map(|k| CircularOrbit {
                    r_km: cfg.re_km + alt[k],
                    inc_rad: inc[k],
                    raan_rad: raan[k],
                    u0_rad: u0[k],
                })
                .collect(),
        }
    }

    /// The field of seed `seed` (see [`case_seed`]).
    pub fn from_seed(seed: u64, cfg: &EnvConfig) -> Self {
        Self::sample(&mut ChaCha8Rng::seed_from_u64(seed), cfg)
    }

    /// Number of debris.
    pub fn len(&self) -> usize {
        self.debris.len()
    }

    /// True if the field has no debris.
    pub fn is_empty(&self) -> bool {
        self.debris.is_empty()
    }

    /// Parse CSV text with header `index,altitude_km,inclination_deg,raan_deg,u0_deg`.
    ///
    /// The `index` column is optional; when present it must hold 0..N−1, each once, and row k
    /// of the field is the row whose index is k (file order otherwise). Values must be finite,
    /// altitudes inside [`ALTITUDE_DOMAIN_KM`] (the transfer model's near-circular LEO regime)
    /// and inclinations in [0°, 180°]. `re_km` converts altitude to radius.
    ///
    /// # Errors
    /// [`Error::FieldCsv`] naming the 1-based line and the column of the first bad value, a
    /// duplicate or missing index, or an empty field.
    pub fn from_csv_str(text: &str, path: &Path, re_km: f64) -> Result<Self> {
        let err = |line: usize, message: String| Error::FieldCsv {
            path: path.to_path_buf(),
            line,
            message,
        };
        let mut rdr = csv::ReaderBuilder::new()
            .trim(csv::Trim::All)
            .from_reader(text.as_bytes());
        let headers = rdr.headers().map_err(|e| err(1, e.to_string()))?.clone();
        let col = |name: &str| headers.iter().position(|h| h == name);
        let need = FIELD_COLUMNS;
        let mut idx = [0usize; 4];
        for (i, name) in need.iter().enumerate() {
            idx[i] = col(name).ok_or_else(|| {
                err(
                    1,
                    format!(
                        "missing column `{name}` (header must name {})",
                        need.join(",")
                    ),
                )
            })?;
        }
        let index_col = col("index");
        // (index, line, orbit)
        let mut rows: Vec<(Option<usize>, usize, CircularOrbit)> = Vec::new();
        for rec in rdr.records() {
            let rec = rec.map_err(|e| {
                let line = e.position().map_or(0, |p| p.line() as usize);
                err(line, e.to_string())
            })?;
            let line = rec.position().map_or(0, |p| p.line() as usize);
            let mut v = [0.0f64; 4];
            for (i, &c) in idx.iter().enumerate() {
                let s = rec
                    .get(c)
                    .ok_or_else(|| err(line, format!("column `{}`: missing value", need[i])))?;
                v[i] = s
                    .parse::<f64>()
                    .map_err(|_| err(line, format!("column `{}`: not a number: {s:?}", need[i])))?;
            }
            let orbit = checked_orbit(v, re_km).map_err(|m| err(line, m))?;
            let index = match index_col {
                None => None,
                Some(c) => {
                    let s = rec.get(c).unwrap_or("");
                    Some(s.parse::<usize>().map_err(|_| {
                        err(
                            line,
                            format!("column `index`: not a row index (0, 1, …): {s:?}"),
                        )
                    })?)
                }
            };
            rows.push((index, line, orbit));
        }
        if rows.is_empty() {
            return Err(err(1, "the field has no debris rows".into()));
        }
        let n = rows.len();
        if index_col.is_none() {
            return Ok(DebrisField {
                debris: rows.into_iter().map(|r| r.2).collect(),
            });
        }
        let mut placed: Vec<Option<(usize, CircularOrbit)>> = vec![None; n];
        for (index, line, o) in rows {
            let k = index.expect("index column present");
            if k >= n {
                return Err(err(
                    line,
                    format!("column `index`: {k} is out of range: {n} rows need indices 0..{n}"),
                ));
            }
            if let Some((first, _)) = placed[k] {
                return Err(err(
                    line,
                    format!("column `index`: {k} appears twice (first on line {first})"),
                ));
            }
            placed[k] = Some((line, o));
        }
        // n rows, all in 0..n, none twice: every index is present
        Ok(DebrisField {
            debris: placed
                .into_iter()
                .map(|p| p.expect("a permutation").1)
                .collect(),
        })
    }

    /// A field from rows `[altitude_km, inclination_deg, raan_deg, u0_deg]` (row k = debris k),
    /// checked like a CSV's rows.
    ///
    /// # Errors
    /// [`Error::Config`] naming the row (`field[k]`) and column of the first bad value, or an
    /// empty field.
    pub fn from_rows(rows: &[[f64; 4]], re_km: f64) -> Result<Self> {
        if rows.is_empty() {
            return Err(Error::config("field", "the field has no debris rows"));
        }
        rows.iter()
            .enumerate()
            .map(|(k, &v)| {
                checked_orbit(v, re_km).map_err(|m| Error::config(format!("field[{k}]"), m))
            })
            .collect::<Result<Vec<_>>>()
            .map(|debris| DebrisField { debris })
    }

    /// Read a field CSV file.
    ///
    /// # Errors
    /// [`Error::Io`] if unreadable, [`Error::FieldCsv`] if malformed.
    pub fn read_csv(path: &Path, re_km: f64) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_csv_str(&text, path, re_km)
    }

    /// The rows `[altitude_km, inclination_deg, raan_deg, u0_deg]` of [`Self::from_rows`].
    pub fn to_rows(&self, re_km: f64) -> Vec<[f64; 4]> {
        self.debris
            .iter()
            .map(|o| {
                [
                    o.r_km - re_km,
                    o.inc_rad / DEG,
                    o.raan_rad / DEG,
                    o.u0_rad / DEG,
                ]
            })
            .collect()
    }

    /// CSV text of this field, 12 decimals, in the reference's format.
    pub fn to_csv_string(&self, re_km: f64) -> String {
        let mut s = format!("index,{}\n", FIELD_COLUMNS.join(","));
        for (k, [h, i, o, u]) in self.to_rows(re_km).into_iter().enumerate() {
            s.push_str(&format!("{k},{h:.12},{i:.12},{o:.12},{u:.12}\n"));
        }
        s
    }

    /// Write the field as CSV (atomically).
    ///
    /// # Errors
    /// [`Error::Io`].
    pub fn write_csv(&self, path: &Path, re_km: f64) -> Result<()> {
        crate::error::write_atomic(path, self.to_csv_string(re_km).as_bytes())
    }
}

/// Column names of a field row, in [`DebrisField::from_rows`] order.
pub const FIELD_COLUMNS: [&str; 4] = ["altitude_km", "inclination_deg", "raan_deg", "u0_deg"];

/// The orbit of a row `[altitude_km, inclination_deg, raan_deg, u0_deg]`: every value finite,
/// the altitude inside [`ALTITUDE_DOMAIN_KM`] (the near-circular LEO regime the transfer model
/// holds for) and the inclination in [0°, 180°]; else a message naming the column.
fn checked_orbit(v: [f64; 4], re_km: f64) -> std::result::Result<CircularOrbit, String> {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(format!("column `{}`: not finite", FIELD_COLUMNS[i]));
    }
    let [alt_lo, alt_hi] = ALTITUDE_DOMAIN_KM;
    if !(alt_lo..=alt_hi).contains(&v[0]) {
        return Err(format!(
            "column `altitude_km`: {} km is outside [{alt_lo}, {alt_hi}] km, the near-circular \
             LEO regime the transfer model holds for",
            v[0]
        ));
    }
    if !(0.0..=180.0).contains(&v[1]) {
        return Err(format!(
            "column `inclination_deg`: {}° is outside [0°, 180°]",
            v[1]
        ));
    }
    Ok(CircularOrbit {
        r_km: re_km + v[0],
        inc_rad: v[1] * DEG,
        raan_rad: v[2] * DEG,
        u0_rad: v[3] * DEG,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_and_bad_rows_are_named() {
        let cfg = EnvConfig::default();
        let f = DebrisField::from_seed(3, &cfg);
        let rows = f.to_rows(cfg.re_km);
        let g = DebrisField::from_rows(&rows, cfg.re_km).unwrap();
        for (a, b) in f.debris.iter().zip(&g.debris) {
            assert!((a.r_km - b.r_km).abs() < 1e-9 && (a.u0_rad - b.u0_rad).abs() < 1e-12);
        }
        let mut bad = rows.clone();
        bad[4][0] = 2500.0;
        let e = DebrisField::from_rows(&bad, cfg.re_km)
            .unwrap_err()
            .to_string();
        assert!(e.contains("field[4]") && e.contains("altitude_km"), "{e}");
        bad[4] = rows[4];
        bad[7][2] = f64::INFINITY;
        let e = DebrisField::from_rows(&bad, cfg.re_km)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("field[7]") && e.contains("raan_deg") && e.contains("not finite"),
            "{e}"
        );
        assert!(DebrisField::from_rows(&[], cfg.re_km).is_err());
    }

    #[test]
    fn sampled_fields_respect_the_ranges_and_are_seeded() {
        let cfg = EnvConfig::default();
        let f = DebrisField::from_seed(7, &cfg);
        assert_eq!(f.len(), 50);
        for o in &f.debris {
            let h = o.r_km - cfg.re_km;
            assert!((700.0..800.0).contains(&h));
            assert!((94.0 * DEG..98.0 * DEG).contains(&o.inc_rad));
            assert!(o.raan_rad.abs() <= 0.5 * DEG);
            assert!((0.0..TWO_PI).contains(&o.u0_rad));
        }
        assert_eq!(f, DebrisField::from_seed(7, &cfg));
        assert_ne!(f, DebrisField::from_seed(8, &cfg));
    }

    #[test]
    fn csv_round_trips_and_bad_lines_are_named() {
        let cfg = EnvConfig::default();
        let f = DebrisField::from_seed(3, &cfg);
        let text = f.to_csv_string(cfg.re_km);
        let g = DebrisField::from_csv_str(&text, Path::new("x.csv"), cfg.re_km).unwrap();
        for (a, b) in f.debris.iter().zip(&g.debris) {
            assert!((a.r_km - b.r_km).abs() < 1e-9 && (a.u0_rad - b.u0_rad).abs() < 1e-12);
        }
        let bad =
            "index,altitude_km,inclination_deg,raan_deg,u0_deg\n0,750,96,0,10\n1,760,abc,0,10\n";
        let e = DebrisField::from_csv_str(bad, Path::new("bad.csv"), cfg.re_km)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bad.csv") && e.contains("line 3") && e.contains("inclination_deg"),
            "{e}"
        );
        let short = "index,altitude_km,inclination_deg,raan_deg,u0_deg\n0,750,96\n";
        let e = DebrisField::from_csv_str(short, Path::new("s.csv"), cfg.re_km)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2"), "{e}");
        let nohdr = "a,b\n1,2\n";
        let e = DebrisField::from_csv_str(nohdr, Path::new("h.csv"), cfg.re_km)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 1") && e.contains("altitude_km"), "{e}");
        let empty = "index,altitude_km,inclination_deg,raan_deg,u0_deg\n";
        assert!(DebrisField::from_csv_str(empty, Path::new("e.csv"), cfg.re_km).is_err());
    }

    fn csv_err(body: &str) -> String {
        let text = format!("index,altitude_km,inclination_deg,raan_deg,u0_deg\n{body}");
        DebrisField::from_csv_str(&text, Path::new("f.csv"), 6378.137)
            .unwrap_err()
            .to_string()
    }

    #[test]
    fn unphysical_values_and_bad_indices_are_named_by_line_and_column() {
        for (body, want) in [
            ("0,750,96,0,10\n1,-100,96,0,10\n", ["line 3", "altitude_km"]),
            ("0,1e9,96,0,10\n", ["line 2", "altitude_km"]),
            ("0,750,200,0,10\n", ["line 2", "inclination_deg"]),
            ("0,750,-1,0,10\n", ["line 2", "inclination_deg"]),
            ("0,750,96,inf,10\n", ["line 2", "raan_deg"]),
            ("0,750,96,0,NaN\n", ["line 2", "u0_deg"]),
            (
                "0,750,96,0,10\n0,760,96,0,10\n",
                ["line 3", "appears twice"],
            ),
            ("0,750,96,0,10\n2,760,96,0,10\n", ["line 3", "out of range"]),
            ("-1,750,96,0,10\n", ["line 2", "index"]),
        ] {
            let e = csv_err(body);
            assert!(
                e.contains("f.csv") && want.iter().all(|w| e.contains(w)),
                "{body:?}: {e}"
            );
        }
    }

    #[test]
    fn rows_are_placed_by_their_index() {
        let text =
            "index,altitude_km,inclination_deg,raan_deg,u0_deg\n1,760,96,0,10\n0,750,95,0,20\n";
        let f = DebrisField::from_csv_str(text, Path::new("f.csv"), 6000.0).unwrap();
        assert_eq!(f.debris[0].r_km, 6750.0);
        assert_eq!(f.debris[1].r_km, 6760.0);
        // without the column, file order
        let text = "altitude_km,inclination_deg,raan_deg,u0_deg\n760,96,0,10\n750,95,0,20\n";
        let f = DebrisField::from_csv_str(text, Path::new("f.csv"), 6000.0).unwrap();
        assert_eq!(f.debris[0].r_km, 6760.0);
    }

    proptest::proptest! {
        /// Arbitrary bytes never panic the field reader: a field or an error.
        #[test]
        fn arbitrary_bytes_never_panic_the_csv_reader(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..400)) {
            let text = String::from_utf8_lossy(&bytes);
            let _ = DebrisField::from_csv_str(&text, Path::new("f.csv"), 6378.137);
            let with_header = format!("index,altitude_km,inclination_deg,raan_deg,u0_deg\n{text}");
            let _ = DebrisField::from_csv_str(&with_header, Path::new("f.csv"), 6378.137);
        }
    }
}
