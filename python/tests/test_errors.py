"""Bad arguments raise Python exceptions that name what is wrong; no Rust panic gets through."""

from __future__ import annotations

import numpy as np
import pytest

import adr
from conftest import DATA, REPO

NOMINAL = REPO / "checkpoints" / "nominal"


def raises(exc, *words):
    """pytest.raises whose message must contain every word."""

    class Check:
        def __enter__(self):
            self.ctx = pytest.raises(exc)
            self.info = self.ctx.__enter__()
            return self.info

        def __exit__(self, *a):
            out = self.ctx.__exit__(*a)
            msg = str(self.info.value)
            for w in words:
                assert w in msg, f"{w!r} not in {msg!r}"
            return out

    return Check()


def test_constructor_arguments():
    with raises(ValueError, "scenario", "moon"):
        adr.AdrEnv(scenario="moon")
    with raises(ValueError, "n_debris"):
        adr.AdrEnv(n_debris=0)
    with raises(ValueError, "dv_max_km_s"):
        adr.AdrEnv(dv_max_km_s=-1.0)
    with raises(ValueError, "duration_days"):
        adr.AdrEnv(duration_days=1000.0)
    with raises(ValueError, "randomization.dv_max_km_s"):
        adr.AdrEnv(randomize=True, dv_range_km_s=(3.0, 1.0))
    with raises(ValueError, "num_envs"):
        adr.VecEnv(0)
    with raises(ValueError, "render_mode"):
        adr.AdrEnv(render_mode="human")


def test_actions():
    env = adr.AdrEnv(n_debris=5)
    env.reset(seed=0)
    for bad in (6, -1, 10**12):
        with raises(ValueError, "action", "0..5"):
            env.step(bad)
    vec = adr.VecEnv(3, n_debris=5)
    with raises(ValueError, "actions", "(3,)"):
        vec.step(np.zeros(2, dtype=np.int64))
    with raises(ValueError, "actions[2]"):
        vec.step(np.array([0, 1, 9]))
    with raises(ValueError, "integers"):
        vec.step(np.array([0.0, 1.0, 2.0]))


def test_fields():
    env = adr.AdrEnv(n_debris=4)
    good = np.array([[750.0, 96.0, 0.1, 10.0]] * 4)
    env.reset(options={"field": good})
    with raises(ValueError, "field", "(N, 4)"):
        env.reset(options={"field": np.zeros((4, 3))})
    bad = good.copy()
    bad[2, 0] = 5000.0
    with raises(ValueError, "field[2]", "altitude_km"):
        env.reset(options={"field": bad})
    bad = good.copy()
    bad[1, 3] = np.nan
    with raises(ValueError, "field[1]", "u0_deg", "not finite"):
        env.reset(options={"field": bad})
    bad = good.copy()
    bad[0, 1] = 200.0
    with raises(ValueError, "field[0]", "inclination_deg"):
        env.reset(options={"field": bad})
    with raises(ValueError, "field", "n_debris=4"):
        env.reset(options={"field": good[:3]})
    with raises(FileNotFoundError, "nope.csv"):
        env.reset(options={"field": "nope.csv"})
    with raises(ValueError, "options", "bogus"):
        env.reset(options={"bogus": 1})
    with raises(ValueError, "dv_max_km_s"):
        env.reset(options={"dv_max_km_s": 0.0})


def test_a_malformed_csv_names_file_and_line(tmp_path):
    p = tmp_path / "f.csv"
    lines = (DATA / "itest_seed1000_field.csv").read_text().splitlines()
    lines[3] = "2,abc,96,0,0"
    p.write_text("\n".join(lines) + "\n")
    env = adr.AdrEnv()
    with raises(ValueError, "f.csv", "line 4", "altitude_km"):
        env.reset(options={"field": str(p)})


def test_a_bad_reset_loses_nothing():
    env = adr.AdrEnv(n_debris=6)
    env.reset(seed=3)
    env.step(int(np.flatnonzero(env.action_masks())[0]))
    before, obs = env.state(), env._env.observation()
    assert before["steps"] == 1
    with pytest.raises(ValueError):
        env.reset(options={"dv_max_km_s": -2.0})
    with pytest.raises(ValueError):
        env.reset(options={"field": np.zeros((6, 4))})
    assert env.state() == before
    np.testing.assert_array_equal(env._env.observation(), obs)


def test_policies(tmp_path):
    with raises(FileNotFoundError, "no-such-checkpoint"):
        adr.Policy.load("no-such-checkpoint")
    with pytest.raises((ValueError, FileNotFoundError)) as e:
        adr.Policy.load(tmp_path)
    assert str(tmp_path) in str(e.value)
    pol = adr.Policy.load(NOMINAL)
    with raises(ValueError, "obs", "626"):
        pol.act(np.zeros((2, 100), np.float32), np.ones((2, 51), bool))
    with raises(ValueError, "masks", "(2, 51)"):
        pol.act(np.zeros((2, 626), np.float32), np.ones((2, 50), bool))
    with raises(ValueError, "obs"):
        pol.evaluate(np.zeros((2, 3, 4), np.float32))


def test_planners():
    with raises(ValueError, "planner", "dijkstra"):
        adr.plan(1000, planner="dijkstra")
    with raises(ValueError, "beam.widht"):
        adr.plan(1000, planner="beam:widht=3")
    with raises(ValueError, "beam.width"):
        adr.plan(1000, planner="beam:width=abc")
    with raises(ValueError, "policy", "missing-ckpt"):
        adr.plan(1000, planner="policy-rollout:policy=missing-ckpt")
    with raises(ValueError, "scenario", "moon"):
        adr.plan(1000, "moon")
    with raises(ValueError, "labelled"):
        adr.evaluate("greedy-ratio,greedy-ratio", cases=1)
    with raises(ValueError, "scenario"):
        adr.evaluate("greedy-ratio", scenarios="nominal,moon", cases=1)
    with raises(FileNotFoundError, "nowhere"):
        adr.evaluate(checkpoints=["nowhere"], cases=1)
    with raises(ValueError, "planners"):
        adr.evaluate(cases=1)
    with raises(TypeError, "planner"):
        adr.plan(1000, planner=3)
    with raises(ValueError, "mission", "dv_max"):
        adr.plan(1000, {"dv_max": 2.0})


def test_random_bad_input_never_panics():
    """Arbitrary argument values end in ordinary exceptions, never a Rust panic (pyo3's
    PanicException derives from BaseException, so it would escape `except Exception`)."""
    rng = np.random.default_rng(0)
    env = adr.AdrEnv(n_debris=5)
    vec = adr.VecEnv(2, n_debris=5)
    pol = adr.Policy.load(NOMINAL)
    values = [-1, 0, 1, 5, 6, 2**40, -(2**40), 0.5, np.nan, np.inf, "x", None, (), [1, 2]]
    calls = [
        lambda v: env.step(v),
        lambda v: env.reset(seed=v),
        lambda v: env.reset(options={"dv_max_km_s": v}),
        lambda v: env.reset(options={"field": v}),
        lambda v: vec.step(np.array([v, v])),
        lambda v: adr.AdrEnv(n_debris=v),
        lambda v: adr.plan(v, planner="greedy-ratio", n_debris=5),
        lambda v: pol.act(np.full((1, 626), v), np.ones((1, 51), bool)),
        lambda v: adr.evaluate(f"beam:width={v}", cases=1, scenarios="fuel", n_debris=5),
    ]
    for _ in range(300):
        call = calls[rng.integers(len(calls))]
        v = values[rng.integers(len(values))]
        try:
            call(v)
        except (ValueError, TypeError, OverflowError, OSError):
            pass
        except BaseException as e:  # noqa: BLE001 - the point of the test
            pytest.fail(f"{type(e).__name__}: {e}")
