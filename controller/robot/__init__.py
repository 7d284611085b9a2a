"""The robot: its model (MuJoCo's MJCF and the matching Pinocchio model), standing posture and simulation.

- ``model.py`` — ``RobotModel``: the MJCF scene compiled by MuJoCo, the Pinocchio model built from it, and
  the conversions between their conventions (quaternions, free-joint velocities, forces);
- ``standing.py`` — the standing posture, solved at load by a small two-priority IK;
- ``sim.py`` — MuJoCo behind ``reset``, ``state``, ``apply``, ``step``, with the measured contact wrenches.

May import: ``controller.errors`` only (and numpy, MuJoCo, Pinocchio).
"""
