"""The commanded motion of the end-effector, from ground truth: every motor command the arm
received (harness.faults.CommandLog, E_1's input) through the world's transmissions
(q = (m - offset) / gear) and MuJoCo's forward kinematics of the world's end-effector site — never
from the controller's own values. Velocities between consecutive commands, accelerations between
consecutive velocities, all in frame 0 (angular: the rotation vector of R_k R_{k-1}^T)."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from easpec.runtime.world.description import load_world

#: the paper's world, beside its spec
PAPER_WORLD_FILE = Path(__file__).resolve().parent.parent / "spec" / "world.toml"


@dataclass(frozen=True)
class CommandedMotion:
    t: np.ndarray  # time of each command, s
    position: np.ndarray  # (n, 3) commanded end-effector position in frame 0
    v: np.ndarray  # (n-1,) |linear velocity|, at the commands' midpoints
    w: np.ndarray  # (n-1,) |angular velocity|
    a: np.ndarray  # (n-2,) |linear acceleration|, at the inner commands
    eps: np.ndarray  # (n-2,) |angular acceleration|

    def window(self, keep) -> dict:
        """Max of each quantity over the commands whose times satisfy ``keep(t)`` (a vectorised
        predicate on the time of the later command of each difference)."""
        kv, ka = keep(self.t[1:]), keep(self.t[2:]) & keep(self.t[1:-1]) & keep(self.t[:-2])
        return {"v": float(self.v[kv].max(initial=0.0)), "w": float(self.w[kv].max(initial=0.0)),
                "a": float(self.a[ka].max(initial=0.0)), "eps": float(self.eps[ka].max(initial=0.0))}


def commanded_motion(log, drive: str = "irp6", site: str = "E", world=None) -> CommandedMotion:
    description = world if world is not None else load_world(PAPER_WORLD_FILE)
    spec = description.drives[drive]
    model = mujoco.MjModel.from_xml_path(str(description.mjcf))
    data = mujoco.MjData(model)
    qadr = [int(model.jnt_qposadr[model.joint(j).id]) for j in spec.joints]
    gear = np.array([model.actuator_gear[model.actuator(a).id, 0] for a in spec.actuators])
    offset = np.asarray(spec.offset, dtype=np.float64)
    sid = model.site(site).id
    m = log.array()
    t = np.asarray(log.times, dtype=np.float64)
    pos, rot = np.zeros((len(m), 3)), np.zeros((len(m), 3, 3))
    for k, mk in enumerate(m):
        data.qpos[qadr] = (mk - offset) / gear
        mujoco.mj_kinematics(model, data)
        pos[k] = data.site_xpos[sid]
        rot[k] = data.site_xmat[sid].reshape(3, 3)
    dt = np.diff(t)
    v = np.diff(pos, axis=0) / dt[:, None]
    w = np.array([pin.log3(rot[k + 1] @ rot[k].T) for k in range(len(m) - 1)]).reshape(-1, 3) / dt[:, None]
    dtm = (dt[1:] + dt[:-1]) / 2
    a = np.diff(v, axis=0) / dtm[:, None]
    eps = np.diff(w, axis=0) / dtm[:, None]
    n = np.linalg.norm
    return CommandedMotion(t, pos, n(v, axis=1), n(w, axis=1), n(a, axis=1), n(eps, axis=1))
