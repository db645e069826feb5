//! `adr._adr`: the Rust core of the Python package `adr` (see `python/adr/`).
//!
//! This module is deliberately thin and typed: the environment, the vectorized environment, a
//! loaded policy, and two entry points (`plan_json`, `evaluate_json`) over the planner registry
//! and the evaluator. The Python layer (`adr/*.py`) wraps them in gymnasium's `Env` and
//! `VectorEnv`, Stable-Baselines3's `VecEnv`, and friendly argument handling. Every library error
//! becomes a Python exception (`ValueError`, `FileNotFoundError`, `OSError`, `RuntimeError`);
//! inputs that the library treats as caller bugs (an action out of range, a mask of the wrong
//! size) are checked here first, so no Rust panic reaches Python. Long calls (stepping, network
//! passes, planning, evaluation) release the GIL.

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, MutexGuard};

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods,
    ToPyArray,
};
use pyo3::exceptions::{PyFileNotFoundError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use adr::env::{self, AdrEnv, DebrisField, EnvConfig, Mission, ObsLayout, Scenario, StepInfo};
use adr::planner::{NetSource, PolicyNet, masked_argmax};

// ---------------------------------------------------------------------------------------------
// errors

/// The Python exception for a library error: bad values are `ValueError`, a missing file is
/// `FileNotFoundError`, other I/O is `OSError`, anything else `RuntimeError`.
fn py_err(e: adr::Error) -> PyErr {
    use adr::Error as E;
    let msg = e.to_string();
    match &e {
        E::Config { .. } | E::Toml { .. } | E::FieldCsv { .. } | E::UnknownName { .. } => {
            PyValueError::new_err(msg)
        }
        E::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(msg)
        }
        E::Io { .. } => PyOSError::new_err(msg),
        E::Checkpoint { path, .. } if !path.exists() => PyFileNotFoundError::new_err(msg),
        E::Checkpoint { .. } => PyValueError::new_err(msg),
        E::NonFinite { .. } | E::Other(_) => PyRuntimeError::new_err(msg),
    }
}

fn value_err(field: &str, msg: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("{field}: {msg}"))
}

fn json<T: serde::Serialize>(v: &T) -> adr::Result<String> {
    serde_json::to_string(v).map_err(|e| adr::Error::Other(e.to_string()))
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // a panic while locked is impossible past the checks above; recover the data regardless
    m.lock().unwrap_or_else(|p| p.into_inner())
}

// ---------------------------------------------------------------------------------------------
// configuration

/// The environment settings of the constructors (keyword arguments of `adr.AdrEnv`), validated:
/// `scenario`, `n_debris`, `randomize`, `dv_max_km_s`, `duration_days`, `dv_range_km_s`,
/// `duration_range_days`, `reserve_return`. A `None` value keeps the default.
fn env_config(settings: Option<&Bound<'_, PyDict>>) -> PyResult<EnvConfig> {
    Ok(env_settings(settings)?.0)
}

/// [`env_config`] and the observation layout (`observation="spec"` or `"lookahead"`).
fn env_settings(settings: Option<&Bound<'_, PyDict>>) -> PyResult<(EnvConfig, ObsLayout)> {
    let mut cfg = EnvConfig::default();
    let mut layout = ObsLayout::Spec;
    let Some(settings) = settings else {
        return Ok((cfg, layout));
    };
    for (k, v) in settings.iter() {
        let key: String = k.extract()?;
        if v.is_none() {
            continue;
        }
        let bad = |e: PyErr| value_err(&key, e.to_string());
        match key.as_str() {
            "scenario" => {
                cfg.scenario =
                    Scenario::parse(&v.extract::<String>().map_err(bad)?).map_err(py_err)?
            }
            "n_debris" => cfg.n_debris = v.extract().map_err(bad)?,
            "randomize" => cfg.randomize = v.extract().map_err(bad)?,
            "dv_max_km_s" => cfg.dv_max_km_s = Some(v.extract().map_err(bad)?),
            "duration_days" => cfg.duration_days = Some(v.extract().map_err(bad)?),
            "dv_range_km_s" => cfg.randomization.dv_max_km_s = v.extract().map_err(bad)?,
            "duration_range_days" => cfg.randomization.duration_days = v.extract().map_err(bad)?,
            "reserve_return" => cfg.reserve_return = v.extract().map_err(bad)?,
            "observation" => {
                layout = ObsLayout::parse(&v.extract::<String>().map_err(bad)?)
                    .map_err(|e| value_err("observation", e.to_string()))?
            }
            other => {
                return Err(pyo3::exceptions::PyTypeError::new_err(format!(
                    "unexpected keyword argument `{other}`; the environment takes scenario, \
                     n_debris, randomize, dv_max_km_s, duration_days, dv_range_km_s, \
                     duration_range_days, reserve_return, observation"
                )));
            }
        }
    }
    cfg.validate("").map_err(py_err)?;
    Ok((cfg, layout))
}

/// A field from a `(N, 4)` array of `[altitude_km, inclination_deg, raan_deg, u0_deg]` rows.
fn field_from_array(a: &PyReadonlyArray2<'_, f64>, re_km: f64) -> PyResult<DebrisField> {
    let shape = a.shape();
    if shape[1] != 4 {
        return Err(value_err(
            "field",
            format!(
                "expected an (N, 4) array of [altitude_km, inclination_deg, raan_deg, u0_deg] \
                 rows, got shape {shape:?}"
            ),
        ));
    }
    let v = a.as_array();
    let rows: Vec<[f64; 4]> = v
        .rows()
        .into_iter()
        .map(|r| [r[0], r[1], r[2], r[3]])
        .collect();
    DebrisField::from_rows(&rows, re_km).map_err(py_err)
}

/// The field given as an array or a CSV path (at most one), if any.
fn read_field(
    re_km: f64,
    field: Option<PyReadonlyArray2<'_, f64>>,
    field_csv: Option<PathBuf>,
) -> PyResult<Option<DebrisField>> {
    match (field, field_csv) {
        (None, None) => Ok(None),
        (Some(a), None) => field_from_array(&a, re_km).map(Some),
        (None, Some(p)) => DebrisField::read_csv(&p, re_km).map(Some).map_err(py_err),
        (Some(_), Some(_)) => Err(value_err(
            "field",
            "give one of a field array, a CSV path or a seed",
        )),
    }
}

/// `f` if it has the debris count of `cfg`.
fn fitting(f: DebrisField, cfg: &EnvConfig) -> PyResult<DebrisField> {
    if f.len() != cfg.n_debris {
        return Err(value_err(
            "field",
            format!(
                "has {} debris, the environment has n_debris={}",
                f.len(),
                cfg.n_debris
            ),
        ));
    }
    Ok(f)
}

/// The field given by exactly one of an array, a CSV path, or a seed (none: `None`), checked to
/// have the debris count of `cfg`.
fn given_field(
    cfg: &EnvConfig,
    field: Option<PyReadonlyArray2<'_, f64>>,
    field_csv: Option<PathBuf>,
    field_seed: Option<u64>,
) -> PyResult<Option<DebrisField>> {
    let read = read_field(cfg.re_km, field, field_csv)?;
    match (read, field_seed) {
        (Some(_), Some(_)) => Err(value_err(
            "field",
            "give one of a field array, a CSV path or a seed",
        )),
        (Some(f), None) => fitting(f, cfg).map(Some),
        (None, Some(s)) => Ok(Some(DebrisField::from_seed(s, cfg))),
        (None, None) => Ok(None),
    }
}

/// The mission of `cfg` (its scenario, or `mission` when given) with overrides applied.
fn mission_with(
    base: Mission,
    dv_max_km_s: Option<f64>,
    duration_days: Option<f64>,
) -> PyResult<Mission> {
    let mut m = base;
    if let Some(v) = dv_max_km_s {
        if !(v.is_finite() && v > 0.0 && v <= env::config::DV_MAX_LIMIT_KM_S) {
            return Err(value_err(
                "dv_max_km_s",
                format!(
                    "{v} is outside (0, {}] km/s",
                    env::config::DV_MAX_LIMIT_KM_S
                ),
            ));
        }
        m.dv_max_km_s = v;
    }
    if let Some(d) = duration_days {
        if !(d.is_finite() && d > 0.0 && d <= env::config::DURATION_LIMIT_DAYS) {
            return Err(value_err(
                "duration_days",
                format!(
                    "{d} is outside (0, {}] days",
                    env::config::DURATION_LIMIT_DAYS
                ),
            ));
        }
        m.duration_s = d * adr::orbit::DAY_S;
    }
    Ok(m)
}

fn info_dict<'py>(py: Python<'py>, i: &StepInfo) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("dv_used_km_s", i.dv_used_km_s)?;
    d.set_item("dt_used_s", i.dt_used_s)?;
    d.set_item("h_coe_km", i.h_coe_km)?;
    d.set_item("plane_mode", i.plane_mode.as_str())?;
    d.set_item("t_s", i.t_s)?;
    d.set_item("dv_rem_km_s", i.dv_rem_km_s)?;
    d.set_item("visited_count", i.visited_count)?;
    d.set_item("n_refuel", i.n_refuel)?;
    d.set_item("invalid_action", i.invalid_action)?;
    Ok(d)
}

fn action_index(a: i64, n_actions: usize, what: &str) -> PyResult<usize> {
    usize::try_from(a)
        .ok()
        .filter(|&a| a < n_actions)
        .ok_or_else(|| {
            value_err(
                what,
                format!(
                    "{a} is not an action: actions are 0..{} (debris) and {} (refuel)",
                    n_actions - 1,
                    n_actions - 1
                ),
            )
        })
}

// ---------------------------------------------------------------------------------------------
// the environment

/// One ADR environment (spec §5). Wrapped by `adr.AdrEnv` (a `gymnasium.Env`).
#[pyclass(module = "adr._adr", name = "Env")]
struct PyEnv {
    env: Mutex<AdrEnv>,
    layout: ObsLayout,
    obs_size: usize,
    n_actions: usize,
}

#[pymethods]
impl PyEnv {
    /// An environment of the settings `**settings` (see `adr.AdrEnv`), its generator seeded
    /// with `seed`.
    #[new]
    #[pyo3(signature = (seed=0, **settings))]
    fn new(seed: u64, settings: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let (cfg, layout) = env_settings(settings)?;
        let mut env = AdrEnv::new(cfg, seed).map_err(py_err)?;
        // a gymnasium env reads every observation, so every step needs the whole transfer
        // table: the fused sweep (bit-identical to the lazy path, as training uses it)
        env.set_eager_transfers(true);
        Ok(PyEnv {
            layout,
            obs_size: env.obs_size_as(layout),
            n_actions: env.n_actions(),
            env: Mutex::new(env),
        })
    }

    /// Start an episode: reseed with `seed` when given (then the field of seed s is the
    /// evaluator's case of that seed), draw the mission (domain randomisation) and field, then
    /// apply the overrides: a given field (array, CSV path or seed) and a Δv budget or duration.
    /// Returns the first observation.
    #[pyo3(signature = (seed=None, field=None, field_csv=None, field_seed=None,
        dv_max_km_s=None, duration_days=None))]
    #[allow(clippy::too_many_arguments)]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seed: Option<u64>,
        field: Option<PyReadonlyArray2<'py, f64>>,
        field_csv: Option<PathBuf>,
        field_seed: Option<u64>,
        dv_max_km_s: Option<f64>,
        duration_days: Option<f64>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let mut env = lock(&self.env);
        let given = given_field(env.config(), field, field_csv, field_seed)?;
        let overridden = given.is_some() || dv_max_km_s.is_some() || duration_days.is_some();
        // check the overrides before touching the env, so a bad one loses nothing
        let mission_of = |m: Mission| mission_with(m, dv_max_km_s, duration_days);
        mission_of(env.mission())?;
        match seed {
            Some(s) => env.reset_seeded(s),
            None => env.reset(),
        }
        if overridden {
            let mission = mission_of(env.mission())?;
            let f = given.unwrap_or_else(|| env.field());
            env.reset_with(&f, mission);
        }
        Ok(env.observation_as(self.layout).to_pyarray(py))
    }

    /// Step with `action` (0..N-1: visit debris k, N: refuel). Returns
    /// `(obs, reward, terminated, truncated, info)`. A masked action ends the episode with reward
    /// 0 and `info["invalid_action"]` (the spec's rule); an action outside 0..N is a `ValueError`.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        action: i64,
    ) -> PyResult<(
        Bound<'py, PyArray1<f32>>,
        f64,
        bool,
        bool,
        Bound<'py, PyDict>,
    )> {
        let a = action_index(action, self.n_actions, "action")?;
        let mut env = lock(&self.env);
        let s = env.step(a);
        let obs = env.observation_as(self.layout).to_pyarray(py);
        Ok((
            obs,
            s.reward,
            s.terminated,
            s.truncated,
            info_dict(py, &s.info)?,
        ))
    }

    /// The valid actions of the current state (bool array of length N+1).
    fn action_masks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<bool>> {
        lock(&self.env).action_masks().to_pyarray(py)
    }

    /// The current observation (in the env's layout).
    fn observation<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        lock(&self.env).observation_as(self.layout).to_pyarray(py)
    }

    /// The observation layout: `"spec"` (spec §5.5) or `"lookahead"`.
    #[getter]
    fn layout(&self) -> &'static str {
        self.layout.name()
    }

    /// The current field as an (N, 4) array of `[altitude_km, inclination_deg, raan_deg, u0_deg]`.
    fn field<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        let env = lock(&self.env);
        let rows = env.field().to_rows(env.config().re_km);
        PyArray2::from_vec2(py, &rows.iter().map(|r| r.to_vec()).collect::<Vec<_>>())
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// Number of debris N.
    #[getter]
    fn n_debris(&self) -> usize {
        self.n_actions - 1
    }
    /// Observation length 14 + 12·(N+1) (14 + 16·(N+1) in the lookahead layout).
    #[getter]
    fn obs_size(&self) -> usize {
        self.obs_size
    }
    /// Number of actions N+1.
    #[getter]
    fn n_actions(&self) -> usize {
        self.n_actions
    }
    /// The current mission: `(dv_max_km_s, duration_s)`.
    #[getter]
    fn mission(&self) -> (f64, f64) {
        let m = lock(&self.env).mission();
        (m.dv_max_km_s, m.duration_s)
    }
    /// The state beside the observation: `t_s` (mission time), `dv_rem_km_s`,
    /// `visited_count`, `n_refuel`, `steps` (this episode's) and `done`.
    fn state<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let env = lock(&self.env);
        let d = PyDict::new(py);
        d.set_item("t_s", env.t_s())?;
        d.set_item("dv_rem_km_s", env.dv_rem_km_s())?;
        d.set_item("visited_count", env.visited_count())?;
        d.set_item("n_refuel", env.n_refuel())?;
        d.set_item("steps", env.steps())?;
        d.set_item("done", env.is_done())?;
        Ok(d)
    }
    /// Every environment setting, as JSON (the `[env]` table of a training config).
    #[getter]
    fn config_json(&self) -> PyResult<String> {
        json(lock(&self.env).config()).map_err(py_err)
    }
}

// ---------------------------------------------------------------------------------------------
// the vectorized environment

/// The step results of a [`PyVecEnv`], kept as numpy arrays that every step refills in place.
struct Buffers {
    obs: Py<PyArray2<f32>>,
    masks: Py<PyArray2<bool>>,
    rewards: Py<PyArray1<f32>>,
    terminated: Py<PyArray1<bool>>,
    truncated: Py<PyArray1<bool>>,
    final_obs: Py<PyArray2<f32>>,
    dv_used_km_s: Py<PyArray1<f64>>,
    dt_used_s: Py<PyArray1<f64>>,
    h_coe_km: Py<PyArray1<f64>>,
    plane_mode_b: Py<PyArray1<bool>>,
    t_s: Py<PyArray1<f64>>,
    dv_rem_km_s: Py<PyArray1<f64>>,
    visited_count: Py<PyArray1<i64>>,
    n_refuel: Py<PyArray1<i64>>,
    invalid_action: Py<PyArray1<bool>>,
}

fn fill<T: numpy::Element + Copy>(py: Python<'_>, dst: &Py<PyArray1<T>>, src: &[T]) {
    let a = dst.bind(py);
    let mut w = a.readwrite();
    w.as_slice_mut()
        .expect("buffers are contiguous and owned")
        .copy_from_slice(src);
}

fn fill2<T: numpy::Element + Copy>(py: Python<'_>, dst: &Py<PyArray2<T>>, src: &[T]) {
    let a = dst.bind(py);
    let mut w = a.readwrite();
    w.as_slice_mut()
        .expect("buffers are contiguous and owned")
        .copy_from_slice(src);
}

impl Buffers {
    fn new(py: Python<'_>, n: usize, os: usize, na: usize) -> Self {
        let f2 = |m: usize| PyArray2::<f32>::zeros(py, [n, m], false).unbind();
        let f64s = || PyArray1::<f64>::zeros(py, [n], false).unbind();
        let bools = || PyArray1::<bool>::zeros(py, [n], false).unbind();
        let ints = || PyArray1::<i64>::zeros(py, [n], false).unbind();
        Buffers {
            obs: f2(os),
            masks: PyArray2::<bool>::zeros(py, [n, na], false).unbind(),
            rewards: PyArray1::<f32>::zeros(py, [n], false).unbind(),
            terminated: bools(),
            truncated: bools(),
            final_obs: f2(os),
            dv_used_km_s: f64s(),
            dt_used_s: f64s(),
            h_coe_km: f64s(),
            plane_mode_b: bools(),
            t_s: f64s(),
            dv_rem_km_s: f64s(),
            visited_count: ints(),
            n_refuel: ints(),
            invalid_action: bools(),
        }
    }

    /// Copy the vec env's state into the arrays.
    fn load(&self, py: Python<'_>, v: &env::VecEnv) {
        fill2(py, &self.obs, &v.obs);
        fill2(py, &self.masks, &v.masks);
        fill(py, &self.rewards, &v.rewards);
        fill(py, &self.terminated, &v.terminated);
        fill(py, &self.truncated, &v.truncated);
        fill2(py, &self.final_obs, &v.final_obs);
        let col = |f: fn(&StepInfo) -> f64| v.infos.iter().map(f).collect::<Vec<_>>();
        fill(py, &self.dv_used_km_s, &col(|i| i.dv_used_km_s));
        fill(py, &self.dt_used_s, &col(|i| i.dt_used_s));
        fill(py, &self.h_coe_km, &col(|i| i.h_coe_km));
        fill(py, &self.t_s, &col(|i| i.t_s));
        fill(py, &self.dv_rem_km_s, &col(|i| i.dv_rem_km_s));
        let b = |f: fn(&StepInfo) -> bool| v.infos.iter().map(f).collect::<Vec<_>>();
        fill(
            py,
            &self.plane_mode_b,
            &b(|i| i.plane_mode == env::PlaneMode::B),
        );
        fill(py, &self.invalid_action, &b(|i| i.invalid_action));
        let n = |f: fn(&StepInfo) -> usize| v.infos.iter().map(|i| f(i) as i64).collect::<Vec<_>>();
        fill(py, &self.visited_count, &n(|i| i.visited_count));
        fill(py, &self.n_refuel, &n(|i| i.n_refuel));
    }
}

/// `n_envs` environments stepped in parallel with the GIL released; finished episodes reset in
/// the same step (their last observation is kept in `final_obs`). Wrapped by `adr.VecEnv` (a
/// `gymnasium.vector.VectorEnv`) and `adr.sb3.AdrVecEnv` (Stable-Baselines3).
#[pyclass(module = "adr._adr", name = "VecEnv")]
struct PyVecEnv {
    vec: Mutex<env::VecEnv>,
    buf: Buffers,
    n_envs: usize,
    obs_size: usize,
    n_actions: usize,
}

#[pymethods]
impl PyVecEnv {
    /// `n_envs` environments of the settings `**settings` (see `adr.AdrEnv`), env i seeded with
    /// `seed + i`.
    #[new]
    #[pyo3(signature = (n_envs=16, seed=0, **settings))]
    fn new(
        py: Python<'_>,
        n_envs: usize,
        seed: u64,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let (cfg, layout) = env_settings(settings)?;
        if n_envs == 0 {
            return Err(value_err("n_envs", "must be at least 1"));
        }
        let mut vec = env::VecEnv::with_layout(&cfg, n_envs, seed, layout).map_err(py_err)?;
        // stepped one at a time, env i reseeded with seed + i: the gymnasium convention
        for i in 0..n_envs {
            vec.reset_env(i, Some(seed.wrapping_add(i as u64)));
        }
        let (os, na) = (vec.obs_size(), vec.n_actions());
        let buf = Buffers::new(py, n_envs, os, na);
        buf.load(py, &vec);
        Ok(PyVecEnv {
            vec: Mutex::new(vec),
            buf,
            n_envs,
            obs_size: os,
            n_actions: na,
        })
    }

    /// New episodes in every environment: env i reseeded with `seeds[i]` where given (a `None`
    /// entry, or no list, draws from the env's own RNG). Returns the observation buffer.
    #[pyo3(signature = (seeds=None))]
    fn reset<'py>(
        &self,
        py: Python<'py>,
        seeds: Option<Vec<Option<u64>>>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        if let Some(s) = &seeds
            && s.len() != self.n_envs
        {
            return Err(value_err(
                "seed",
                format!("{} seeds for {} environments", s.len(), self.n_envs),
            ));
        }
        let mut vec = lock(&self.vec);
        for i in 0..self.n_envs {
            vec.reset_env(i, seeds.as_ref().and_then(|s| s[i]));
        }
        vec.drain_finished();
        self.buf.load(py, &vec);
        Ok(self.buf.obs.bind(py).clone())
    }

    /// Step every environment (actions: int array of length n_envs) with the GIL released.
    /// Returns the buffers `(obs, rewards, terminated, truncated)`, refilled in place.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<f32>>,
        Bound<'py, PyArray1<bool>>,
        Bound<'py, PyArray1<bool>>,
    )> {
        let a = actions.as_array();
        if a.len() != self.n_envs {
            return Err(value_err(
                "actions",
                format!("{} actions for {} environments", a.len(), self.n_envs),
            ));
        }
        let acts = a
            .iter()
            .enumerate()
            .map(|(i, &x)| action_index(x, self.n_actions, &format!("actions[{i}]")))
            .collect::<PyResult<Vec<usize>>>()?;
        drop(actions);
        py.detach(|| lock(&self.vec).step(&acts));
        self.buf.load(py, &lock(&self.vec));
        Ok((
            self.buf.obs.bind(py).clone(),
            self.buf.rewards.bind(py).clone(),
            self.buf.terminated.bind(py).clone(),
            self.buf.truncated.bind(py).clone(),
        ))
    }

    /// The masks of the current states, `(n_envs, N+1)` bools (a buffer refilled by every step).
    fn action_masks<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<bool>> {
        self.buf.masks.bind(py).clone()
    }

    /// The observations that ended the last step's episodes (rows valid where terminated or
    /// truncated), a buffer refilled by every step.
    fn final_obs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        self.buf.final_obs.bind(py).clone()
    }

    /// What each environment's last step reported, as arrays (buffers refilled by every step):
    /// `dv_used_km_s`, `dt_used_s`, `h_coe_km`, `plane_mode_b` (mode B), `t_s`, `dv_rem_km_s`,
    /// `visited_count`, `n_refuel`, `invalid_action`.
    fn step_info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let b = &self.buf;
        let d = PyDict::new(py);
        d.set_item("dv_used_km_s", b.dv_used_km_s.bind(py))?;
        d.set_item("dt_used_s", b.dt_used_s.bind(py))?;
        d.set_item("h_coe_km", b.h_coe_km.bind(py))?;
        d.set_item("plane_mode_b", b.plane_mode_b.bind(py))?;
        d.set_item("t_s", b.t_s.bind(py))?;
        d.set_item("dv_rem_km_s", b.dv_rem_km_s.bind(py))?;
        d.set_item("visited_count", b.visited_count.bind(py))?;
        d.set_item("n_refuel", b.n_refuel.bind(py))?;
        d.set_item("invalid_action", b.invalid_action.bind(py))?;
        Ok(d)
    }

    /// Episodes finished since the last call: `(env, reward, length, visits, refuels)` tuples.
    fn finished_episodes(&self) -> Vec<(usize, f64, usize, usize, usize)> {
        lock(&self.vec)
            .drain_finished()
            .into_iter()
            .map(|e| (e.env, e.reward, e.length, e.visits, e.refuels))
            .collect()
    }

    /// Number of environments.
    #[getter]
    fn n_envs(&self) -> usize {
        self.n_envs
    }
    /// Number of debris N.
    #[getter]
    fn n_debris(&self) -> usize {
        self.n_actions - 1
    }
    /// Observation length.
    #[getter]
    fn obs_size(&self) -> usize {
        self.obs_size
    }
    /// Actions per environment, N+1.
    #[getter]
    fn n_actions(&self) -> usize {
        self.n_actions
    }
}

// ---------------------------------------------------------------------------------------------
// policies

/// A trained checkpoint's network: masked logits, values and greedy actions for batches of
/// observations. Wrapped by `adr.Policy`.
#[pyclass(module = "adr._adr", name = "PolicyNet")]
struct PyPolicy {
    net: Mutex<Box<dyn PolicyNet>>,
    name: String,
    meta_json: String,
    layout: ObsLayout,
    obs_size: usize,
    n_actions: usize,
}

impl PyPolicy {
    /// Logits and (`with_values`) values of a batch; `act` skips the values.
    fn forward(
        &self,
        py: Python<'_>,
        obs: &PyReadonlyArray2<'_, f32>,
        with_values: bool,
    ) -> PyResult<(Vec<f32>, Vec<f32>, usize)> {
        let shape = obs.shape();
        if shape[1] != self.obs_size {
            return Err(value_err(
                "obs",
                format!(
                    "rows of {} floats, the policy `{}` takes {} (N = {} debris)",
                    shape[1],
                    self.name,
                    self.obs_size,
                    self.n_actions - 1
                ),
            ));
        }
        let batch = shape[0];
        let x: Vec<f32> = obs.as_array().iter().copied().collect();
        let (mut logits, mut values) = (Vec::new(), Vec::new());
        if batch > 0 {
            py.detach(|| {
                let mut net = lock(&self.net);
                if with_values {
                    net.evaluate(&x, batch, &mut logits, &mut values);
                } else {
                    net.logits(&x, batch, &mut logits);
                }
            });
        }
        Ok((logits, values, batch))
    }
}

#[pymethods]
impl PyPolicy {
    /// Load a checkpoint directory (`checkpoints/<name>`, a run directory, or its `best/` or
    /// `latest/`).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        if !path.exists() {
            return Err(PyFileNotFoundError::new_err(format!(
                "checkpoint {}: no such file or directory",
                path.display()
            )));
        }
        let dir = adr::ppo::checkpoint::resolve(&path).map_err(py_err)?;
        let meta = adr::ppo::checkpoint::read_meta(&dir).map_err(py_err)?;
        let source: Arc<dyn NetSource> = adr::ppo::agent::checkpoint_net(&path).map_err(py_err)?;
        let n = meta.env.n_debris;
        let net = source.instance();
        Ok(PyPolicy {
            layout: net.layout(),
            net: Mutex::new(net),
            name: source.name(),
            meta_json: json(&meta).map_err(py_err)?,
            obs_size: meta.obs_size,
            n_actions: env::n_actions(n),
        })
    }

    /// Logits `(B, N+1)` (unmasked) and values `(B,)` for observations `(B, obs_size)`.
    #[allow(clippy::type_complexity)]
    fn evaluate<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
    ) -> PyResult<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f32>>)> {
        let (logits, values, batch) = self.forward(py, &obs, true)?;
        let l = numpy::PyArray1::from_vec(py, logits)
            .reshape([batch, self.n_actions])
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        Ok((l, PyArray1::from_vec(py, values)))
    }

    /// The valid action of highest logit per row (`-1` where no action is valid), for
    /// observations `(B, obs_size)` and masks `(B, N+1)`.
    fn act<'py>(
        &self,
        py: Python<'py>,
        obs: PyReadonlyArray2<'py, f32>,
        masks: PyReadonlyArray2<'py, bool>,
    ) -> PyResult<Bound<'py, PyArray1<i64>>> {
        let ms = masks.shape();
        if ms[0] != obs.shape()[0] || ms[1] != self.n_actions {
            return Err(value_err(
                "masks",
                format!(
                    "shape {ms:?}, expected ({}, {}) (one row of N+1 per observation)",
                    obs.shape()[0],
                    self.n_actions
                ),
            ));
        }
        let (logits, _, _) = self.forward(py, &obs, false)?;
        let m = masks.as_array();
        let acts: Vec<i64> = logits
            .chunks(self.n_actions.max(1))
            .zip(m.rows())
            .map(|(l, row)| {
                let row: Vec<bool> = row.iter().copied().collect();
                masked_argmax(l, &row).map_or(-1, |a| a as i64)
            })
            .collect();
        Ok(PyArray1::from_vec(py, acts))
    }

    /// The checkpoint's name in tables.
    #[getter]
    fn name(&self) -> &str {
        &self.name
    }
    /// The checkpoint's `meta.json` (environment, policy architecture, step), as JSON.
    #[getter]
    fn meta_json(&self) -> &str {
        &self.meta_json
    }
    /// Observation length the network takes.
    #[getter]
    fn obs_size(&self) -> usize {
        self.obs_size
    }
    /// The observation layout the network reads (`"spec"` or `"lookahead"`: make its env with
    /// `observation=` this).
    #[getter]
    fn observation(&self) -> &'static str {
        self.layout.name()
    }
    /// Actions N+1.
    #[getter]
    fn n_actions(&self) -> usize {
        self.n_actions
    }
}

// ---------------------------------------------------------------------------------------------
// planning and evaluation

/// Planner specs from strings, each `NAME[:KEY=VALUE,...]`, comma lists split as on the CLI.
fn specs(items: &[String]) -> PyResult<Vec<adr::agents::PlannerSpec>> {
    let specs = adr::agents::parse_planner_texts(items).map_err(py_err)?;
    if specs.is_empty() {
        return Err(value_err("planner", "no planner given"));
    }
    Ok(specs)
}

fn registry(mcts_simulations: usize) -> PyResult<adr::agents::Registry> {
    let mcts = adr::mcts::MctsConfig {
        simulations: mcts_simulations,
        ..Default::default()
    };
    mcts.validate().map_err(py_err)?;
    Ok(adr::agents::Registry::new(
        mcts,
        adr::ppo::agent::checkpoint_net,
    ))
}

/// Plan one mission with one planner; the plan as JSON: a list of `--trace` rows.
#[pyfunction]
#[pyo3(signature = (planner, scenario="nominal", n_debris=50, dv_max_km_s=None,
    duration_days=None, field=None, field_csv=None, field_seed=None, seed=0,
    mcts_simulations=200))]
#[allow(clippy::too_many_arguments)]
fn plan_json(
    py: Python<'_>,
    planner: String,
    scenario: &str,
    n_debris: usize,
    dv_max_km_s: Option<f64>,
    duration_days: Option<f64>,
    field: Option<PyReadonlyArray2<'_, f64>>,
    field_csv: Option<PathBuf>,
    field_seed: Option<u64>,
    seed: u64,
    mcts_simulations: usize,
) -> PyResult<String> {
    let specs = specs(&[planner])?;
    if specs.len() != 1 {
        return Err(value_err(
            "planner",
            format!("plans with one planner, got {}", specs.len()),
        ));
    }
    // the field decides the debris count when given as an array or CSV
    let settings = PyDict::new(py);
    settings.set_item("scenario", scenario)?;
    settings.set_item("n_debris", n_debris)?;
    let mut cfg = env_config(Some(&settings))?;
    if field_seed.is_some() && (field.is_some() || field_csv.is_some()) {
        return Err(value_err(
            "field",
            "give one of a field array, a CSV path or a seed",
        ));
    }
    let f = match read_field(cfg.re_km, field, field_csv)? {
        Some(f) => {
            cfg.n_debris = f.len();
            cfg.validate("").map_err(py_err)?;
            f
        }
        None => DebrisField::from_seed(field_seed.unwrap_or(seed), &cfg),
    };
    let mission = mission_with(cfg.mission(), dv_max_km_s, duration_days)?;
    let factory = registry(mcts_simulations)?
        .build(&specs[0])
        .map_err(py_err)?;
    factory.check(&cfg).map_err(py_err)?;
    let steps = py.detach(move || {
        let mut env = AdrEnv::new(cfg, seed)?;
        env.reset_with(&f, mission);
        let mut p = factory.build();
        p.begin_episode(seed);
        let mut steps = Vec::new();
        adr::planner::run_episode(&mut env, p.as_mut(), Some(&mut steps));
        json(&steps)
    });
    steps.map_err(py_err)
}

/// Evaluate planners and checkpoints on the evaluator's cases; the rows of `cases.csv` as JSON.
#[pyfunction]
#[pyo3(signature = (planners, checkpoints, scenarios, cases=100, seed=1000, n_debris=50,
    fields=None, mcts_simulations=200))]
#[allow(clippy::too_many_arguments)]
fn evaluate_json(
    py: Python<'_>,
    planners: Vec<String>,
    checkpoints: Vec<PathBuf>,
    scenarios: Vec<String>,
    cases: usize,
    seed: u64,
    n_debris: usize,
    fields: Option<PathBuf>,
    mcts_simulations: usize,
) -> PyResult<String> {
    let env = EnvConfig {
        n_debris,
        ..Default::default()
    };
    env.validate("").map_err(py_err)?;
    let scenarios = scenarios
        .iter()
        .map(|s| Scenario::parse(s))
        .collect::<adr::Result<Vec<_>>>()
        .map_err(py_err)?;
    if scenarios.is_empty() {
        return Err(value_err("scenarios", "no scenario given"));
    }
    let cases = match &fields {
        Some(dir) => adr::eval::csv_cases(dir, seed, env.re_km).map_err(py_err)?,
        None => adr::eval::generated_cases(cases, seed),
    };
    let mut factories: Vec<Box<dyn adr::planner::PlannerFactory>> = Vec::new();
    for ck in &checkpoints {
        if !ck.exists() {
            return Err(PyFileNotFoundError::new_err(format!(
                "checkpoint {}: no such file or directory",
                ck.display()
            )));
        }
        factories.push(adr::ppo::agent::checkpoint_planner(ck, None).map_err(py_err)?);
    }
    if !planners.is_empty() {
        let mut reg = registry(mcts_simulations)?;
        for s in specs(&planners)? {
            factories.push(reg.build(&s).map_err(py_err)?);
        }
    }
    if factories.is_empty() {
        return Err(value_err("planners", "no planner or checkpoint given"));
    }
    adr::agents::unique_labels(&factories).map_err(py_err)?;
    let spec = adr::eval::EvalSpec {
        env,
        scenarios,
        cases,
        trace: false,
    };
    py.detach(move || json(&adr::eval::evaluate(&spec, &factories, &|| {})?.results))
        .map_err(py_err)
}

/// The shipped file or directory `rel` (e.g. `checkpoints/objectwise-randomized`): relative to
/// the working directory, else in the source tree this package was built from; `None` if neither.
#[pyfunction]
fn shipped(rel: PathBuf) -> Option<PathBuf> {
    adr::shipped_locations(Path::new(&rel))
        .into_iter()
        .find(|p| p.exists())
}

/// The Rust core of `adr`.
#[pymodule]
fn _adr(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnv>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_class::<PyPolicy>()?;
    m.add_function(wrap_pyfunction!(plan_json, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate_json, m)?)?;
    m.add_function(wrap_pyfunction!(shipped, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
