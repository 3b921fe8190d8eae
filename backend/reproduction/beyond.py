"""docs/reproduction/beyond.md (being written)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from backend.reproduction.suites import Suite


def write_beyond(suite: Suite, results: dict[str, Any], *, out_dir: Path, command: str) -> Path:
    path = out_dir / f"{suite.name}.md"
    path.write_text(f"# {suite.title}\n\n`{command}`\n")
    return path
