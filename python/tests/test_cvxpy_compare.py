"""The Section 2.5.1 step against cvxpy (python/examples/cvxpy_compare.py): the same
first inputs to 1e-6 along a trajectory. `make test` installs cvxpy for it."""

import sys
from pathlib import Path

import pytest

cp = pytest.importorskip("cvxpy")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
import cvxpy_compare  # noqa: E402


def test_dmpc_and_cvxpy_give_the_same_first_inputs():
    out = cvxpy_compare.compare(steps=25, seed=3, verbose=False)
    assert out["max_input_difference"] < 1e-6, out
    assert out["steps"] == 25
