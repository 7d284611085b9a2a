"""The paper's controller and nothing else: the maths of sections II–III, no threads, no I/O, no Zenoh.

- ``kinematics.py`` — one robot state per thread on Pinocchio: frames, velocities, drifts, h = b + g, A⁻¹;
- ``dynamics.py`` — the contact-constrained terms (eq. 2–8) → one immutable ``DynamicsSnapshot``;
- ``linalg.py`` — the complete orthogonal decomposition (eq. 16–20) and its SVD twin;
- ``priority.py`` — the dynamically consistent priority recursion (eq. 3, 4, 7, 12);
- ``contacts.py`` — plane contacts: the grasp map G (eq. 14) and the rows of eq. 15;
- ``tasks/`` — operational-space tasks and their stacked evaluation (section IV);
- ``capture.py`` — capture-point limits on the CoM task's reference (not in the paper);
- ``qp_terms.py``, ``qp.py`` — the task-oriented QP (eq. 9–15) on proxsuite;
- ``step.py`` — one RT tick: ``WholeBodyController``.

May import: ``controller.errors`` only (and numpy, scipy, Pinocchio, proxsuite). Nothing here knows about
the simulator, the scenario files, the real-time loop or the bus; ``tests/test_layout.py`` keeps it so.
"""
