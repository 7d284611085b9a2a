"""The comparison controllers of section V, on the same robot, tasks, contacts, constraints and limits.

- ``pinv`` is not here: it is the proposed controller with the plain pseudo-inverse resolution (section
  IV-A-3, ``dynamics.compute_snapshot(resolution="pseudo_inverse")``);
- :class:`WeightedQpController` (``qp``): the weighted QP-WBC of eq. 22–25, a soft hierarchy;
- :class:`HierarchicalQpController` (``hqp``): one QP per priority level, a strict hierarchy.

Both share ``terms.py`` (eq. 1 and the contact constraint over (q̈, F_c)), ``dense_qp.py`` (proxsuite,
allocated once, warm-started) and the tick of ``base.py``. ``methods.py`` switches a running controller
between the four methods between two ticks.

May import: ``controller.wbc`` and ``controller.errors``.
"""

from controller.baselines.base import JointSpaceController
from controller.baselines.hqp import HierarchicalQpController
from controller.baselines.weighted_qp import ACCELERATION_WEIGHT, TORQUE_WEIGHT, WeightedQpController

__all__ = [
    "ACCELERATION_WEIGHT",
    "TORQUE_WEIGHT",
    "HierarchicalQpController",
    "JointSpaceController",
    "WeightedQpController",
]
