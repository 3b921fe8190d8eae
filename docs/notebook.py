# ---
# jupyter:
#   jupytext:
#     formats: py:percent
#   kernelspec:
#     display_name: Python 3
#     name: python3
# ---

# %% [markdown]
# # ER Lab from a notebook
#
# A small experiment from Python, with `erlab.Lab`. It compares ER-Q-learning with Q(λ) on the pendulum
# over three seeds, plots the mean curves with their 95% bands, sweeps α, picks the best point and exports
# its samples. Open it in Jupyter (jupytext reads this percent format), or run it as a script:
# `python docs/notebook.py`. It needs a running lab (`make run`). The token comes from `ERLAB_TOKEN` or
# from the lab's login file. `ERLAB_NOTEBOOK_QUICK=1` makes every run a few short trajectories (the
# test suite runs it that way: `tests/backend/test_notebook.py`).

# %%
import os
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # a script or a test has no display; in Jupyter, delete this line
import matplotlib.pyplot as plt
import numpy as np

import erlab

lab = erlab.Lab(os.environ.get("ERLAB_URL", "http://127.0.0.1:8000"))
quick = os.environ.get("ERLAB_NOTEBOOK_QUICK") == "1"
out = Path(os.environ.get("ERLAB_NOTEBOOK_OUT", "."))
trajectories, settings = (4, {"T": 100, "eval_every": 1}) if quick else (60, {"eval_every": 5})
print(lab, lab.health()["status"])

# %% [markdown]
# ## Two algorithms, three seeds
# `create_experiment` queues every run at once. `wait()` follows the lab's event streams and does not
# poll. A run that fails raises `erlab.SessionFailedError` with the run's own error.

# %%
experiment = lab.create_experiment(
    "notebook: ER-Q vs Q(λ)",
    "pendulum",
    ["er-q-samples", "q-lambda"],
    runs=3,
    trajectories=trajectories,
    params=settings,
)
experiment.wait()
curves = experiment.curves().to_frame()  # one row per algorithm and time: mean, ci_low, ci_high, min, max
curves.groupby("algorithm")["mean"].last()

# %%
fig, ax = plt.subplots(figsize=(7, 4))
for algorithm, rows in curves.groupby("algorithm"):
    ax.plot(rows["interaction_time"], rows["mean"], label=f"{algorithm} (mean of {rows['runs'].iloc[0]})")
    ax.fill_between(rows["interaction_time"], rows["ci_low"], rows["ci_high"], alpha=0.25)
ax.set_xlabel("interaction time [s]")
ax.set_ylabel("average return over X0")
ax.legend()
fig.savefig(out / "notebook-curves.png", dpi=100)

# %% [markdown]
# ## Which α? A sweep, ranked on the lab
# Each point of the grid is an experiment. The lab ranks the points with 95% CIs. `points()` is the ranking
# as a table.

# %%
sweep = lab.create_sweep(
    "notebook: alpha",
    "pendulum",
    "er-q-samples",
    {"alpha": [0.1, 0.3]},
    runs=1 if quick else 3,
    trajectories=trajectories,
    params=settings,
)
sweep.wait()
ranking = sweep.points().to_frame()
best = sweep.best()
print("best point:", best["params"], "score", best["score"]["value"])
ranking

# %% [markdown]
# ## The runs that pass a condition, and the best point's samples
# The lab evaluates the conditions. The run table's search box takes the same words.

# %%
good = lab.sessions(where="alpha>=0.1 final_return>-100000", plant="pendulum").to_frame()
print(len(good), "runs pass")
samples = lab.experiment(best["experiment"]).sessions[0].samples()
np.savez(out / "best-point-samples.npz", **samples)
print({name: array.shape for name, array in samples.items()})
