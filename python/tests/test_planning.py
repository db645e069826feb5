"""adr.plan, adr.evaluate and adr.Policy against the CLI and the environment."""

from __future__ import annotations

import csv
import pathlib
import subprocess

import numpy as np
import pytest

import adr
from conftest import DATA, REPO

NOMINAL = REPO / "checkpoints" / "nominal"
OBJECTWISE = REPO / "checkpoints" / "objectwise-randomized"
SORTED = REPO / "checkpoints" / "mlp-sorted"
ATTENTION = REPO / "checkpoints" / "objectwise-attention"


def replay(plan_steps, scenario, field_seed):
    """Replay a plan in AdrEnv and return (visits, refuels, final info)."""
    env = adr.AdrEnv(scenario=scenario)
    env.reset(seed=field_seed)
    info = {}
    for s in plan_steps:
        assert env.action_masks()[s["action"]], s
        _, _, _, _, info = env.step(s["action"])
        assert info["t_s"] == s["t_s"] and info["dv_rem_km_s"] * 1e3 == s["dv_left_m_s"]
    return info


def test_evaluate_equals_the_cli_cases_csv(adr_eval, tmp_path):
    planners = ["greedy-ratio", "beam:width=2", "rollout"]
    out = tmp_path / "out"
    subprocess.run(
        [adr_eval, str(NOMINAL), "--planners", ",".join(planners), "--cases", "3",
         "--scenarios", "nominal,time", "--no-plots", "--out", str(out)],
        check=True, capture_output=True,
    )
    with open(out / "cases.csv") as f:
        cli = list(csv.DictReader(f))
    rows = adr.evaluate(planners, checkpoints=[NOMINAL], scenarios="nominal,time", cases=3)
    assert len(rows) == len(cli) == 2 * 4 * 3
    key = lambda r: (r["scenario"], r["planner"], int(r["case_index"]))
    by = {key(r): r for r in rows}
    for c in cli:
        r = by[key(c)]
        for col in ("visits", "refuels", "steps"):
            assert int(c[col]) == r[col], (key(c), col)
        for col in ("reward", "dv_used_m_s", "time_used_h"):
            assert float(c[col]) == r[col], (key(c), col)
        assert c["plan"] == r["plan"] and c["case"] == r["case"]
        assert c["invalid_action"] == str(r["invalid_action"]).lower()


def test_evaluate_rows_make_a_dataframe():
    pd = pytest.importorskip("pandas")
    df = pd.DataFrame(adr.evaluate("greedy-ratio,greedy-dv", scenarios=["fuel"], cases=4))
    assert list(df.groupby("planner").size()) == [4, 4]
    assert set(df.columns) >= {"scenario", "planner", "case", "visits", "seconds", "plan"}


def test_plan_replays_and_matches_the_evaluator():
    """A plan is the evaluator's plan of the same case, and replays step for step."""
    for spec in ("greedy-ratio", "beam:width=4,top_k=4", "random", "mcts:sims=20"):
        steps = adr.plan(1002, "time", spec)
        row = adr.evaluate(spec, scenarios="time", cases=3)[2]
        assert " ".join(str(s["action"]) for s in steps) == row["plan"]
        info = replay(steps, "time", 1002)
        assert info["visited_count"] == row["visits"]


def test_plan_takes_arrays_csvs_and_missions():
    rows = np.loadtxt(DATA / "itest_seed1000_field.csv", delimiter=",", skiprows=1)[:, 1:]
    a = adr.plan(rows, "nominal", "greedy-ratio")
    b = adr.plan(DATA / "itest_seed1000_field.csv", "nominal", "greedy-ratio")
    with open(DATA / "itest_seed1000_greedy_ratio_trace.csv") as f:
        ref = [int(r["action"]) for r in csv.DictReader(f)]
    assert [s["action"] for s in a] == [s["action"] for s in b] == ref
    assert adr.plan(1001, {"dv_max_km_s": 1.0}, "rollout") == adr.plan(1001, "fuel", "rollout")
    assert adr.plan(1001, {"duration_days": 3.0}, "rollout") == adr.plan(1001, "time", "rollout")
    small = adr.plan(rows[:10], "nominal", "greedy-ratio", dv_max_km_s=0.5)
    assert small and all(0 <= s["action"] <= 10 for s in small)
    assert all(0.0 <= s["dv_left_m_s"] <= 500.0 for s in small)


@pytest.mark.parametrize(
    "ckpt", [NOMINAL, SORTED, ATTENTION], ids=["env-order", "cost-order", "attention"]
)
def test_policy_acts_like_the_evaluator(ckpt):
    """adr.Policy driving adr.AdrEnv plays the evaluator's plan for the checkpoint (the
    cost-ordered MLP too, whose logits come back in the env's action numbering, and the
    object-wise network with attention)."""
    pol = adr.Policy.load(ckpt)
    assert pol.name == ckpt.name and pol.obs_size == 626 and pol.n_actions == 51
    row = adr.evaluate(checkpoints=[ckpt], scenarios="nominal", cases=2)[1]
    env = adr.AdrEnv()
    obs, _ = env.reset(seed=1001)
    played = []
    while env.action_masks().any():
        a = pol.act(obs, env.action_masks())
        played.append(a)
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            break
    assert " ".join(map(str, played)) == row["plan"]


def test_policy_batches_and_masks():
    pol = adr.Policy.load(OBJECTWISE)
    assert pol.observation == "spec"  # the layout its env must be made with
    vec = adr.VecEnv(6, seed=2)
    obs, _ = vec.reset(seed=2)
    masks = vec.action_masks()
    masks[0] = False  # a row with nothing valid
    acts = pol.act(obs, masks)
    logits, values = pol.evaluate(obs)
    assert acts.shape == (6,) and logits.shape == (6, 51) and values.shape == (6,)
    assert acts[0] == -1
    for i in range(1, 6):
        valid = np.flatnonzero(masks[i])
        assert acts[i] == valid[np.argmax(logits[i][valid])]
    one = pol.act(obs[1], masks[1])
    assert isinstance(one, int) and one == acts[1]
    assert pol.predict(obs, action_masks=masks)[0].tolist() == acts.tolist()


def test_shipped_checkpoints_are_found_by_relative_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert adr.shipped("checkpoints/nominal") is not None
    assert adr.Policy.load("checkpoints/nominal").name == "nominal"
    # the constructor takes a path as well (a str or a pathlib.Path), as load does
    assert adr.Policy("checkpoints/nominal").name == "nominal"
    assert adr.Policy(pathlib.Path("checkpoints/nominal")).meta == adr.Policy.load("checkpoints/nominal").meta
    assert adr.shipped("checkpoints/no-such") is None


def test_a_polished_beam_plan_replays_and_is_never_below_the_beam():
    for seed in (1000, 1001):
        plain = adr.plan(None, "time", planner="beam:width=2,top_k=4", seed=seed)
        polished = adr.plan(None, "time", planner="beam:width=2,top_k=4,polish=5000", seed=seed)
        info = replay(polished, "time", seed)
        visits = sum(1 for s in polished if s["action"] < 50)
        assert info["visited_count"] == visits
        assert visits >= sum(1 for s in plain if s["action"] < 50)


def test_two_start_beam_with_refuel_pairs_replays_and_is_never_below_either_beam():
    for seed in (1000, 1001):
        first = adr.plan(None, "fuel", planner="beam:width=2,top_k=4", seed=seed)
        greedy_beam = adr.plan(None, "fuel", planner="beam:width=3,top_k=8", seed=seed)
        both = adr.plan(
            None,
            "fuel",
            planner="beam:width=2,top_k=4,greedy_width=3,polish=6000,near=3,refuel_pairs=true",
            seed=seed,
        )
        info = replay(both, "fuel", seed)
        assert info["visited_count"] == sum(1 for s in both if s["action"] < 50)
        reward = lambda p: sum(s["reward"] for s in p)  # noqa: E731
        assert reward(both) >= max(reward(first), reward(greedy_beam)) - 1e-9
