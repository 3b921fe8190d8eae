"""The near-optimal reference the lab ships (backend/services/reference_data) is what value iteration gives
now: a change to the plant or the solver that moves it fails here, not silently on the dashboard."""

from __future__ import annotations

import json

import pytest

from backend.services.reference import compute, convergence_entry, shipped, shipped_path


def test_the_shipped_pendulum_reference_is_recomputed_exactly() -> None:
    shipped = json.loads(shipped_path("pendulum").read_text())
    fresh = compute("pendulum")
    assert shipped["grid"] == fresh["grid"] == 401
    assert shipped["mean_return"] == pytest.approx(fresh["mean_return"], rel=1e-9)


def test_the_fine_reference_is_its_convergence_extrapolated_and_its_residual_below_every_gap() -> None:
    """The fine reference the reports judge gaps by: its coarsest entry is the 401 grid recomputed above, its
    limit and residual follow from its own values, and the residual is far below the smallest gap to
    near-optimal any report quotes (ER-Q's ~2.3%)."""
    fine = shipped("pendulum")
    assert fine is not None and fine["grid"] == 3201
    coarse = json.loads(shipped_path("pendulum").read_text())
    values = [c["mean_return"] for c in fine["convergence"]]
    assert fine["convergence"][0] == {"grid": 401, "mean_return": coarse["mean_return"]}
    assert values == sorted(values) and fine["mean_return"] == values[-1]  # each doubling improves it
    grids = tuple(c["grid"] for c in fine["convergence"])
    assert convergence_entry("pendulum", grids, values) == fine
    assert fine["residual_fraction"] < 0.001 < 0.02


def test_a_grid_sequence_that_does_not_converge_is_refused() -> None:
    with pytest.raises(ValueError, match="do not converge"):
        convergence_entry("pendulum", (401, 801, 1601), [-1390.0, -1380.0, -1385.0])


@pytest.mark.long
def test_the_fine_references_second_grid_is_recomputed() -> None:
    fine = shipped("pendulum")
    assert fine is not None
    second = fine["convergence"][1]
    assert compute("pendulum", second["grid"])["mean_return"] == pytest.approx(
        second["mean_return"], rel=1e-9
    )
