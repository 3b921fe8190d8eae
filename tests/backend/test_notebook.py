"""docs/notebook.py (a jupytext notebook in percent format) executed end to end against a lab it does not
know the internals of: two algorithms on three seeds, their mean curves with bands in a figure, a sweep's
best point, that point's samples exported. The figure is checked to hold both curves."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from tests.conftest import REPO, start_server, stop_server

# matplotlib's first two colours: the two algorithms' lines
LINE_COLOURS = ((0x1F, 0x77, 0xB4), (0xFF, 0x7F, 0x0E))


def test_the_notebook_runs_against_a_real_lab(tmp_path: Path) -> None:
    server = start_server(tmp_path / "lab")
    try:
        out = tmp_path / "out"
        out.mkdir()
        env = {
            **os.environ,
            "ERLAB_URL": server.url,
            "ERLAB_TOKEN": server.token,
            "ERLAB_NOTEBOOK_QUICK": "1",
            "ERLAB_NOTEBOOK_OUT": str(out),
            "MPLBACKEND": "Agg",
        }
        ran = subprocess.run(
            [sys.executable, str(REPO / "docs" / "notebook.py")],
            cwd=tmp_path,
            env=env,
            capture_output=True,
            text=True,
            timeout=600,
        )
        assert ran.returncode == 0, ran.stderr[-3000:]
        assert "best point: {'alpha':" in ran.stdout and "runs pass" in ran.stdout
        figure = np.asarray(Image.open(out / "notebook-curves.png").convert("RGB")).astype(int)
        for colour in LINE_COLOURS:
            near = np.all(np.abs(figure - np.array(colour)) <= 12, axis=2)
            assert near.sum() > 200, f"no curve of colour {colour} in the figure ({near.sum()} pixels)"
        with np.load(out / "best-point-samples.npz") as samples:
            assert samples["x"].shape == (400, 2) and np.all(np.isfinite(samples["r"]))
    finally:
        stop_server(server)
