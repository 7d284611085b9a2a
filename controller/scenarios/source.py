"""Where a controller comes from, as picklable data: a worker process rebuilds the same controller."""

from __future__ import annotations

from dataclasses import dataclass

from controller.scenarios.assembly import Assembly, assemble, load_spec


@dataclass(frozen=True)
class AssemblySource:
    """How to build a controller (picklable, unlike the assembled objects).

    Attributes:
        scenario: Scenario name (``config/scenarios/NAME.toml``) or path.
        weights: Weight set name or file (None: the scenario's default).
        method: Controller method (None: the scenario's).
        decomposition: "cod" or "svd" (None: the scenario's).
        backend: "native" or "python" (None: the scenario's).
    """

    scenario: str = "paper-1"
    weights: str | None = None
    method: str | None = None
    decomposition: str | None = None
    backend: str | None = None

    def build(self) -> Assembly:
        """Load the scenario and assemble its controller (validates everything, raises WbcError)."""
        spec, robot = load_spec(self.scenario)
        return assemble(spec, robot, self.weights, self.method, self.decomposition, self.backend)
