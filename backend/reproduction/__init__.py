"""Reproducing the paper's Section IV through the lab's own experiment machinery.

Public face: ``SUITES`` / ``suite`` (what each reproduction runs), ``run_suite`` (run one through a lab's
REST API), ``write`` (the report), ``embedded_lab`` / ``emulated_rigs`` (where it runs; the lab reached through ``erlab.Lab``).
"""

from backend.reproduction.lab import LabError, embedded_lab, emulated_rigs, rig_ids
from backend.reproduction.report import write
from backend.reproduction.runner import run_suite, seeds_taken
from backend.reproduction.suites import RIG_REALISM, SUITES, Suite, suite

__all__ = [
    "RIG_REALISM",
    "SUITES",
    "LabError",
    "Suite",
    "embedded_lab",
    "emulated_rigs",
    "rig_ids",
    "run_suite",
    "seeds_taken",
    "suite",
    "write",
]
