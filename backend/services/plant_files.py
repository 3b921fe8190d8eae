"""The lab's plant files: kept under the data dir (``<data>/plants/<name>.toml``), where every worker of
the lab finds them (``ERLAB_PLANT_PATH``), added by ``erlab plants add`` while the lab runs or not."""

from __future__ import annotations

import os
from pathlib import Path

import plants
from plants import PlantEntry, PlantError
from plants._plant_file import check_text, parse, register_definition
from plants.registry import PLANT_PATH_ENV, Origin, PlantRegistry


def plant_dir(data_dir: Path) -> Path:
    return data_dir / "plants"


def use_plant_dir(data_dir: Path) -> None:
    """Put the lab's plant folder on ``ERLAB_PLANT_PATH`` (inherited by its workers) and read it."""
    folder = plant_dir(data_dir)
    folder.mkdir(parents=True, exist_ok=True)
    parts = [p for p in os.environ.get(PLANT_PATH_ENV, "").split(os.pathsep) if p]
    if str(folder) not in parts:
        os.environ[PLANT_PATH_ENV] = os.pathsep.join([str(folder), *parts])
    plants.refresh()


def add_plant_file(data_dir: Path, source: Path) -> PlantEntry:
    """Check a plant file and keep it in the lab's plant folder under its plant's name; its entry as it
    registers. Refused (``PlantError``) when it is malformed or its name belongs to another plant; the file
    is written whole or not at all (a running lab never reads half a file)."""
    try:
        text = source.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise PlantError(f"{source}: cannot read: {exc}") from None
    spec, _ = check_text(text, str(source))
    target = plant_dir(data_dir) / f"{spec.name}.toml"
    for held in plants.REGISTRY.entries():
        replaces_itself = held.origin.kind == "plant file" and Path(held.origin.name) == target
        if held.name == spec.name and not replaces_itself:
            raise PlantError(
                f"plant name {spec.name!r} is taken by the {held.origin.kind} plant from {held.origin.name}"
            )
    entry = register_definition(
        parse(text, str(source)),
        registry=PlantRegistry(load=False),
        origin=Origin("plant file", str(target), ""),
    )
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_suffix(".toml.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, target)
    return entry
