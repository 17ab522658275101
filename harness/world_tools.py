"""``spec-world``: what a newcomer to a world needs and would otherwise work out by hand
(docs/worlds.md): the joint angles of a ready pose given as a Cartesian pose of the gripper, and
the pose of a camera aimed from one point at another, as the spec writes it (``pose(...)``, OpenCV
axes) and as the MJCF writes it (``xyaxes``)."""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np

from easpec.compiler import __version__

os.environ.setdefault("MUJOCO_GL", "egl")

DESCRIPTION = __doc__

EPILOG = """\
examples:
  spec-world ready-pose spec/world.toml --pose 0.8,-0.1,0.6,3.14159265,0,0
  spec-world ready-pose examples/ur5e/world.toml --pose 0.5,0,0.4,3.14159265,0,0 --seed 3,-1.5,1.5,-1.5,-1.5,-2
  spec-world look-at --eye 1.25,0,1.6 --target 0.8,0,0.35

Angles are radians; a pose is x,y,z,a,b,c with R = Rz(c) Ry(b) Rx(a), as the spec's pose().
A list whose first number is negative is written with '=': --pose=-0.2,0.1,0.6,3.14159265,0,0.
exit status: 0 done, 1 no solution (or a world that cannot be read), 2 usage error.
"""


def _numbers(text: str, n: int | None, what: str) -> np.ndarray:
    try:
        values = np.array([float(v) for v in text.split(",")])
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what}: numbers separated by commas, got {text!r}") from None
    if (n is not None and len(values) != n) or not np.all(np.isfinite(values)):
        raise argparse.ArgumentTypeError(f"{what}: {n} finite numbers, got {text!r}")
    return values


def _point(option: str):
    """The argparse type of a point given as X,Y,Z to ``option``."""
    def parse(text: str) -> np.ndarray:
        return _numbers(text, 3, option)
    return parse


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """T[0 <- C] of a camera at ``eye`` looking at ``target``, in OpenCV's axes (z forward along the
    line of sight, x right, y down), ``up`` towards the top of the image. ValueError when the line
    of sight is parallel to ``up``."""
    z = target - eye
    if np.linalg.norm(z) < 1e-12:
        raise ValueError("the eye and the target are the same point")
    z = z / np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("the line of sight is parallel to --up: give another --up")
    x = x / np.linalg.norm(x)
    t = np.eye(4)
    t[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    t[:3, 3] = eye
    return t


def spec_pose(t: np.ndarray) -> str:
    """``pose(x, y, z, a, b, c)`` as the spec writes a transform (R = Rz(c) Ry(b) Rx(a))."""
    import pinocchio as pin

    a, b, c = (float(v) + 0.0 for v in pin.rpy.matrixToRpy(t[:3, :3]))
    x, y, z = (float(v) + 0.0 for v in t[:3, 3])
    return f"pose({x:.9g}, {y:.9g}, {z:.9g}, {a:.9g}, {b:.9g}, {c:.9g})"


def mjcf_xyaxes(t: np.ndarray) -> str:
    """The MJCF ``xyaxes`` of the same camera: MuJoCo's camera x is OpenCV's x, its y is OpenCV's -y."""
    return " ".join(f"{float(v) + 0.0:.12g}" for v in np.r_[t[:3, 0], -t[:3, 1]])


def _ready_pose(args) -> int:
    from easpec.runtime.ops import geometry, kinematics
    from easpec.runtime.world.description import WorldError, load_world
    from easpec.runtime.world.scene import SceneOptions, World

    try:
        description = load_world(Path(args.world))
    except WorldError as exc:
        print(f"spec-world: error: {exc}", file=sys.stderr)
        return 1
    names = sorted(description.kinematics)
    name: str = args.model or (names[0] if len(names) == 1 else "")
    if name not in description.kinematics:
        print(f"spec-world: error: {args.world}: --model one of {', '.join(names) or 'none'}", file=sys.stderr)
        return 1 if not names else 2
    World(SceneOptions(), description).close()  # registers the world's [kinematics] models
    model = kinematics.load_kinematic_model(name)
    seed = args.seed if args.seed is not None else np.clip(np.zeros(model.nq), model.lower, model.upper)
    if len(seed) != model.nq:
        print(f"spec-world: error: --seed: {model.nq} joint angles for {name}, got {len(seed)}", file=sys.stderr)
        return 2
    target = geometry.pose(*args.pose)
    q = kinematics.inverse_kinematics(model, target, seed)
    if q is None:
        print(f"spec-world: no joint angles of {name} within its limits reach that pose from this seed "
              f"(try another --seed: the solution is the seed's branch)", file=sys.stderr)
        return 1
    error = float(np.abs(kinematics.forward_kinematics(model, q) - target).max())
    print(f"joints ({', '.join(model.joint_names)}): [{', '.join(f'{float(v) + 0.0:.9g}' for v in q)}]")
    print(f"forward kinematics of them differs from the pose by {error:.1e}")
    return 0


def _look_at(args) -> int:
    try:
        t = look_at(args.eye, args.target, args.up)
    except ValueError as exc:
        print(f"spec-world: error: {exc}", file=sys.stderr)
        return 2
    print(f"spec (T[0 <- C], OpenCV axes): {spec_pose(t)}")
    print(f'MJCF camera: pos="{" ".join(f"{float(v) + 0.0:.12g}" for v in args.eye)}" xyaxes="{mjcf_xyaxes(t)}"')
    return 0


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="spec-world", description=DESCRIPTION, epilog=EPILOG,
                                formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    p.add_argument("--version", action="version", version=f"spec-world {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    r = sub.add_parser("ready-pose", allow_abbrev=False,
                       help="the joint angles that put the gripper at a pose (inverse kinematics from a seed)")
    r.add_argument("world", metavar="WORLD.toml", help="a world file; its [kinematics] model solves it")
    r.add_argument("--pose", required=True, type=lambda v: _numbers(v, 6, "--pose"), metavar="X,Y,Z,A,B,C",
                   help="T[0 <- E] of the gripper, as the spec's pose()")
    r.add_argument("--model", help="the [kinematics] model (default: the world's only one)")
    r.add_argument("--seed", type=lambda v: _numbers(v, None, "--seed"), metavar="Q1,...",
                   help="joint angles to start from: the solution is on their branch (default: zeros, within limits)")
    a = sub.add_parser("look-at", allow_abbrev=False, help="the pose of a camera aimed from one point at another")
    a.add_argument("--eye", required=True, type=_point("--eye"), metavar="X,Y,Z", help="where the camera is (frame 0)")
    a.add_argument("--target", required=True, type=_point("--target"), metavar="X,Y,Z",
                   help="the point it looks at (frame 0)")
    a.add_argument("--up", type=lambda v: _numbers(v, 3, "--up"), default=np.array([0.0, 0.0, 1.0]),
                   metavar="X,Y,Z", help="towards the top of the image (default 0,0,1)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    return _ready_pose(args) if args.command == "ready-pose" else _look_at(args)


if __name__ == "__main__":
    raise SystemExit(main())
