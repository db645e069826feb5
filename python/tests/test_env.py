"""adr.AdrEnv: gymnasium's checker, the spec's reference model, the CLI's traces, masks."""

from __future__ import annotations

import csv
import subprocess
import warnings
from dataclasses import replace

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import adr
from conftest import DATA

REL = 1e-9


def close(a: float, b: float, rel: float = REL) -> bool:
    return abs(a - b) <= rel * max(abs(a), abs(b), 1e-12)


def test_check_env_passes():
    for kwargs in ({}, {"scenario": "fuel", "n_debris": 8}, {"randomize": True, "n_debris": 10}):
        env = adr.AdrEnv(**kwargs)
        with warnings.catch_warnings():
            # the observation is unbounded (normalised features, no hard limits): the checker
            # warns about infinite Box bounds, which is the honest description
            warnings.filterwarnings("ignore", message=".*Box observation space.*infinity.*")
            warnings.filterwarnings("ignore", message=".*spec.*")
            check_env(env, skip_render_check=True)


def test_spaces_and_sizes():
    env = adr.AdrEnv(n_debris=7)
    assert env.observation_space.shape == (14 + 12 * 8,)
    assert env.action_space.n == 8
    obs, info = env.reset(seed=3)
    assert obs.dtype == np.float32 and obs.shape == (110,)
    assert info["dv_max_km_s"] == 3.0 and info["duration_s"] == 7 * 86400.0
    assert env.action_masks().shape == (8,)


def ref_field(ref, rows: np.ndarray):
    """The reference's Field from [altitude_km, inc_deg, raan_deg, u0_deg] rows."""
    return ref.Field(
        r=rows[:, 0] + ref.RE,
        inc=rows[:, 1] * ref.DEG,
        raan=rows[:, 2] * ref.DEG,
        u0=rows[:, 3] * ref.DEG,
    )


def read_field_csv(path) -> np.ndarray:
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return np.array(
        [[float(r[k]) for k in ("altitude_km", "inclination_deg", "raan_deg", "u0_deg")] for r in rows]
    )


def lockstep(ref, rows, scenario, actions_of, dv_max, duration_days):
    """Step the reference and adr.AdrEnv side by side; `actions_of(step, mask)` picks."""
    p = replace(ref.P0, n_debris=len(rows), dv_max=dv_max, duration=duration_days * ref.DAY)
    r_env = ref.ADREnv(p)
    r_env.reset(ref_field(ref, rows))
    env = adr.AdrEnv(scenario=scenario, n_debris=len(rows))
    obs, _ = env.reset(options={"field": rows})
    k = 0
    while True:
        mask = env.action_masks()
        np.testing.assert_array_equal(mask, r_env.action_mask(), err_msg=f"mask at step {k}")
        np.testing.assert_allclose(obs, r_env.observation(), rtol=1e-5, atol=1e-5, err_msg=f"obs at step {k}")
        if not mask.any():
            break
        a = actions_of(k, mask)
        reward, term, info = r_env.step(a)
        obs, reward2, term2, trunc2, info2 = env.step(a)
        assert reward2 == reward and term2 == term and trunc2 == info["truncated"], k
        assert close(info2["dv_used_km_s"], info["dv"]), (k, info2["dv_used_km_s"], info["dv"])
        assert close(info2["dt_used_s"], info["dt"]), (k, info2["dt_used_s"], info["dt"])
        assert close(info2["t_s"], r_env.t), k
        assert close(info2["dv_rem_km_s"], r_env.dv), k
        assert info2["plane_mode"] == info["plane_mode"], k
        assert abs(info2["h_coe_km"] - info["r_coe_km"]) <= 1e-9 * 7000, k
        k += 1
        if term or info["truncated"]:
            break
    return k


def test_replay_field_steps_equal_the_reference(ref):
    """Spec section 7.4's replay field: the reference's greedy-ratio trace, then random valid
    episodes in all three scenarios, step by step (delta-v and times to 1e-9 relative)."""
    rows = read_field_csv(DATA / "itest_seed1000_field.csv")
    with open(DATA / "itest_seed1000_greedy_ratio_trace.csv") as f:
        trace = [int(r["action"]) for r in csv.DictReader(f)]
    n = lockstep(ref, rows, "nominal", lambda k, m: trace[k], 3.0, 7.0)
    assert n == len(trace)
    rng = np.random.default_rng(11)
    for scenario, dv, days in (("nominal", 3.0, 7.0), ("time", 3.0, 3.0), ("fuel", 1.0, 7.0)):
        for _ in range(2):
            assert lockstep(ref, rows, scenario, lambda k, m: int(rng.choice(np.flatnonzero(m))), dv, days) > 0


def test_reference_fields_step_equal(ref):
    """Fields drawn by the reference's own sampler, handed over as arrays."""
    rng = np.random.default_rng(5)
    for seed in (1, 2, 3):
        f = ref.sample_field(np.random.default_rng(seed), replace(ref.P0, n_debris=12))
        rows = np.stack([f.r - ref.RE, f.inc / ref.DEG, f.raan / ref.DEG, f.u0 / ref.DEG], axis=1)
        lockstep(ref, rows, "nominal", lambda k, m: int(rng.choice(np.flatnonzero(m))), 3.0, 7.0)


def test_episode_equals_the_cli_trace(adr_eval, tmp_path):
    """A greedy-ratio episode of the CLI (`adr-eval --trace`), replayed in adr.AdrEnv with
    reset(seed=1000 + k), gives the same steps."""
    trace = tmp_path / "trace.csv"
    subprocess.run(
        [adr_eval, "--planners", "greedy-ratio", "--cases", "2", "--scenarios", "nominal,fuel",
         "--no-plots", "--out", str(tmp_path / "out"), "--trace", str(trace)],
        check=True, capture_output=True,
    )
    with open(trace) as f:
        rows = list(csv.DictReader(f))
    assert rows
    episodes: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        episodes.setdefault((r["scenario"], r["case"]), []).append(r)
    assert len(episodes) == 4
    for (scenario, case), steps in episodes.items():
        env = adr.AdrEnv(scenario=scenario)
        env.reset(seed=1000 + int(case.split("-")[1]))
        for s in steps:
            _, reward, term, trunc, info = env.step(int(s["action"]))
            assert float(s["reward"]) == reward
            assert float(s["dv_m_s"]) == info["dv_used_km_s"] * 1e3
            assert float(s["dt_s"]) == info["dt_used_s"]
            assert float(s["t_s"]) == info["t_s"]
            assert float(s["dv_left_m_s"]) == info["dv_rem_km_s"] * 1e3
            assert s["plane_mode"] == info["plane_mode"]
        assert term or trunc or not env.action_masks().any()


def test_masks_never_allow_an_invalid_action():
    """Every action the mask allows is played without `invalid_action`; every action it
    forbids, played on a replayed copy of the state, is refused."""
    rng = np.random.default_rng(2)
    for scenario, randomize in (("nominal", False), ("time", False), ("fuel", False), ("nominal", True)):
        env = adr.AdrEnv(scenario=scenario, n_debris=10, randomize=randomize)
        probe = adr.AdrEnv(scenario=scenario, n_debris=10, randomize=randomize)
        for ep in range(3):
            env.reset(seed=ep)
            played = []
            while env.action_masks().any():
                mask = env.action_masks()
                for bad in np.flatnonzero(~mask)[:3]:
                    probe.reset(seed=ep)
                    for a in played:
                        probe.step(a)
                    _, reward, term, _, info = probe.step(int(bad))
                    assert info["invalid_action"] and term and reward == 0.0
                a = int(rng.choice(np.flatnonzero(mask)))
                _, _, term, trunc, info = env.step(a)
                assert not info["invalid_action"]
                played.append(a)
                if term or trunc:
                    break


def test_reset_seed_and_options():
    env = adr.AdrEnv()
    a, _ = env.reset(seed=4)
    b, _ = env.reset(seed=4)
    np.testing.assert_array_equal(a, b)
    field = env.field()
    assert field.shape == (50, 4)
    c, _ = env.reset(seed=9, options={"field": field})
    np.testing.assert_allclose(env.field(), field, rtol=1e-12)
    np.testing.assert_array_equal(a, c)
    _, info = env.reset(seed=4, options={"dv_max_km_s": 1.5, "duration_days": 2.0})
    assert info == {"dv_max_km_s": 1.5, "duration_s": 2 * 86400.0}
    np.testing.assert_allclose(env.field(), field, rtol=1e-12)
    env.reset(options={"field": str(DATA / "itest_seed1000_field.csv")})
    np.testing.assert_allclose(env.field(), read_field_csv(DATA / "itest_seed1000_field.csv"), rtol=1e-12)


def test_randomized_missions_lie_in_their_ranges():
    env = adr.AdrEnv(randomize=True, dv_range_km_s=(1.0, 2.0), duration_range_days=(2.0, 3.0))
    seen = set()
    for s in range(20):
        _, info = env.reset(seed=s)
        assert 1.0 <= info["dv_max_km_s"] <= 2.0
        assert 2 * 86400.0 <= info["duration_s"] <= 3 * 86400.0
        seen.add(info["dv_max_km_s"])
    assert len(seen) == 20


def test_registered_with_gymnasium():
    import gymnasium

    env = gymnasium.make(adr.ENV_ID, scenario="time", n_debris=6)
    obs, info = env.reset(seed=1)
    assert obs.shape == (14 + 12 * 7,) and info["duration_s"] == 3 * 86400.0
    assert env.unwrapped.action_masks().shape == (7,)
    vec = gymnasium.make_vec(adr.ENV_ID, num_envs=3, vectorization_mode="vector_entry_point", scenario="time", n_debris=6)
    assert isinstance(vec, adr.VecEnv)
    obs, _ = vec.reset(seed=1)
    env.reset(seed=2)
    np.testing.assert_array_equal(obs[1], env.unwrapped._env.observation())


def test_lookahead_observation_widens_the_spec_rows():
    """``observation="lookahead"``: 14 + 16 (N+1) floats whose spec part is the spec
    observation of the same state and whose extra features of a masked action are
    [0, 2, 2, 2]; the same in the vector env; a bad layout is refused by name."""
    n = 10
    spec, wide = adr.AdrEnv(n_debris=n), adr.AdrEnv(n_debris=n, observation="lookahead")
    assert wide.observation_space.shape == (14 + 16 * (n + 1),)
    o_s, _ = spec.reset(seed=4)
    o_w, _ = wide.reset(seed=4)
    for _ in range(4):
        rows = o_w[14:].reshape(n + 1, 16)
        assert np.array_equal(o_w[:14], o_s[:14])
        assert np.array_equal(rows[:, :12].ravel(), o_s[14:])
        mask = spec.action_masks()
        assert np.all(rows[~mask, 12:] == np.array([0, 2, 2, 2], dtype=np.float32))
        # a valid action's successor keeps some debris valid or ends: the count is a fraction
        assert np.all((rows[mask, 12] >= 0) & (rows[mask, 12] <= 1))
        a = int(np.flatnonzero(mask)[0])
        o_s, *_ = spec.step(a)
        o_w, *_ = wide.step(a)
    vec = adr.VecEnv(2, seed=4, n_debris=n, observation="lookahead")
    obs, _ = vec.reset(seed=4)
    assert obs.shape == (2, 14 + 16 * (n + 1))
    first, _ = adr.AdrEnv(n_debris=n, observation="lookahead").reset(seed=4)
    assert np.array_equal(obs[0], first)
    with pytest.raises(ValueError, match="observation"):
        adr.AdrEnv(observation="wide")
