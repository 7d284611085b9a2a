"""A scenario in which a command can make the robot fall on purpose (the fall tests' own file)."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Where the fall tests send the CoM [m, world, relative to where it stands]: 0.12 m forward, past the toes
#: (the soles reach 0.075 m). A configuration holds it — the controller's reach check accepts it, as it
#: refuses 0.3 m sideways, which the arm on the wall cannot reach — but no CoP inside the soles does: the
#: robot is down ~2 s of simulated time after the command (measured lock-step).
FAR_FORWARD = (0.12, 0.0, 0.0)


def wide_com_workspace(tmp_path: Path) -> Path:
    """Scenario #1 without its scripted motions, whose CoM task accepts targets anywhere within ±1 m (the
    shipped scenario's box keeps a CoM target over the feet; paper-1 has no capture-point limits)."""
    text = (ROOT / "config/scenarios/paper-1.toml").read_text()
    text = text[: text.index("# ---- motions")]
    com = '[[tasks]]\nname = "com"\n'
    assert com in text
    box = "workspace = { min = [-1.0, -1.0, 0.0], max = [1.0, 1.0, 1.5] }  # [m] anywhere: it may fall\n"
    text = text.replace(com, com + box, 1)
    text = text.replace("duration = 20.0 ", "duration = 60.0 ")
    text = text.replace("window = [9.0, 19.0]", "window = [0.0, 60.0]")
    path = tmp_path / "wide-com.toml"
    path.write_text(text)
    return path
