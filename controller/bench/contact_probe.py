"""``wbc-studio contact-probe``: what each contact does in MuJoCo beside what the QP predicted, tick by tick.

The probe is a lock-step run of a scenario with a snapshot every tick. Over a window of simulated time it
records, for every ``every``-th tick and every contact:
- the measured and the predicted CoP [m] and f_z [N] (eq. 13's F_c against MuJoCo's wrench on the site);
- the contact site's drift from its pose at t = 0, as a translation [m] and a rotation [rad] (the rigid
  contact J_c q̈ = −J̇_c q̇ keeps no memory of it);
- how many MuJoCo contacts the contact's body has (a flat plate has 4 corners);
- the joints whose MuJoCo limit constraint is active (the controller does not model joint limits).

docs/contacts.md's hypotheses 1, 3 and 6 read these. The output is ``DIR/contact_probe.json``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from controller.errors import WbcError
from controller.robot.sim import Sim
from controller.scenarios.assembly import assemble, load_spec
from controller.wbc.contacts import cop


def _rotation_angle(r: np.ndarray) -> float:
    """The angle [rad] of a rotation matrix."""
    return float(np.arccos(np.clip((np.trace(r) - 1.0) / 2.0, -1.0, 1.0)))


def probe(scenario: str, t_from: float, t_to: float, every: int = 1) -> dict[str, Any]:
    """Run ``scenario`` lock-step to ``t_to`` [s] and record the samples of ``t_from`` … ``t_to``.

    Raises:
        WbcError: For a window that is empty or negative, or ``every`` < 1.
    """
    if not (0.0 <= t_from < t_to) or every < 1:
        raise WbcError(
            f"contact-probe: need 0 ≤ --from < --to and --every ≥ 1; got {t_from}, {t_to}, {every}"
        )
    spec, robot = load_spec(scenario)
    asm = assemble(spec, robot)
    ctl = asm.controller
    sim = Sim(robot, joint_damping=spec.sim.joint_damping)
    sim.reset()
    state = sim.state()
    asm.targets.hold(ctl.hold_targets(state.q, state.v))
    model, data = sim.model, sim.data
    frames = [c.frame for c in asm.contacts]
    sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f) for f in frames]
    bodies = [int(model.site_bodyid[s]) for s in sites]
    origin = [(data.site_xpos[s].copy(), data.site_xmat[s].reshape(3, 3).copy()) for s in sites]
    samples: list[dict[str, Any]] = []
    for tick in range(round(t_to / sim.model.opt.timestep)):
        state = sim.state()
        out = ctl.step(state.q, state.v, asm.targets.at(state.t), ctl.snapshot(state.q, tick))
        sim.apply(out.torque)
        sim.step()
        if state.t < t_from or tick % every:
            continue
        measured = sim.stacked_wrenches(frames)
        touching = [int(model.geom_bodyid[data.contact[i].geom1]) for i in range(data.ncon)]
        touching += [int(model.geom_bodyid[data.contact[i].geom2]) for i in range(data.ncon)]
        contacts = {}
        names = [c.name for c in asm.contacts]
        for j, (name, site, body) in enumerate(zip(names, sites, bodies, strict=True)):
            m, p = measured[6 * j : 6 * j + 6], out.contact_wrench[6 * j : 6 * j + 6]
            (mx, my), (px, py) = cop(m[None]), cop(p[None])
            position, rotation = origin[j]
            contacts[name] = {
                "cop_measured_m": [float(mx[0]), float(my[0])],
                "cop_predicted_m": [float(px[0]), float(py[0])],
                "fz_measured_N": float(m[2]),
                "fz_predicted_N": float(p[2]),
                "drift_m": float(np.linalg.norm(data.site_xpos[site] - position)),
                "drift_rad": _rotation_angle(rotation.T @ data.site_xmat[site].reshape(3, 3)),
                "mujoco_contacts": touching.count(body),
            }
        limits = sim.active_joint_limits()
        samples.append(
            {"t": round(state.t, 6), "qp_ok": out.qp_ok, "joint_limits": limits, "contacts": contacts}
        )
    return {"scenario": spec.name, "from_s": t_from, "to_s": t_to, "every_ticks": every, "samples": samples}


def write_probe(out: Path, result: dict[str, Any]) -> Path:
    """``out/contact_probe.json``."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "contact_probe.json"
    path.write_text(json.dumps(result, indent=1) + "\n")
    return path
