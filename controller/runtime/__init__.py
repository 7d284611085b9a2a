"""Running the controller: the paper's two-thread structure (Fig. 1–2), paced, async or lock-step.

- ``control_loop.py`` — the RT thread at 1 kHz and its non-RT side; ``loop_options.py`` its options and
  hooks; ``pacing.py``, ``scheduling.py``, ``timing.py`` the wall clock, the OS priorities and the per-tick
  instrumentation; ``reset.py`` back to standing;
- ``nonrt.py`` (a thread), ``nonrt_process.py`` (a worker process), ``exchange.py`` and ``snapshot_codec.py``
  (lock-free hand-over of states and snapshots);
- ``headless.py``, ``lockstep.py``, ``loop.py`` — reproducible lock-step runs and their async twin;
  ``recorder.py``, ``summary.py``, ``figures.py`` what a run writes;
- ``machine.py`` — what the machine is and how busy; ``sigterm.py`` — a clean stop from the first instant.

May import: ``controller.scenarios`` and everything below it; never the bus, the benchmarks or Zenoh.
"""
