"""ER Lab service: composes plants, learners and storage behind a FastAPI app and the `erlab` CLI."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("erlab")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"

__all__ = ["__version__"]
