"""Run every benchmark in this folder with its defaults (``make bench``)."""

import subprocess
import sys
from pathlib import Path

here = Path(__file__).parent
for script in (
    "replay.py",
    "storage.py",
    "ingest.py",
    "api.py",
    "api_scale.py",
    "run_table.py",
    "cli.py",
    "cluster.py",
    "realtime.py",
    "rig_under_load.py",
    "paper_pendulum.py",
    "worker_kills.py",
    "http_attacks.py",
):
    print(f"== {script}", flush=True)
    subprocess.run([sys.executable, str(here / script)], check=True)
