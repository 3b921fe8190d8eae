"""A sweep's setting importance finds the setting the score depends on, and gives no estimate from too little."""

from __future__ import annotations

import itertools

from backend.services.sweep_importance import importance


def test_the_setting_the_score_follows_takes_nearly_all_the_importance() -> None:
    grid = itertools.product([0.05, 0.1, 0.2, 0.4], [10, 20], ["epsilon", "softmax"])
    points = [({"alpha": a, "N": n, "exploration": e}, -1000 * a + (n % 7) * 1e-3) for a, n, e in grid]
    shares = importance(points)
    assert shares is not None and set(shares) == {"alpha", "N", "exploration"}
    assert abs(sum(shares.values()) - 1) < 1e-9 and shares["alpha"] > 0.95
    assert importance(points) == shares  # the same fit for the same points (cached, seeded)


def test_too_little_to_estimate_from_gives_no_estimate() -> None:
    assert importance([({"alpha": 0.1, "N": 10}, -1.0)] * 3) is None  # three points
    assert importance([({"alpha": a}, -a) for a in (0.1, 0.2, 0.3, 0.4)]) is None  # one setting
    assert importance([({"alpha": a, "N": 1}, -1.0) for a in (0.1, 0.2, 0.3, 0.4)]) is None  # no variation
    unmeasured = [({"alpha": a, "N": 1}, None) for a in (0.1, 0.2, 0.3, 0.4)]
    assert importance(unmeasured) is None
