"""tracking.png, drawn like the paper's Figs. 13/14: (a) object (solid) and end-effector (dashed)
position along the conveyor's track over time, (b) the measured error over time."""
from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .outputs import atomic_write_bytes  # noqa: E402

TITLES = {"pb_eol_sac": "PB-EOL-SAC (stand-alone camera)", "pb_eol_eih": "PB-EOL-EIH (eye-in-hand camera)",
          "position": "position motion"}


def plot_tracking(path: Path, trace: dict, metrics: dict) -> None:
    t = trace["time"]
    ball, grip, desired = trace["ball"], trace["gripper"], trace["desired"]
    fig, (ax_a, ax_b) = plt.subplots(2, 1, figsize=(8, 6.2), sharex=True)
    servo = metrics["behaviour"] in ("pb_eol_sac", "pb_eol_eih")
    axis = 1  # the conveyor's track runs along the base frame's y axis
    if servo:
        ax_a.plot(t, ball[:, axis] * 1000, "-", color="tab:blue", label="object (ball)")
        ax_a.plot(t, grip[:, axis] * 1000, "--", color="tab:red", label="end-effector")
        ax_a.set_ylabel("position along track y [mm]")
    else:
        for i, name in enumerate("xyz"):
            ax_a.plot(t, desired[:, i] * 1000, "-", label=f"desired {name}")
            ax_a.plot(t, grip[:, i] * 1000, "--", label=f"end-effector {name}")
        ax_a.set_ylabel("position [mm]")
    ax_a.legend(loc="upper right", fontsize=8)
    ax_a.grid(True, alpha=0.3)
    ax_a.set_title(f"(a) {TITLES.get(metrics['behaviour'], metrics['behaviour'])}", loc="left", fontsize=10)
    err = grip - desired
    ax_b.plot(t, np.linalg.norm(err, axis=1) * 1000, "-", color="black", label="|error|")
    ax_b.plot(t, err[:, axis] * 1000, ":", color="tab:red", label="error along track")
    ax_b.axvline(metrics["settle_s"], color="grey", lw=0.8, ls="--")
    rms = metrics.get("rms_error_m")
    label = f"(b) measured error; after {metrics['settle_s']:g} s: RMS {rms * 1000:.1f} mm, max " \
            f"{metrics['max_error_m'] * 1000:.1f} mm" if rms is not None else "(b) measured error"
    ax_b.set_title(label, loc="left", fontsize=10)
    ax_b.set_xlabel("time [s]")
    ax_b.set_ylabel("error [mm]")
    ax_b.legend(loc="upper right", fontsize=8)
    ax_b.grid(True, alpha=0.3)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def plot_cameras(path: Path, frames: dict, trace: dict) -> None:
    """cameras.png: the last image of each camera, as the receptors saw it (cf. the paper's Fig. 12)."""
    if not frames:
        return
    fig, axes = plt.subplots(1, len(frames), figsize=(4.2 * len(frames), 3.4))
    axes = np.atleast_1d(axes)
    names = {"R_{1,1}": "R_{1,1}: stand-alone camera (SAC)", "R_{1,2}": "R_{1,2}: eye-in-hand camera (EIH)"}
    for ax, (name, image) in zip(axes, sorted(frames.items())):
        ax.imshow(image)
        ax.set_title(names.get(name, name), fontsize=9)
        ax.axis("off")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())
