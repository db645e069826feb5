//! An observation layout beside the spec's: [`ObsLayout::Lookahead`] widens every object row
//! of spec §5.5 with [`N_LOOKAHEAD`] features of the state its action leads to.
//!
//! The spec's row of object k says what going to k costs now; it cannot say what k leaves
//! reachable, which is what a search weighs and a policy reading one row at a time has to
//! guess (a cheap debris in an empty corner of the phase space is a trap). The four features
//! of valid action k are read off the state after it, exactly as the spec's f4 + f5 (greedy-
//! ratio's cost) read the state now:
//!
//! | f | feature |
//! |---|---|
//! | 12 | debris valid after k / N (how many stay reachable) |
//! | 13–15 | the three least greedy-ratio costs (Δv / Δv left + Δt / t left) of the debris valid after k, ascending, each clipped to [0, 2]; 2 where fewer are valid |
//!
//! An invalid action's (a visited debris included) are `[0, 2, 2, 2]`. They are single-transfer
//! costs of one successor state per action, the env's own transfer rule (through a
//! [`Replay`](crate::env::Replay)), not a search over plans: N + 1 successors × N transfers a step.
//! Which layout a network reads is part of its architecture; the env's own
//! [`observation`](AdrEnv::observation) stays the spec's.

use serde::{Deserialize, Serialize};

use crate::env::{AdrEnv, N_CHASER, N_GLOBAL, N_PER_OBJECT};
use crate::error::{Error, Result};

/// Features added to each object row by [`ObsLayout::Lookahead`].
pub const N_LOOKAHEAD: usize = 4;
/// A clipped greedy-ratio cost's ceiling, also the value of a missing one.
const COST_CAP: f64 = 2.0;
/// The features of an action that is not valid.
const INVALID: [f32; N_LOOKAHEAD] = [0.0, COST_CAP as f32, COST_CAP as f32, COST_CAP as f32];

/// Which observation a network reads (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObsLayout {
    /// Spec §5.5: 14 + 12·(N+1) features (626 for N = 50).
    #[default]
    Spec,
    /// The spec's rows widened to 16 features: 14 + 16·(N+1) (830 for N = 50).
    Lookahead,
}

impl ObsLayout {
    /// Both layouts.
    pub const ALL: [ObsLayout; 2] = [ObsLayout::Spec, ObsLayout::Lookahead];

    /// Features per object row.
    pub const fn row_width(self) -> usize {
        match self {
            ObsLayout::Spec => N_PER_OBJECT,
            ObsLayout::Lookahead => N_PER_OBJECT + N_LOOKAHEAD,
        }
    }

    /// Observation length for `n_debris` debris.
    pub const fn obs_size(self, n_debris: usize) -> usize {
        N_GLOBAL + N_CHASER + self.row_width() * (n_debris + 1)
    }

    /// The number of objects (debris and station) of an observation of `len` features, if
    /// `len` fits this layout.
    pub fn objects(self, len: usize) -> Option<usize> {
        let body = len.checked_sub(N_GLOBAL + N_CHASER)?;
        (body > 0 && body % self.row_width() == 0).then(|| body / self.row_width())
    }

    /// The layout whose rows are `width` features wide.
    pub fn of_row_width(width: usize) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.row_width() == width)
    }

    /// The name written in configs and checkpoints.
    pub fn name(self) -> &'static str {
        match self {
            ObsLayout::Spec => "spec",
            ObsLayout::Lookahead => "lookahead",
        }
    }

    /// Parse a [`name`](Self::name).
    ///
    /// # Errors
    /// [`Error::UnknownName`] for anything else.
    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|l| l.name() == s.trim())
            .ok_or_else(|| Error::UnknownName {
                kind: "observation layout",
                name: s.trim().to_string(),
                expected: Self::ALL.map(Self::name).join(", "),
            })
    }
}

impl AdrEnv {
    /// The observation length of `layout` for this env.
    pub fn obs_size_as(&self, layout: ObsLayout) -> usize {
        layout.obs_size(self.n_debris())
    }

    /// Write the observation in `layout` into `out` ([`write_observation`](Self::write_observation)
    /// for [`ObsLayout::Spec`]).
    ///
    /// # Panics
    /// If `out.len() != layout.obs_size(N)`.
    pub fn write_observation_as(&self, layout: ObsLayout, out: &mut [f32]) {
        let n = self.n_debris();
        assert_eq!(out.len(), layout.obs_size(n), "observation buffer length");
        if layout == ObsLayout::Spec {
            self.write_observation(out);
            return;
        }
        let head = N_GLOBAL + N_CHASER;
        let w = layout.row_width();
        self.write_observation(&mut out[..ObsLayout::Spec.obs_size(n)]);
        let base = self.replay();
        let mut next = base.clone();
        // widen the rows last first: row k moves right, onto rows already moved or its own
        for k in (0..=n).rev() {
            let from = head + N_PER_OBJECT * k;
            out.copy_within(from..from + N_PER_OBJECT, head + w * k);
            let extra = &mut out[head + w * k + N_PER_OBJECT..head + w * (k + 1)];
            extra.copy_from_slice(&if self.action_masks()[k] {
                // only a valid action's successor is stepped, from a fresh copy of the state
                next.clone_from(&base);
                successor_features(&mut next, k)
            } else {
                INVALID
            });
        }
    }

    /// The observation in `layout` as a new vector.
    pub fn observation_as(&self, layout: ObsLayout) -> Vec<f32> {
        let mut v = vec![0.0; self.obs_size_as(layout)];
        self.write_observation_as(layout, &mut v);
        v
    }
}

/// The lookahead features of the valid action `a` from `r`'s state (`r` is left in the state
/// after it).
fn successor_features(r: &mut crate::env::Replay<'_>, a: usize) -> [f32; N_LOOKAHEAD] {
    if r.step(a).is_none() {
        return INVALID;
    }
    let n = r.n_debris();
    let mut least = [COST_CAP; N_LOOKAHEAD - 1];
    let mut count = 0usize;
    for j in (0..n).filter(|&j| !r.visited(j)) {
        let Some(c) = r.ratio_cost(j) else { continue };
        count += 1;
        // insert into the ascending three
        let mut c = c.clamp(0.0, COST_CAP);
        for l in least.iter_mut() {
            if c < *l {
                std::mem::swap(&mut c, l);
            }
        }
    }
    [
        count as f32 / n as f32,
        least[0] as f32,
        least[1] as f32,
        least[2] as f32,
    ]
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// The lookahead row of every action, against an independent reading: the env itself
    /// stepped to that action's successor, its mask and its spec observation's f4 + f5 (the
    /// same ratio costs), counted and sorted by hand; the spec part equal to the spec
    /// observation. Random states of every env variant (the three scenarios, domain
    /// randomisation, the return reserve).
    #[test]
    fn lookahead_rows_are_the_successors_observations() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let cfgs = crate::env::config::every_variant();
        let (head, w) = (N_GLOBAL + N_CHASER, ObsLayout::Lookahead.row_width());
        let mut checked = [0usize; 2];
        for (c, cfg) in cfgs.into_iter().enumerate() {
            let mut env = AdrEnv::new(cfg, 40 + c as u64).unwrap();
            let n = env.n_debris();
            for _ in 0..12 {
                if env.is_done() {
                    break;
                }
                let spec = env.observation();
                let obs = env.observation_as(ObsLayout::Lookahead);
                assert_eq!(obs.len(), 14 + 16 * (n + 1));
                assert_eq!(obs[..head], spec[..head]);
                for k in 0..=n {
                    let row = &obs[head + w * k..head + w * (k + 1)];
                    assert_eq!(
                        row[..N_PER_OBJECT],
                        spec[head + 12 * k..head + 12 * (k + 1)]
                    );
                    let want = if env.action_masks()[k] {
                        checked[0] += 1;
                        let mut s = env.clone();
                        s.step(k);
                        // f4 + f5 of the successor's observation, unclipped
                        let mut costs: Vec<f64> = (0..n)
                            .filter(|&j| s.action_masks()[j])
                            .map(|j| {
                                let tr = s.transfers()[j];
                                tr.dv_km_s / s.dv_rem_km_s().max(1e-6)
                                    + tr.dt_s / s.t_rem_s().max(1.0)
                            })
                            .collect();
                        costs.sort_by(f64::total_cmp);
                        let cost = |i: usize| costs.get(i).map_or(2.0, |&c| c.clamp(0.0, 2.0));
                        [
                            costs.len() as f32 / n as f32,
                            cost(0) as f32,
                            cost(1) as f32,
                            cost(2) as f32,
                        ]
                    } else {
                        checked[1] += 1;
                        [0.0, 2.0, 2.0, 2.0]
                    };
                    assert_eq!(row[N_PER_OBJECT..], want, "action {k}");
                }
                let valid: Vec<usize> = (0..=n).filter(|&a| env.action_masks()[a]).collect();
                env.step(valid[rng.random_range(0..valid.len())]);
            }
        }
        assert!(checked[0] > 200 && checked[1] > 50, "{checked:?}");
    }

    /// Names and row widths map back to their layouts, and they agree with serde's names.
    #[test]
    fn layouts_parse_by_name_and_width() {
        for l in ObsLayout::ALL {
            assert_eq!(ObsLayout::parse(l.name()).unwrap(), l);
            assert_eq!(ObsLayout::of_row_width(l.row_width()), Some(l));
            assert_eq!(
                serde_json::to_string(&l).unwrap(),
                format!("\"{}\"", l.name())
            );
        }
        assert_eq!(ObsLayout::of_row_width(13), None);
        let e = ObsLayout::parse("wide").unwrap_err().to_string();
        assert!(e.contains("wide") && e.contains("spec, lookahead"), "{e}");
    }

    #[test]
    fn layout_sizes() {
        assert_eq!(ObsLayout::Spec.obs_size(50), 626);
        assert_eq!(ObsLayout::Lookahead.obs_size(50), 830);
        assert_eq!(ObsLayout::Lookahead.objects(830), Some(51));
        assert_eq!(ObsLayout::Spec.objects(14 + 16 * 52), None);
        assert_eq!(ObsLayout::Spec.objects(14), None);
    }
}
