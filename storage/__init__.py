"""Crash-safe SQLite record of sessions, samples, snapshots and evaluations (to be built: issue 5)."""
