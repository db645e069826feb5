"""Shared fixtures: the repository, the reference model, the CLI binary."""

from __future__ import annotations

import importlib.util
import os
import shutil
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "tests" / "data"


@pytest.fixture(scope="session")
def ref():
    """The spec's executable reference model (`tests/data/adr_reference.py`, a copy of
    `../shared/spec/adr_reference.py`)."""
    spec = importlib.util.spec_from_file_location("adr_reference", DATA / "adr_reference.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["adr_reference"] = mod  # its dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="session")
def adr_eval() -> str:
    """The `adr-eval` binary: $ADR_EVAL, else target/release/adr-eval, else on PATH. With
    $ADR_EVAL set (as `.ci/run` does) a missing binary fails instead of skipping."""
    given = os.environ.get("ADR_EVAL")
    if given:
        assert Path(given).is_file(), f"$ADR_EVAL={given} does not exist"
        return given
    for cand in (REPO / "target" / "release" / "adr-eval", shutil.which("adr-eval")):
        if cand and Path(cand).is_file():
            return str(cand)
    pytest.skip("adr-eval not built (cargo build --release) and $ADR_EVAL not set")
