"""Measurements and comparisons: ``wbc-studio bench``, ``bus-bench``, ``load-bench``, ``encode-bench``,
``loop-bench``, ``probe`` and ``compare`` (``commands.py``: their arguments and what they print).

- ``cost.py`` — the paper's computation-cost experiment (section IV-D: Fig. 14, Table 3) → ``bench.json``;
  ``configs.py`` its controller configurations, ``shadow.py`` timing them on the states of one robot,
  ``figure.py`` Fig. 14 and Table 3;
- ``bus_bench.py`` — late ticks with the state published at 1 kHz vs not; ``probe.py`` a running
  controller measured over Zenoh;
- ``load.py`` — scenario #1's CoM move beside busy loops against lock-step; ``encode_bench.py`` the state
  encoder, native and Python; ``loop_bench.py`` the paced loop per pacing and non-RT carrier;
- ``compare.py``, ``compare_figures.py`` — one scenario, several methods, side by side (section V).

May import: anything in ``controller`` but ``cli``.
"""
