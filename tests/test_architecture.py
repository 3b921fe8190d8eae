"""The dependency rule of ARCHITECTURE.md, enforced by reading every module's imports."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ("plants", "learners", "storage", "backend")
# package -> the first-party packages it may import
ALLOWED = {
    "plants": {"plants"},
    "learners": {"learners", "plants"},
    "storage": {"storage"},
    "backend": {"backend", "plants", "learners", "storage"},
}
# Pure numerical packages do no I/O and know nothing of HTTP or SQL.
FORBIDDEN_THIRD_PARTY = {
    "plants": {"sqlite3", "fastapi", "httpx", "uvicorn", "zenoh", "starlette", "viser", "socket"},
    "learners": {"sqlite3", "fastapi", "httpx", "uvicorn", "zenoh", "starlette", "viser", "socket"},
    "storage": {"fastapi", "httpx", "uvicorn", "zenoh", "starlette", "numba", "gymnasium"},
}


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(), filename=str(path))
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            found.add(node.module.split(".")[0])
    return found


def test_packages_import_only_downstream() -> None:
    violations = []
    checked = 0
    for package in PACKAGES:
        for path in (REPO / package).rglob("*.py"):
            checked += 1
            first_party = imports_of(path) & set(PACKAGES)
            bad = first_party - ALLOWED[package]
            bad |= imports_of(path) & FORBIDDEN_THIRD_PARTY.get(package, set())
            if bad:
                violations.append(f"{path.relative_to(REPO)} imports {sorted(bad)}")
    assert checked > 10
    assert not violations, "\n".join(violations)


def test_rule_catches_a_violation(tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import sqlite3\nfrom backend.config import Settings\n")
    assert imports_of(bad) == {"sqlite3", "backend"}


def test_architecture_names_real_modules() -> None:
    text = (REPO / "ARCHITECTURE.md").read_text()
    for module in (
        "plants/pendulum.py",
        "plants/spec.py",
        "learners/loop.py",
        "learners/_replay.py",
        "backend/app.py",
        "backend/config.py",
    ):
        assert module in text, f"ARCHITECTURE.md does not mention {module}"
        assert (REPO / module).exists()


def test_every_path_architecture_names_exists() -> None:
    """ARCHITECTURE.md stays true: every file or folder it names in backticks is in the tree."""
    import re

    text = (REPO / "ARCHITECTURE.md").read_text()
    named = set(
        re.findall(r"`((?:plants|learners|storage|backend|frontend|tests|benchmarks|deploy)/[\w/.-]*)`", text)
    )
    assert len(named) > 40
    missing = sorted(p for p in named if not (REPO / p.rstrip("/")).exists())
    assert missing == [], f"ARCHITECTURE.md names what does not exist: {missing}"
