"""The dependency rule of ARCHITECTURE.md, enforced by reading every module's imports."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
PACKAGES = ("plants", "learners", "storage", "backend", "erlab")
# package -> the first-party packages it may import
ALLOWED = {
    "plants": {"plants"},
    "learners": {"learners", "plants"},
    "storage": {"storage"},
    "backend": {"backend", "plants", "learners", "storage", "erlab"},
    # the Python client reaches the lab over HTTP and WebSocket only: nothing of the lab's code runs in a script
    "erlab": {"erlab"},
}
# Pure numerical packages do no I/O and know nothing of HTTP or SQL.
FORBIDDEN_THIRD_PARTY = {
    "plants": {"sqlite3", "fastapi", "httpx", "uvicorn", "zenoh", "starlette", "viser", "socket"},
    "learners": {"sqlite3", "fastapi", "httpx", "uvicorn", "zenoh", "starlette", "viser", "socket"},
    "storage": {"fastapi", "httpx", "uvicorn", "zenoh", "starlette", "numba", "gymnasium"},
    "erlab": {"sqlite3", "fastapi", "uvicorn", "zenoh", "starlette", "numba", "gymnasium", "viser"},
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
        re.findall(
            r"`((?:plants|learners|storage|backend|erlab|frontend|tests|benchmarks|deploy)/[\w/.-]*)`", text
        )
    )
    assert len(named) > 40
    missing = sorted(p for p in named if not (REPO / p.rstrip("/")).exists())
    assert missing == [], f"ARCHITECTURE.md names what does not exist: {missing}"


def test_no_file_outside_the_registry_lists_the_plants() -> None:
    """Plants are found through plants/registry.py: no list of them is written anywhere else (the paper's
    reproduction suites are named after the plants they reproduce, and say so)."""
    import re

    names = r"[\"'](pendulum|manipulator|goalkeeper)[\"']"
    listing = re.compile(rf"{names}[^\n]{{0,80}}\n?[^\n]{{0,80}}{names}")
    found = []
    for folder in ("backend", "learners", "storage", "frontend/src"):
        for path in sorted((REPO / folder).rglob("*")):
            if path.suffix not in (".py", ".ts") or "reproduction" in path.parts:
                continue
            text = path.read_text(encoding="utf-8")
            for match in listing.finditer(text):
                if match.group(1) == match.group(2):
                    continue  # one plant named twice (an example), not a list
                line = text.count("\n", 0, match.start()) + 1
                if "SUITE" not in text.splitlines()[line - 1]:
                    found.append(f"{path.relative_to(REPO)}:{line}")
    assert found == [], f"plant names listed outside the registry: {found}"
