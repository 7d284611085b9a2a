"""Where scenario and weight files live: the configuration directory and the names found there."""

from __future__ import annotations

import os
from pathlib import Path


def config_dir() -> Path:
    """The configuration directory: ``$WBC_STUDIO_CONFIG`` if set, else the repository's ``config/``."""
    override = os.environ.get("WBC_STUDIO_CONFIG")
    return Path(override) if override else Path(__file__).resolve().parents[2] / "config"


def scenario_names() -> list[str]:
    """Names of the scenario files in ``config/scenarios`` (without ``.toml``), sorted."""
    return sorted(p.stem for p in (config_dir() / "scenarios").glob("*.toml"))


def weight_file_names() -> list[str]:
    """Names of the weight files in ``config/weights`` (without ``.toml``), sorted."""
    return sorted(p.stem for p in (config_dir() / "weights").glob("*.toml"))


def is_path(name_or_path: str) -> bool:
    return name_or_path.endswith(".toml") or os.sep in name_or_path or "/" in name_or_path
