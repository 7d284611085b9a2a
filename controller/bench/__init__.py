"""Measurements and comparisons: ``wbc-studio bench``, ``bus-bench``, ``probe`` and ``compare``.

- ``cost.py`` — the paper's computation-cost experiment (section IV-D: Fig. 14, Table 3) → ``bench.json``;
  ``configs.py`` its controller configurations, ``shadow.py`` timing them on the states of one robot,
  ``figure.py`` Fig. 14 and Table 3;
- ``bus_bench.py`` — late ticks with the state published at 1 kHz vs not; ``probe.py`` a running
  controller measured over Zenoh;
- ``compare.py``, ``compare_figures.py`` — one scenario, several methods, side by side (section V).

May import: anything in ``controller`` but ``cli``.
"""
