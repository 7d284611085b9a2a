"""The one exception root of WBC Studio and its few specialisations.

Every error a user can cause names what is wrong and what is allowed, e.g.
``unknown task 'rhnad'; tasks are: com, rhand_pos, trunk_ori``.
"""

from __future__ import annotations


class WbcError(Exception):
    """Root of every error raised on purpose by WBC Studio."""


class ConfigError(WbcError):
    """A configuration or scenario file is malformed: names the file, the key path and what is allowed."""

    def __init__(self, source: str, key_path: str, message: str) -> None:
        self.source = source
        self.key_path = key_path
        self.message = message
        where = f"{source}: {key_path}" if key_path else source
        super().__init__(f"{where}: {message}")


class ModelError(WbcError):
    """The robot model is inconsistent (a missing frame, a joint name that does not exist, ...)."""


class SolverError(WbcError):
    """The QP could not be solved; the caller keeps the last safe command."""
