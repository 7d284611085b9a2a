"""Weight sets H_i = h_i·I (eq. 10, section III-A-4): by priority, identical (IV-B-3), or from a file."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from pathlib import Path
from types import MappingProxyType

from controller.errors import ConfigError, WbcError
from controller.scenarios.locations import config_dir, is_path, weight_file_names
from controller.scenarios.spec import (
    IDENTICAL_WEIGHT,
    WEIGHT_MAX,
    WEIGHT_MIN,
    ScenarioSpec,
    TaskSpec,
    WeightSet,
)
from controller.scenarios.toml_table import Table as _Table
from controller.scenarios.toml_table import listing as _listing
from controller.scenarios.toml_table import read_toml as _read_toml


def priority_weights(tasks: Iterable[TaskSpec], ratio: float = 1e2, lowest: float = 1e3) -> WeightSet:
    """Weights by priority (paper III-A-4): H_1 ≥ … ≥ H_m ≫ H_{m+1} = 1.

    The lowest-priority amendable task gets ``lowest``; each level above gets ``ratio`` times more, capped at
    1e12. Tasks with ``amend = False`` are not QP variables: they do not count as levels and get ``lowest``.

    Args:
        tasks: The scenario's tasks.
        ratio: Factor between adjacent priority levels (the paper suggests 10²–10³) [-], ≥ 1.
        lowest: h of the lowest amendable task [-], in [1e-3, 1e12].

    Returns:
        The weight set named "priority" with contact weight 1.
    """
    if not (ratio >= 1.0 and WEIGHT_MIN <= lowest <= WEIGHT_MAX):
        raise WbcError(f"priority_weights needs ratio ≥ 1 and lowest in [{WEIGHT_MIN:g}, {WEIGHT_MAX:g}]")
    ordered = sorted(tasks, key=lambda t: t.priority)
    levels = [t for t in ordered if t.amend]
    weights = {t.name: lowest for t in ordered}
    for rank, task in enumerate(reversed(levels)):
        weights[task.name] = min(lowest * ratio**rank, WEIGHT_MAX)
    return WeightSet("priority", MappingProxyType(weights), 1.0, "by priority (paper III-A-4)")


def weight_set(table: _Table, name: str, tasks: Sequence[TaskSpec]) -> WeightSet:
    table.only(("description", "contact", "default", "tasks"))
    bounds = {"ge": WEIGHT_MIN, "le": WEIGHT_MAX}
    description = table.string("description", "")
    contact = table.number("contact", 1.0, **bounds)
    default = table.optional_number("default", **bounds)
    listed = table.table("tasks")
    names = [t.name for t in tasks]
    listed.only(names, "task")
    weights = dict(priority_weights(tasks).tasks)
    for task in tasks:  # listed, else the set's default, else the task's own weight, else by priority
        if task.name in listed.data:
            weights[task.name] = listed.number(task.name, **bounds)
        elif default is not None:
            weights[task.name] = default
        elif task.weight is not None:
            weights[task.name] = task.weight
    return WeightSet(name, MappingProxyType(weights), contact, description)


def builtin_weight_sets(tasks: Sequence[TaskSpec]) -> dict[str, WeightSet]:
    priority = {"description": "by priority (paper III-A-4), task weights where given"}
    identical = {"description": "identical 1e7 for all tasks (paper IV-B-3)", "default": IDENTICAL_WEIGHT}
    return {
        "priority": weight_set(_Table(priority, "<built-in>"), "priority", tasks),
        "identical": weight_set(_Table(identical, "<built-in>"), "identical", tasks),
    }


def load_weights(name_or_path: str, scenario: ScenarioSpec) -> WeightSet:
    """A weight set for ``scenario``.

    Args:
        name_or_path: A name of ``scenario.weight_sets`` (which always holds "priority" and "identical"), the
            name of a file ``config/weights/<name>.toml``, or a path to such a file.
        scenario: The scenario whose tasks the weights are for.

    Returns:
        The weight set, with one entry per task of the scenario.

    Raises:
        ConfigError: If the name is unknown or the file is malformed (unknown task names list the tasks).
    """
    if name_or_path in scenario.weight_sets:
        return scenario.weight_sets[name_or_path]
    if is_path(name_or_path):
        path = Path(name_or_path)
    else:
        path = config_dir() / "weights" / f"{name_or_path}.toml"
        if not path.is_file():
            raise ConfigError(
                scenario.source,
                "weight_sets",
                f"unknown weight set {name_or_path!r}; sets are: {_listing(scenario.weight_sets)}; "
                f"weight files are: {_listing(weight_file_names())}",
            )
    return weight_set(_read_toml(path), path.stem, scenario.tasks)
