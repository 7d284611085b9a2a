"""Zenoh session settings: ``config/zenoh/{controller,client}.json5`` plus command-line overrides.

The controller is a peer listening on ``tcp/127.0.0.1:7447``; tools and the web studio are clients that
connect to it. Scouting (multicast and gossip) stays off in both files (design.md §7): :func:`check_scouting`
refuses a file that turns it on, so nothing ever leaves loopback unless an endpoint says so.
"""

from __future__ import annotations

import json
import socket
from pathlib import Path

import zenoh

from controller.errors import WbcError
from controller.scenarios.locations import config_dir

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"


class ZenohConfigError(WbcError):
    """A Zenoh settings file or endpoint override is unusable."""


def free_port() -> int:
    """A TCP port nobody listens on at 127.0.0.1 (for test and tool controllers beside one on 7447)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_endpoint() -> str:
    """A loopback Zenoh endpoint nobody listens on, ``tcp/127.0.0.1:PORT``."""
    return f"tcp/127.0.0.1:{free_port()}"


def zenoh_file(role: str) -> Path:
    """``config/zenoh/<role>.json5`` (role: controller or client)."""
    return config_dir() / "zenoh" / f"{role}.json5"


def _load(path: Path | None, role: str) -> zenoh.Config:
    path = path or zenoh_file(role)
    if not path.is_file():
        raise ZenohConfigError(f"no Zenoh settings file {path}; give --zenoh FILE (JSON5)")
    try:
        return zenoh.Config.from_file(str(path))
    except Exception as exc:  # zenoh raises its own ZError with the parser's message
        raise ZenohConfigError(f"{path}: not a valid Zenoh configuration: {exc}") from None


def check_scouting(config: zenoh.Config, source: str) -> None:
    """Raise if multicast or gossip scouting is enabled (forbidden on this machine, design.md §7)."""
    for key in ("scouting/multicast/enabled", "scouting/gossip/enabled"):
        if json.loads(config.get_json(key)) is not False:
            raise ZenohConfigError(
                f"{source}: {key} must be false (scouting is off: loopback endpoints only)"
            )


def controller_config(path: Path | None = None, listen: str | None = None) -> zenoh.Config:
    """The controller's peer settings, optionally listening on ``listen`` (e.g. ``tcp/127.0.0.1:7500``)."""
    config = _load(path, "controller")
    if listen is not None:
        config.insert_json5("listen/endpoints", json.dumps([listen]))
    check_scouting(config, str(path or zenoh_file("controller")))
    return config


def client_config(
    path: Path | None = None, connect: str | None = None, timeout_s: float | None = None
) -> zenoh.Config:
    """Client settings connecting to ``connect``; ``timeout_s`` bounds ``zenoh.open`` (None: forever)."""
    config = _load(path, "client")
    if connect is not None:
        config.insert_json5("connect/endpoints", json.dumps([connect]))
    config.insert_json5("connect/timeout_ms", str(-1 if timeout_s is None else round(timeout_s * 1e3)))
    check_scouting(config, str(path or zenoh_file("client")))
    return config


def listen_endpoints(config: zenoh.Config) -> list[str]:
    """The endpoints a peer configuration listens on."""
    return list(json.loads(config.get_json("listen/endpoints")))


def open_client(
    connect: str | None = None, timeout_s: float | None = 5.0, path: Path | None = None
) -> zenoh.Session:
    """Open a client session to the controller.

    Raises:
        ZenohConfigError: If no controller answers at the endpoint within ``timeout_s`` [s].
    """
    config = client_config(path, connect, timeout_s)
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        where = connect or json.loads(config.get_json("connect/endpoints"))
        raise ZenohConfigError(
            f"no controller reachable at {where} within {timeout_s} s ({exc}); start `wbc-studio controller` "
            "or pass --connect ENDPOINT"
        ) from None
