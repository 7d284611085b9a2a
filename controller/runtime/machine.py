"""The machine a measurement ran on, and how busy it was (benchmarks quote this beside their numbers)."""

from __future__ import annotations

import multiprocessing
import os
import platform
import resource
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _numpy_blas() -> str:
    try:
        from threadpoolctl import threadpool_info

        libs = [
            f"{i.get('internal_api')} {i.get('version')} ({i.get('num_threads')} threads)"
            for i in threadpool_info()
        ]
        if libs:
            return "; ".join(libs)
    except ImportError:
        pass
    config: Any = np.show_config(mode="dicts")
    blas = config.get("Build Dependencies", {}).get("blas", {})
    threads = os.environ.get("OPENBLAS_NUM_THREADS", "default")
    return f"{blas.get('name', '?')} {blas.get('version', '?')} (OPENBLAS_NUM_THREADS={threads})"


def machine_info() -> dict[str, Any]:
    """CPU model, core count, Python version, numpy's BLAS, and the 1-minute load average."""
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "numpy_blas": _numpy_blas(),
        "load_avg_1min": os.getloadavg()[0],
    }


def _stat_fields(pid: int | str) -> list[str]:
    """``/proc/<pid>/stat`` after the command name: [0] is field 3 (state), [11] and [12] fields 14 and 15
    (utime, stime [clock ticks]), [19] field 22 (start time [clock ticks since boot]). Raises OSError."""
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()


@dataclass(frozen=True)
class ProcessUse:
    """One process of this machine: pid, age [s], CPU time so far [s] and command line."""

    pid: int
    age_s: float
    cpu_s: float
    command: str


def processes() -> list[ProcessUse]:
    """Every live process of this machine (Linux ``/proc``; elsewhere none), by pid; zombies left out."""
    found = []
    tick = os.sysconf("SC_CLK_TCK")
    try:
        uptime = float(Path("/proc/uptime").read_text().split()[0])
        entries = [e for e in Path("/proc").iterdir() if e.name.isdigit()]
    except OSError:
        return []
    for entry in entries:
        try:
            argv = (entry / "cmdline").read_bytes().split(b"\0")
            stat = _stat_fields(entry.name)
        except OSError:
            continue
        if stat[0] == "Z":
            continue
        cpu = (int(stat[11]) + int(stat[12])) / tick
        age = uptime - int(stat[19]) / tick
        command = " ".join(a.decode(errors="replace") for a in argv if a)
        found.append(ProcessUse(int(entry.name), age, cpu, command))
    return sorted(found, key=lambda p: p.pid)


def is_controller(command: str) -> bool:
    """A ``wbc-studio controller`` command line: ``python -m controller.cli controller …`` or the console
    script, started by Python or as the script itself (``timeout 60 python -m …``: its python child is)."""
    words = command.split()
    if not words or not Path(words[0]).name.startswith(("python", "wbc-studio")):
        return False
    for i, word in enumerate(words):
        if word == "controller.cli" or Path(word).name == "wbc-studio":
            return words[i + 1 : i + 2] == ["controller"]  # the subcommand right after the program
    return False


def running_controllers() -> list[ProcessUse]:
    """Every live ``wbc-studio controller`` process of this machine (Linux ``/proc``; elsewhere none).

    Twice a controller orphaned by a killed studio ran on, busy-waiting at nice −20, and starved every run
    beside it for half an hour; the test suite names them in its header.
    """
    return [p for p in processes() if is_controller(p.command)]


def cpu_shares(
    before: list[ProcessUse], after: list[ProcessUse], wall_s: float, group: Callable[[ProcessUse], str]
) -> dict[str, float]:
    """Cores each group of processes used between two :func:`processes` readings ``wall_s`` apart
    [cores], largest first; a process that started in between counts from zero."""
    start = {p.pid: p.cpu_s for p in before}
    out: dict[str, float] = {}
    for p in after:
        name = group(p)
        out[name] = out.get(name, 0.0) + (p.cpu_s - start.get(p.pid, 0.0)) / wall_s
    return dict(sorted(((k, round(v, 3)) for k, v in out.items()), key=lambda kv: -kv[1]))


def _jiffies() -> tuple[int, int, int]:
    """(busy, steal, total) CPU jiffies of the whole machine since boot (busy excludes steal)."""
    fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:8]]
    idle = fields[3] + fields[4]
    steal = fields[7] if len(fields) > 7 else 0
    return sum(fields) - idle - steal, steal, sum(fields)


@dataclass
class LoadMeter:
    """How busy the machine was during a measurement, and how much of that was this process tree.

    ``start()`` before, ``stop()`` after; ``foreign_cores`` is the average number of cores used by
    *other* processes meanwhile (the noise the measurement competed with) and ``steal_cores`` the
    CPU time the hypervisor gave to other guests.
    """

    busy_cores: float = float("nan")
    own_cores: float = float("nan")
    steal_cores: float = float("nan")

    def start(self) -> None:
        """Take the first sample."""
        self._jiffies = _jiffies()
        self._own = self._own_seconds()
        self._wall = os.times().elapsed

    def stop(self) -> None:
        """Take the second sample and compute the averages."""
        busy0, steal0, total0 = self._jiffies
        busy1, steal1, total1 = _jiffies()
        cores = os.cpu_count() or 1
        wall = os.times().elapsed - self._wall
        if total1 > total0 and wall > 0:
            self.busy_cores = cores * (busy1 - busy0) / (total1 - total0)
            self.steal_cores = cores * (steal1 - steal0) / (total1 - total0)
            self.own_cores = (self._own_seconds() - self._own) / wall

    @property
    def foreign_cores(self) -> float:
        """Average cores used by other processes [cores]."""
        return max(0.0, self.busy_cores - self.own_cores)

    @staticmethod
    def _own_seconds() -> float:
        """CPU seconds of this process, its finished children and its running children (the worker)."""
        own = resource.getrusage(resource.RUSAGE_SELF)
        done = resource.getrusage(resource.RUSAGE_CHILDREN)
        running = 0.0
        for child in multiprocessing.active_children():
            if child.pid is None:
                continue
            try:
                fields = _stat_fields(child.pid)
                running += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
            except (OSError, IndexError, ValueError):
                pass
        return own.ru_utime + own.ru_stime + done.ru_utime + done.ru_stime + running
