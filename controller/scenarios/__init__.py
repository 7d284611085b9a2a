"""Scenarios as data, and the controller they assemble.

- ``spec.py`` — the frozen dataclasses of a validated scenario; ``loader.py`` reads and validates the TOML
  files (``docs/scenarios.md``), ``weights.py`` the weight sets H_i, ``locations.py`` where the files are,
  ``toml_table.py`` typed reads with the key path in every error;
- ``trajectory.py``, ``glide.py``, ``targets.py`` — the desired task trajectories x_d(t): scripted C² motions
  (Fig. 4) and glides to commanded targets;
- ``assembly.py`` — a scenario wired to the robot: tasks, contacts, torque limits, weights → a controller;
  ``source.py`` — the same as picklable data, so that a worker process builds the same controller.

May import: ``controller.wbc``, ``controller.baselines``, ``controller.robot`` and ``controller.errors``.
"""
