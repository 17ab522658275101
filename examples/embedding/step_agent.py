"""Step the generated agent a_1 (spec/a1.spec, compiled by spec-compile into generated/a_1.py)
against devices of your own: no simulator, no spec-run. A real robot's drivers would sit where
the two device classes are; here the arm is ideal (its encoders read what was commanded) and the
cameras deliver no frame, which the position behaviour does not need (its receptors stay idle).

It needs the installed package (pip install easpec) and the arm's MJCF, which lives beside the
paper's spec (spec/irp6.xml; no robot is built into the package): run it from a folder holding
spec/, python examples/embedding/step_agent.py in a checkout or python step_agent.py beside a
copy of spec/, or give the MJCF: python step_agent.py path/to/irp6.xml.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from easpec.generated import a_1
from easpec.runtime.ops import kinematics
from easpec.runtime.scheduler import Scheduler

#: the arm's MJCF, beside the paper's spec and its world file (spec/world.toml)
IRP6_MJCF = Path("spec") / "irp6.xml"


class IdealArm:
    """A real effector's device: read() gives the encoders (motor shaft positions), write()
    takes the motor positions commanded. This one reaches every command at once."""

    def __init__(self, m0: np.ndarray) -> None:
        self.m = np.array(m0, dtype=np.float64)
        self.commands = 0

    def read(self) -> np.ndarray:
        return self.m.copy()

    def write(self, m_desired) -> None:
        self.m = np.array(m_desired, dtype=np.float64)
        self.commands += 1


class NoCamera:
    """A real receptor's device that never has a frame (a reading of none)."""

    def read(self):
        return None


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    mjcf = Path(args[0]) if args else IRP6_MJCF
    if not mjcf.is_file():
        print(f"step_agent.py: no {mjcf}: run it where spec/ is, or give the arm's MJCF", file=sys.stderr)
        return 2
    # the kinematic model the spec's load_kinematic_model("irp6") loads: the robot's own MJCF
    # (MuJoCo is used here only to read that file; nothing is simulated)
    kinematics.register_kinematic_model("irp6", mjcf, "pedestal",
                                        ["j1", "j2", "j3", "j4", "j5", "j6"], "E")
    e = a_1.AGENT.initial_memory()["e_1_1"]
    arm = IdealArm(e["gear"] * e["Theta_p"] + e["offset"])  # the arm starts where e_{1,1} thinks it is
    scheduler = Scheduler(a_1.AGENT, "position", {"irp6": arm, "R_1_1": NoCamera(), "R_1_2": NoCamera()})
    while scheduler.time_us < 6_000_000:  # 6 s of controller time, as fast as the machine runs
        scheduler.tick()

    c = scheduler.element("c_1")
    goal = np.asarray(c.memory["trajectory"][-1])
    theta = (arm.read() - e["offset"]) / e["gear"]
    reached = kinematics.forward_kinematics(kinematics.load_kinematic_model("irp6"), theta)
    error = float(np.linalg.norm(reached[:3, 3] - goal[:3, 3]))
    print(f"{arm.commands} motor commands, waypoint {c.memory['k']}, "
          f"final distance to the last waypoint {error * 1000:.3f} mm")
    return 0 if error < 1e-3 else 1


if __name__ == "__main__":
    sys.exit(main())
