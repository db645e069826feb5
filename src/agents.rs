//! The planner registry: turns a planner spec (`beam:width=64`, or a table of a
//! planners TOML file) into a concrete planner factory. This is the one place
//! that names every kind of planner; the evaluator itself does not.
//!
//! # Syntax
//!
//! `NAME[:KEY=VALUE[,KEY=VALUE...]]`; several planners are separated by commas,
//! and a comma-separated item of the form `KEY=VALUE` belongs to the planner
//! before it: `--planners greedy-ratio,beam:width=64,top_k=8,puct:sims=200,c=1.25`.
//! No character of it needs quoting in a POSIX shell. Unknown or ill-typed
//! parameters are errors that name the planner and the parameter. A planner
//! that needs a network takes a checkpoint: `policy=checkpoints/objectwise-randomized`.
//!
//! The label of a planner in tables is its name followed by its non-default
//! parameters in a fixed order (`beam:width=64`), so two configurations of one
//! planner are two rows. See [`PLANNERS`] for every planner and parameter.

use std::collections::HashMap;
use std::fmt::Display;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::Arc;

use crate::baselines::{Greedy, NaiveDv, RandomValid, Rollout, Score};
use crate::error::{Error, Result};
use crate::mcts::{Mcts, MctsConfig, RolloutPolicy};
use crate::planner::{FnFactory, NetSource, Planner, PlannerFactory};
use crate::search::{
    Backup, BaseSpec, Beam, BeamConfig, PolicyRollout, Puct, PuctConfig, RolloutConfig, RootRule,
};

/// Every planner name with its parameters (and their defaults), as `--help` and the README list them.
pub const PLANNERS: [(&str, &str); 14] = [
    (
        "greedy-ratio",
        "greedy by Δv/Δv_left + t/t_left, reserve-aware",
    ),
    ("greedy-dv", "greedy by Δv, reserve-aware"),
    ("greedy-time", "greedy by transfer time, reserve-aware"),
    (
        "greedy-dv-naive",
        "cheapest Δv; refuel only when nothing else is valid",
    ),
    ("random", "uniform valid action; seed=0"),
    ("rollout", "one-step lookahead over greedy-ratio; top_k=8"),
    (
        "mcts",
        "plain UCT; sims=200 (or --mcts-simulations), c=1.5, depth=15, rollout=uniform|greedy-ratio, minmax=false, reuse=false, seed=0",
    ),
    ("mcts-greedy", "mcts with rollout=greedy-ratio"),
    ("mcts-minmax", "mcts with minmax=true"),
    (
        "mcts-greedy-minmax",
        "mcts with rollout=greedy-ratio, minmax=true",
    ),
    (
        "beam",
        "beam search over partial plans; width=16, top_k=0 (all), dedup=true, base=greedy-ratio|greedy-dv|greedy-time, policy=CHECKPOINT (network completions instead of base), polish=0 (local search on the best plan: changed plans replayed), kick=3 (most actions a ruin-and-recreate kick removes), near=0 (that search tries only the near debris cheapest to reach; 0: all), refuel_pairs=false (it also tries a refuel then a debris near the station as one change), greedy_width=0 (a second beam over greedy-ratio of this width, greedy_top_k=8, whose best plan is a second start of that search, each start with half of polish), alt_starts=0 (more starts: the first beam's best plans with other first actions, up to this many; polish split equally over all starts), relink=0 (replayed plans of polish kept for path relinking: the local search from the best crossing of the two best polished starts; needs two starts), lag=0 (hours: that search gives up a replay that reaches one of the plan's own actions this much later than the plan did, a heuristic cut; 0: never), lag_poorer=false (with lag, only the lagging replays with no more Δv left than the plan had there), deadline=0 (seconds from the search's start by which that search stops, whatever of polish is left; the plans then depend on the machine's speed; 0: never), seed=0 (mixed into the episode's seed for that search's kicks: another seed, another local search), reuse=true (a child following its parent's completion takes the rest of it), replan=false (search afresh at every decision instead of following the plan found), temp=0.5 (visits: the temperature of its value-weighted policy for distill.target = \"improved\", a softmax over the first actions by the best plan its beams saw after each)",
    ),
    (
        "policy-rollout",
        "one-step lookahead completed by a base policy; policy=CHECKPOINT (default: greedy-ratio), top_k=0 (all)",
    ),
    (
        "puct",
        "AlphaZero-style search; policy=CHECKPOINT (default: uniform prior, greedy values), sims=100, c=1.25, lambda=0, backup=max|mean, root=puct|gumbel, considered=16, gumbel_scale=1, reuse=true, expand_root=false (every root action evaluated once first), batch=1, seed=0",
    ),
    ("gumbel", "puct with root=gumbel"),
];

/// One planner as written on the command line or in a planners file: a name and its parameters.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlannerSpec {
    /// Planner name.
    pub name: String,
    /// `KEY=VALUE` pairs, in the order given.
    pub params: Vec<(String, String)>,
}

impl PlannerSpec {
    /// A spec without parameters.
    pub fn named(name: &str) -> Self {
        PlannerSpec {
            name: name.to_string(),
            params: Vec::new(),
        }
    }
}

fn parse_pair(planner: &str, item: &str) -> Result<(String, String)> {
    let (k, v) = item.split_once('=').ok_or_else(|| {
        Error::config(
            format!("planner {planner}"),
            format!("`{item}` is not KEY=VALUE"),
        )
    })?;
    let k = k.trim();
    if k.is_empty() {
        return Err(Error::config(
            format!("planner {planner}"),
            format!("`{item}` has an empty parameter name"),
        ));
    }
    Ok((k.to_string(), v.trim().to_string()))
}

/// Parse planner specs written as one text each (`beam:width=4,top_k=4`, or several planners
/// in one comma list, as `--planners` takes them): every text is split at its commas, then read
/// as [`parse_planners`] reads the items.
///
/// # Errors
/// As [`parse_planners`].
pub fn parse_planner_texts<S: AsRef<str>>(texts: &[S]) -> Result<Vec<PlannerSpec>> {
    let items: Vec<&str> = texts.iter().flat_map(|t| t.as_ref().split(',')).collect();
    parse_planners(&items)
}

/// Parse planner items (already split at commas, as `--planners a,b` gives them) into specs.
///
/// # Errors
/// [`Error::Config`] for an empty name, a parameter before any planner, or an item that is not
/// `KEY=VALUE` where one is expected.
pub fn parse_planners<S: AsRef<str>>(items: &[S]) -> Result<Vec<PlannerSpec>> {
    let mut out: Vec<PlannerSpec> = Vec::new();
    for item in items {
        let item = item.as_ref().trim();
        if item.is_empty() {
            continue;
        }
        let eq = item.find('=');
        let colon = item.find(':');
        let is_param = match (eq, colon) {
            (Some(e), Some(c)) => e < c,
            (Some(_), None) => true,
            _ => false,
        };
        if is_param {
            let Some(last) = out.last_mut() else {
                return Err(Error::config(
                    "--planners",
                    format!("parameter `{item}` comes before any planner name"),
                ));
            };
            let p = parse_pair(&last.name, item)?;
            last.params.push(p);
            continue;
        }
        let (name, rest) = item.split_once(':').unwrap_or((item, ""));
        let name = name.trim();
        if name.is_empty() {
            return Err(Error::config(
                "--planners",
                format!("`{item}` has no planner name"),
            ));
        }
        let mut spec = PlannerSpec::named(name);
        if !rest.trim().is_empty() {
            spec.params.push(parse_pair(name, rest)?);
        }
        out.push(spec);
    }
    Ok(out)
}

/// Read a planners TOML file: an array of tables `[[planner]]`, each with `name` and the
/// planner's parameters as keys (`width = 64`, `policy = "checkpoints/objectwise-randomized"`).
///
/// # Errors
/// I/O, TOML syntax, or a table without a string `name`, each naming the file.
pub fn read_planners_file(path: &Path) -> Result<Vec<PlannerSpec>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    planners_from_toml(&text, path)
}

/// [`read_planners_file`] on text already read; `path` names it in errors.
///
/// # Errors
/// As [`read_planners_file`], without the I/O.
pub fn planners_from_toml(text: &str, path: &Path) -> Result<Vec<PlannerSpec>> {
    let bad = |m: String| Error::Toml {
        path: path.to_path_buf(),
        message: m,
    };
    let doc: toml::Table = text
        .parse()
        .map_err(|e: toml::de::Error| bad(e.to_string()))?;
    for k in doc.keys() {
        if k != "planner" {
            return Err(bad(format!(
                "unknown key `{k}`; expected [[planner]] tables"
            )));
        }
    }
    let Some(list) = doc.get("planner") else {
        return Err(bad("no [[planner]] tables".into()));
    };
    let list = list
        .as_array()
        .ok_or_else(|| bad("`planner` must be an array of tables ([[planner]])".into()))?;
    list.iter()
        .enumerate()
        .map(|(i, t)| {
            let t = t
                .as_table()
                .ok_or_else(|| bad(format!("planner #{}: not a table", i + 1)))?;
            let name = t
                .get("name")
                .and_then(|v| v.as_str())
                .ok_or_else(|| bad(format!("planner #{}: missing string `name`", i + 1)))?;
            let mut spec = PlannerSpec::named(name);
            for (k, v) in t {
                if k == "name" {
                    continue;
                }
                let s = match v {
                    toml::Value::String(s) => s.clone(),
                    toml::Value::Integer(x) => x.to_string(),
                    toml::Value::Float(x) => x.to_string(),
                    toml::Value::Boolean(x) => x.to_string(),
                    other => {
                        return Err(bad(format!(
                            "planner #{} ({name}): `{k}` must be a string, number or boolean, not {}",
                            i + 1,
                            other.type_str()
                        )));
                    }
                };
                spec.params.push((k.clone(), s));
            }
            Ok(spec)
        })
        .collect()
}

/// Typed access to a spec's parameters that records what was asked (for unknown-key errors)
/// and what differs from the defaults (for the label).
struct Params<'a> {
    spec: &'a PlannerSpec,
    known: Vec<&'static str>,
    label: Vec<String>,
}

impl<'a> Params<'a> {
    fn new(spec: &'a PlannerSpec) -> Result<Self> {
        for (i, (k, _)) in spec.params.iter().enumerate() {
            if spec.params[..i].iter().any(|(k2, _)| k2 == k) {
                return Err(Error::config(format!("{}.{k}", spec.name), "given twice"));
            }
        }
        Ok(Params {
            spec,
            known: Vec::new(),
            label: Vec::new(),
        })
    }

    fn raw(&mut self, key: &'static str) -> Option<&'a str> {
        self.known.push(key);
        self.spec
            .params
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_str())
    }

    fn err(&self, key: &str, msg: String) -> Error {
        Error::config(format!("{}.{key}", self.spec.name), msg)
    }

    /// A parsed value, `default` when absent; its canonical form joins the label when it
    /// differs from the default.
    fn get<T: FromStr + Display + PartialEq>(
        &mut self,
        key: &'static str,
        default: T,
        what: &str,
    ) -> Result<T> {
        let Some(v) = self.raw(key) else {
            return Ok(default);
        };
        let x: T = v
            .parse()
            .map_err(|_| self.err(key, format!("`{v}` is not {what}")))?;
        if x != default {
            self.label.push(format!("{key}={x}"));
        }
        Ok(x)
    }

    fn count(&mut self, key: &'static str, default: usize, min: usize) -> Result<usize> {
        let x = self.get(key, default, "a whole number")?;
        if x < min {
            return Err(self.err(key, format!("must be at least {min}, got {x}")));
        }
        Ok(x)
    }

    fn real(&mut self, key: &'static str, default: f64, lo: f64, hi: f64) -> Result<f64> {
        let x = self.get(key, default, "a number")?;
        if !(x >= lo && x <= hi) {
            return Err(self.err(key, format!("must lie in [{lo}, {hi}], got {x}")));
        }
        Ok(x)
    }

    fn flag(&mut self, key: &'static str, default: bool) -> Result<bool> {
        let Some(v) = self.raw(key) else {
            return Ok(default);
        };
        let x = match v {
            "true" | "1" | "yes" | "on" => true,
            "false" | "0" | "no" | "off" => false,
            _ => return Err(self.err(key, format!("`{v}` is not true or false"))),
        };
        if x != default {
            self.label.push(format!("{key}={x}"));
        }
        Ok(x)
    }

    /// One of `choices` (the first is the default).
    fn choice<T: Copy>(&mut self, key: &'static str, choices: &[(&str, T)]) -> Result<T> {
        let Some(v) = self.raw(key) else {
            return Ok(choices[0].1);
        };
        let Some(i) = choices.iter().position(|(n, _)| *n == v) else {
            let names: Vec<&str> = choices.iter().map(|c| c.0).collect();
            return Err(self.err(key, format!("`{v}` is not one of {}", names.join(", "))));
        };
        if i != 0 {
            self.label.push(format!("{key}={v}"));
        }
        Ok(choices[i].1)
    }

    /// Refuse the first of `keys` that is given while `used` is false: it would change nothing
    /// but the label (and make a second row of the same planner); `unless` says what it needs.
    fn unused(&self, keys: &[&str], used: bool, unless: &str) -> Result<()> {
        if used {
            return Ok(());
        }
        match keys
            .iter()
            .find(|k| self.spec.params.iter().any(|(g, _)| g == *k))
        {
            Some(k) => Err(self.err(k, format!("has no effect unless {unless}"))),
            None => Ok(()),
        }
    }

    /// The label, after checking that every given parameter is known.
    fn finish(self) -> Result<String> {
        if let Some((k, _)) = self
            .spec
            .params
            .iter()
            .find(|(k, _)| !self.known.contains(&k.as_str()))
        {
            return Err(Error::UnknownName {
                kind: "planner parameter",
                name: format!("{}.{k}", self.spec.name),
                expected: if self.known.is_empty() {
                    format!("none (`{}` takes no parameters)", self.spec.name)
                } else {
                    self.known.join(", ")
                },
            });
        }
        Ok(if self.label.is_empty() {
            self.spec.name.clone()
        } else {
            format!("{}:{}", self.spec.name, self.label.join(","))
        })
    }
}

/// Loads a checkpoint as a network for search (`ppo::agent::checkpoint_net`).
pub type NetLoader = dyn Fn(&Path) -> Result<Arc<dyn NetSource>>;

/// Builds planner factories from specs, loading each checkpoint once.
pub struct Registry {
    mcts: MctsConfig,
    nets: HashMap<PathBuf, Arc<dyn NetSource>>,
    load: Box<NetLoader>,
}

impl Registry {
    /// A registry whose `mcts` planners start from `mcts` and whose checkpoints load with `load`
    /// (the bins pass `ppo::agent::checkpoint_net`).
    pub fn new(
        mcts: MctsConfig,
        load: impl Fn(&Path) -> Result<Arc<dyn NetSource>> + 'static,
    ) -> Self {
        Registry {
            mcts,
            nets: HashMap::new(),
            load: Box::new(load),
        }
    }

    fn net(&mut self, p: &mut Params<'_>, required: bool) -> Result<Option<Arc<dyn NetSource>>> {
        let Some(path) = p.raw("policy") else {
            if required {
                return Err(p.err(
                    "policy",
                    "is required (a checkpoint directory, e.g. policy=checkpoints/objectwise-randomized)"
                        .into(),
                ));
            }
            return Ok(None);
        };
        let key = PathBuf::from(path);
        let net = match self.nets.get(&key) {
            Some(n) => n.clone(),
            None => {
                let n = (self.load)(&key)
                    .map_err(|e| p.err("policy", format!("cannot load `{path}`: {e}")))?;
                self.nets.insert(key, n.clone());
                n
            }
        };
        p.label.push(format!("policy={}", net.name()));
        Ok(Some(net))
    }

    /// The factory for `spec`.
    ///
    /// # Errors
    /// [`Error::UnknownName`] for an unknown planner or parameter, [`Error::Config`] for a
    /// malformed value or a missing checkpoint, naming the planner and parameter.
    pub fn build(&mut self, spec: &PlannerSpec) -> Result<Box<dyn PlannerFactory>> {
        let mut p = Params::new(spec)?;
        let fixed =
            |p: Params<'_>, make: fn() -> Box<dyn Planner>| -> Result<Box<dyn PlannerFactory>> {
                Ok(Box::new(FnFactory::new(p.finish()?, make)))
            };
        match spec.name.as_str() {
            "greedy-ratio" => fixed(p, || Box::new(Greedy(Score::Ratio))),
            "greedy-dv" => fixed(p, || Box::new(Greedy(Score::Dv))),
            "greedy-time" => fixed(p, || Box::new(Greedy(Score::Time))),
            "greedy-dv-naive" => fixed(p, || Box::new(NaiveDv)),
            "random" => {
                let seed: u64 = p.get("seed", 0, "a whole number")?;
                Ok(Box::new(FnFactory::new(p.finish()?, move || {
                    Box::new(RandomValid::new(seed))
                })))
            }
            "rollout" => {
                let top_k = p.count("top_k", 8, 1)?;
                Ok(Box::new(FnFactory::new(p.finish()?, move || {
                    Box::new(Rollout {
                        score: Score::Ratio,
                        top_k,
                    })
                })))
            }
            "mcts" | "mcts-greedy" | "mcts-minmax" | "mcts-greedy-minmax" => {
                self.mcts(p, &spec.name)
            }
            "beam" => self.beam(p),
            "policy-rollout" => {
                let top_k = p.count("top_k", 0, 0)?;
                let net = self.net(&mut p, false)?;
                let base = net
                    .clone()
                    .map_or(BaseSpec::Greedy(Score::Ratio), BaseSpec::Net);
                let cfg = RolloutConfig { top_k, base };
                with_net(
                    FnFactory::new(p.finish()?, move || {
                        Box::new(PolicyRollout::new(cfg.clone()))
                    }),
                    net,
                )
            }
            "puct" | "gumbel" => self.puct(p, &spec.name),
            other => Err(Error::UnknownName {
                kind: "planner",
                name: other.to_string(),
                expected: PLANNERS.map(|p| p.0).join(", "),
            }),
        }
    }

    /// `mcts` and its variants `name` (`-greedy`: greedy-ratio rollouts, `-minmax`: min-max
    /// normalised values).
    fn mcts(&self, mut p: Params<'_>, name: &str) -> Result<Box<dyn PlannerFactory>> {
        let greedy = name.contains("greedy");
        let minmax = name.contains("minmax");
        let base = &self.mcts;
        let roll = if greedy {
            [
                ("greedy-ratio", RolloutPolicy::GreedyRatio),
                ("uniform", RolloutPolicy::Uniform),
            ]
        } else {
            [
                ("uniform", RolloutPolicy::Uniform),
                ("greedy-ratio", RolloutPolicy::GreedyRatio),
            ]
        };
        let cfg = MctsConfig {
            simulations: p.count("sims", base.simulations, 1)?,
            exploration: p.real("c", base.exploration, 0.0, 1e6)?,
            rollout_depth: p.count("depth", base.rollout_depth, 0)?,
            rollout: p.choice("rollout", &roll)?,
            normalize_q: p.flag("minmax", minmax)?,
            reuse_tree: p.flag("reuse", base.reuse_tree)?,
            seed: p.get("seed", base.seed, "a whole number")?,
        };
        cfg.validate()?;
        Ok(Box::new(FnFactory::new(p.finish()?, move || {
            Box::new(Mcts::new(cfg.clone()))
        })))
    }

    /// `beam`: its parameters, checked together.
    fn beam(&mut self, mut p: Params<'_>) -> Result<Box<dyn PlannerFactory>> {
        let d = BeamConfig::default();
        let width = p.count("width", d.width, 1)?;
        let top_k = p.count("top_k", d.top_k, 0)?;
        let dedup = p.flag("dedup", d.dedup)?;
        let reuse = p.flag("reuse", d.reuse)?;
        let score = p.choice(
            "base",
            &[
                ("greedy-ratio", Score::Ratio),
                ("greedy-dv", Score::Dv),
                ("greedy-time", Score::Time),
            ],
        )?;
        let net = self.net(&mut p, false)?;
        let base = net.clone().map_or(BaseSpec::Greedy(score), BaseSpec::Net);
        let polish = p.count("polish", d.polish, 0)?;
        let kick = p.count("kick", d.kick, 0)?;
        let near = p.count("near", d.near, 0)?;
        let greedy_width = p.count("greedy_width", d.greedy_width, 0)?;
        let greedy_top_k = p.count("greedy_top_k", d.greedy_top_k, 0)?;
        let refuel_pairs = p.flag("refuel_pairs", d.refuel_pairs)?;
        let seed = p.get("seed", d.seed, "a whole number")?;
        let alt_starts = p.count("alt_starts", d.alt_starts, 0)?;
        let relink = p.count("relink", d.relink, 0)?;
        let lag = p.real("lag", d.lag, 0.0, 1e6)?;
        let lag_poorer = p.flag("lag_poorer", d.lag_poorer)?;
        let deadline = p.real("deadline", d.deadline, 0.0, 1e6)?;
        let temp = p.real("temp", d.temp, 1e-6, 1e6)?;
        let replan = p.flag("replan", d.replan)?;
        p.unused(
            &[
                "kick",
                "near",
                "refuel_pairs",
                "seed",
                "alt_starts",
                "lag",
                "lag_poorer",
                "deadline",
            ],
            polish > 0,
            "polish is above 0 (it sets the local search)",
        )?;
        p.unused(
            &["greedy_top_k"],
            greedy_width > 0,
            "greedy_width is above 0",
        )?;
        if lag_poorer && lag == 0.0 {
            return Err(p.err("lag_poorer", "needs lag above 0".to_string()));
        }
        if relink > polish {
            return Err(p.err(
                "relink",
                format!("must be at most polish ({polish}), got {relink}"),
            ));
        }
        let cfg = BeamConfig {
            temp,
            replan,
            deadline,
            alt_starts,
            relink,
            lag,
            lag_poorer,
            width,
            top_k,
            dedup,
            base,
            polish,
            kick,
            near,
            greedy_width,
            greedy_top_k,
            refuel_pairs,
            reuse,
            seed,
        };
        with_net(
            FnFactory::new(p.finish()?, move || Box::new(Beam::new(cfg.clone()))),
            net,
        )
    }

    /// `puct`, and `gumbel` (`puct` with a Gumbel root by default).
    fn puct(&mut self, mut p: Params<'_>, name: &str) -> Result<Box<dyn PlannerFactory>> {
        let d = PuctConfig::default();
        let net = self.net(&mut p, false)?;
        let roots = if name == "gumbel" {
            [("gumbel", RootRule::Gumbel), ("puct", RootRule::Puct)]
        } else {
            [("puct", RootRule::Puct), ("gumbel", RootRule::Gumbel)]
        };
        let cfg = PuctConfig {
            simulations: p.count("sims", d.simulations, 1)?,
            c_puct: p.real("c", d.c_puct, 0.0, 1e6)?,
            lambda: p.real("lambda", d.lambda, 0.0, 1.0)?,
            backup: p.choice("backup", &[("max", Backup::Max), ("mean", Backup::Mean)])?,
            root: p.choice("root", &roots)?,
            considered: p.count("considered", d.considered, 1)?,
            gumbel_scale: p.real("gumbel_scale", d.gumbel_scale, 0.0, 1e6)?,
            c_visit: d.c_visit,
            c_scale: d.c_scale,
            reuse: p.flag("reuse", d.reuse)?,
            expand_root: p.flag("expand_root", d.expand_root)?,
            batch: p.count("batch", d.batch, 1)?,
            seed: p.get("seed", d.seed, "a whole number")?,
            net: net.clone(),
        };
        p.unused(
            &["considered", "gumbel_scale", "seed"],
            cfg.root == RootRule::Gumbel,
            "the root is gumbel",
        )?;
        p.unused(
            &["lambda"],
            net.is_some(),
            "a policy gives the network value it mixes with",
        )?;
        with_net(
            FnFactory::new(p.finish()?, move || Box::new(Puct::new(cfg.clone()))),
            net,
        )
    }
}

fn with_net<F: Fn() -> Box<dyn Planner> + Send + Sync + 'static>(
    f: FnFactory<F>,
    net: Option<Arc<dyn NetSource>>,
) -> Result<Box<dyn PlannerFactory>> {
    Ok(match net {
        Some(n) => Box::new(f.with_check(move |cfg| n.check(cfg))),
        None => Box::new(f),
    })
}

/// The planners' labels, refusing two planners with one label (their rows would be pooled in
/// every table).
///
/// # Errors
/// [`Error::Config`] naming the label given twice.
pub fn unique_labels(planners: &[Box<dyn PlannerFactory>]) -> Result<Vec<String>> {
    let labels: Vec<String> = planners.iter().map(|p| p.label()).collect();
    for (i, l) in labels.iter().enumerate() {
        if labels[..i].contains(l) {
            return Err(Error::config(
                "planners",
                format!(
                    "two planners are labelled `{l}`: their rows would be pooled; give \
                     checkpoints distinct names (--label), or planners distinct parameters"
                ),
            ));
        }
    }
    Ok(labels)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn no_nets(_: &Path) -> Result<Arc<dyn NetSource>> {
        Err(Error::Other("no checkpoints in this test".into()))
    }

    proptest::proptest! {
        /// Arbitrary bytes as a planners file, and arbitrary `--planners` items, never panic:
        /// specs or an error, and every spec builds or errors.
        #[test]
        fn arbitrary_planner_input_never_panics(
            bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..300),
            items in proptest::collection::vec("[a-z_:=,.0-9-]{0,24}", 0..4),
        ) {
            let text = String::from_utf8_lossy(&bytes);
            let mut r = Registry::new(MctsConfig::default(), no_nets);
            for t in [text.to_string(), format!("[[planner]]\nname = \"beam\"\n{text}")] {
                if let Ok(specs) = planners_from_toml(&t, Path::new("p.toml")) {
                    for s in &specs {
                        let _ = r.build(s);
                    }
                }
            }
            if let Ok(specs) = parse_planners(&items) {
                for s in &specs {
                    let _ = r.build(s);
                }
            }
        }
    }

    fn labels(items: &[&str]) -> Result<Vec<String>> {
        let mut r = Registry::new(MctsConfig::default(), no_nets);
        parse_planners(items)?
            .iter()
            .map(|s| r.build(s).map(|f| f.label()))
            .collect()
    }

    #[test]
    fn commas_continue_the_previous_planner() {
        let specs = parse_planners(&[
            "greedy-ratio",
            "beam:width=64",
            "top_k=8",
            "puct:sims=200",
            "c=1.25",
        ])
        .unwrap();
        assert_eq!(specs.len(), 3);
        assert_eq!(
            specs[1].params,
            vec![("width".into(), "64".into()), ("top_k".into(), "8".into())]
        );
        assert_eq!(specs[2].params[1], ("c".into(), "1.25".into()));
    }

    #[test]
    fn labels_show_only_non_default_parameters() {
        let l = labels(&[
            "beam",
            "beam:width=16",
            "beam:width=64",
            "top_k=8",
            "mcts-greedy:rollout=greedy-ratio",
        ])
        .unwrap();
        assert_eq!(l, ["beam", "beam", "beam:width=64,top_k=8", "mcts-greedy"]);
        let l = labels(&["puct:backup=mean", "root=gumbel", "gumbel:root=gumbel"]).unwrap();
        assert_eq!(l, ["puct:backup=mean,root=gumbel", "gumbel"]);
        let l = labels(&["beam:polish=10", "seed=0", "beam:polish=10", "seed=3"]).unwrap();
        assert_eq!(l, ["beam:polish=10", "beam:polish=10,seed=3"]);
        let l = labels(&[
            "beam:polish=10",
            "alt_starts=0",
            "beam:polish=10",
            "alt_starts=1",
        ])
        .unwrap();
        assert_eq!(l, ["beam:polish=10", "beam:polish=10,alt_starts=1"]);
        let l = labels(&["beam:polish=10", "lag=0", "beam:polish=10", "lag=6"]).unwrap();
        assert_eq!(l, ["beam:polish=10", "beam:polish=10,lag=6"]);
    }

    #[test]
    fn bad_parameters_are_named() {
        let e = labels(&["beam:widht=4"]).unwrap_err().to_string();
        assert!(e.contains("beam.widht") && e.contains("width"), "{e}");
        let e = labels(&["beam:width=wide"]).unwrap_err().to_string();
        assert!(e.contains("beam.width") && e.contains("`wide`"), "{e}");
        let e = labels(&["beam:width=0"]).unwrap_err().to_string();
        assert!(e.contains("beam.width") && e.contains("at least 1"), "{e}");
        let e = labels(&["beam:polish=100", "relink=101"])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("beam.relink") && e.contains("at most polish (100)"),
            "{e}"
        );
        let e = labels(&["beam:temp=0"]).unwrap_err().to_string();
        assert!(e.contains("beam.temp"), "{e}");
        let l = labels(&["beam:temp=0.25", "replan=true"]).unwrap();
        assert_eq!(l, ["beam:temp=0.25,replan=true"]);
        let e = labels(&["beam:polish=10", "lag_poorer=true"])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("beam.lag_poorer") && e.contains("needs lag"),
            "{e}"
        );
        // a parameter that would change nothing but the label, given without what it needs
        for (spec, key, needs) in [
            (&["beam:near=3"][..], "beam.near", "polish is above 0"),
            (&["beam:kick=2"][..], "beam.kick", "polish is above 0"),
            (&["beam:seed=4"][..], "beam.seed", "polish is above 0"),
            (&["beam:lag=6"][..], "beam.lag", "polish is above 0"),
            (
                &["beam:deadline=1"][..],
                "beam.deadline",
                "polish is above 0",
            ),
            (
                &["beam:alt_starts=1"][..],
                "beam.alt_starts",
                "polish is above 0",
            ),
            (
                &["beam:refuel_pairs=true"][..],
                "beam.refuel_pairs",
                "polish",
            ),
            (
                &["beam:greedy_top_k=4"][..],
                "beam.greedy_top_k",
                "greedy_width",
            ),
            (
                &["puct:considered=4"][..],
                "puct.considered",
                "root is gumbel",
            ),
            (
                &["puct:gumbel_scale=0"][..],
                "puct.gumbel_scale",
                "root is gumbel",
            ),
            (&["puct:seed=3"][..], "puct.seed", "root is gumbel"),
            (&["puct:lambda=0.5"][..], "puct.lambda", "a policy"),
        ] {
            let e = labels(spec).unwrap_err().to_string();
            assert!(
                e.contains(key) && e.contains("no effect") && e.contains(needs),
                "{spec:?}: {e}"
            );
        }
        // and with it, each is a parameter like any other
        let l = labels(&[
            "beam:polish=10",
            "near=3",
            "beam:greedy_width=4",
            "greedy_top_k=4",
            "gumbel:considered=4",
            "seed=3",
            "puct:root=gumbel",
            "gumbel_scale=0",
        ])
        .unwrap();
        assert_eq!(
            l,
            [
                "beam:polish=10,near=3",
                "beam:greedy_width=4,greedy_top_k=4",
                "gumbel:considered=4,seed=3",
                "puct:root=gumbel,gumbel_scale=0"
            ]
        );
        let e = labels(&["beam:lag=-1"]).unwrap_err().to_string();
        assert!(e.contains("beam.lag") && e.contains("must lie in"), "{e}");
        let e = labels(&["beam:seed=-1"]).unwrap_err().to_string();
        assert!(e.contains("beam.seed") && e.contains("`-1`"), "{e}");
        let e = labels(&["puct:backup=median"]).unwrap_err().to_string();
        assert!(e.contains("puct.backup") && e.contains("max, mean"), "{e}");
        let e = labels(&["puct:lambda=2"]).unwrap_err().to_string();
        assert!(e.contains("puct.lambda"), "{e}");
        let e = labels(&["greedy-ratio:top_k=3"]).unwrap_err().to_string();
        assert!(
            e.contains("greedy-ratio.top_k") && e.contains("no parameters"),
            "{e}"
        );
        let e = labels(&["beam:width=4", "width=5"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("beam.width") && e.contains("twice"), "{e}");
        let e = labels(&["width=5"]).unwrap_err().to_string();
        assert!(e.contains("before any planner"), "{e}");
        let e = labels(&["bean"]).unwrap_err().to_string();
        assert!(e.contains("bean") && e.contains("beam"), "{e}");
        let e = labels(&["policy-rollout:policy=nowhere/at-all"])
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("policy-rollout.policy") && e.contains("nowhere/at-all"),
            "{e}"
        );
    }

    #[test]
    fn planners_file_gives_the_same_specs() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("planners.toml");
        std::fs::write(
            &p,
            "[[planner]]\nname = \"beam\"\nwidth = 64\n\n[[planner]]\nname = \"puct\"\nc = 1.5\nreuse = false\n",
        )
        .unwrap();
        let specs = read_planners_file(&p).unwrap();
        assert_eq!(
            specs,
            parse_planners(&["beam:width=64", "puct:c=1.5", "reuse=false"]).unwrap()
        );
        std::fs::write(&p, "[[planner]]\nwidth = 64\n").unwrap();
        let e = read_planners_file(&p).unwrap_err().to_string();
        assert!(e.contains("planners.toml") && e.contains("name"), "{e}");
    }

    /// One text with several parameters (a `[distill] expert`, a Python `planner=`) reads as
    /// the CLI's comma-split items; a parameter of another planner stays an error naming it.
    #[test]
    fn planner_texts_split_at_commas() {
        let specs =
            parse_planner_texts(&["beam:width=4,top_k=4,policy=x/y", "puct:c=1.5"]).unwrap();
        assert_eq!(
            specs,
            parse_planners(&["beam:width=4", "top_k=4", "policy=x/y", "puct:c=1.5"]).unwrap()
        );
        assert_eq!(specs[0].params.len(), 3);
        let e = parse_planner_texts(&["top_k=4,beam"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("top_k=4"), "{e}");
    }
}
