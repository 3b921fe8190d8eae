"""HTTP API of the lab, mounted under ``/api``."""
