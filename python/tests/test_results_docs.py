"""The README's results table is what the committed results say: `results/readme_table.py`
prints it from the committed `summary.json` files, and the README holds exactly that table."""

from __future__ import annotations

import subprocess
import sys

from conftest import REPO


def readme_table() -> list[str]:
    lines = (REPO / "README.md").read_text(encoding="utf-8").splitlines()
    first = "| planner | nominal | time | fuel | s/case"
    head = next(i for i, l in enumerate(lines) if l.startswith(first))
    end = next(i for i in range(head, len(lines)) if not lines[i].startswith("|"))
    return lines[head:end]


def test_the_readme_table_is_the_committed_results():
    out = subprocess.run(
        [sys.executable, str(REPO / "results" / "readme_table.py")],
        cwd=REPO,
        check=True,
        capture_output=True,
        text=True,
    ).stdout.splitlines()
    table = readme_table()
    assert len(table) > 40
    missing = [l for l in out if l not in table]
    extra = [l for l in table if l not in out]
    assert out == table, f"not in the README: {missing[:3]}; not in the results: {extra[:3]}"


def summary_rows() -> dict[tuple[str, str], dict]:
    """The committed summaries' rows by (scenario, planner), as `readme_table.py` reads them."""
    import importlib.util

    path = REPO / "results" / "readme_table.py"
    spec = importlib.util.spec_from_file_location("readme_table", path)
    table = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(table)
    return table.load([str(REPO / f) for f in table.DEFAULT])[0]


def test_the_budget_table_quotes_the_committed_results():
    """Each row of "Which planner for which budget" quotes its planner's visits and gaps as
    the test table has them; a row "the same with `k=v,…`" is the row above with those
    parameters changed."""
    lines = (REPO / "README.md").read_text(encoding="utf-8").splitlines()
    first = "| seconds per case (nominal / time / fuel) | planner |"
    head = next(i for i, l in enumerate(lines) if l.startswith(first))
    rows, prev = summary_rows(), None
    checked = 0
    for line in lines[head + 2 :]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip("|").split("|")]
        planner = cells[1].split("`")[1]
        if cells[1].startswith("the same with"):
            params = dict(kv.split("=") for kv in prev.split(":", 1)[1].split(","))
            params.update(kv.split("=") for kv in planner.split(","))
            name = prev.split(":", 1)[0]
            planner = name + ":" + ",".join(f"{k}={v}" for k, v in params.items())
        got = [rows[(s, planner)] for s in ["nominal", "time", "fuel"]]
        assert cells[2] == " / ".join(f"{r['visits_mean']:.2f}" for r in got), line
        assert cells[3] == " / ".join(f"{r['gap_pct']:.1f}" for r in got) + " %", line
        prev, checked = planner, checked + 1
    assert checked >= 5
