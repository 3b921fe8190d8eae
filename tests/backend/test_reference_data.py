"""The near-optimal reference the lab ships (backend/services/reference_data) is what value iteration gives
now: a change to the plant or the solver that moves it fails here, not silently on the dashboard."""

from __future__ import annotations

import json

import pytest

from backend.services.reference import compute, shipped_path


def test_the_shipped_pendulum_reference_is_recomputed_exactly() -> None:
    shipped = json.loads(shipped_path("pendulum").read_text())
    fresh = compute("pendulum")
    assert shipped["grid"] == fresh["grid"] == 401
    assert shipped["mean_return"] == pytest.approx(fresh["mean_return"], rel=1e-9)
