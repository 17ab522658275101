"""--video: what the behaviour's camera saw, written with imageio (optional: the `video` extra)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .extras import MissingExtra, install_hint


class VideoError(ValueError):
    pass


class VideoUnavailable(MissingExtra):
    """imageio (or, for .mp4, imageio-ffmpeg) is not installed."""


def _install() -> str:
    return f"{install_hint('video')} (imageio and imageio-ffmpeg)"


def check_video(path: Path) -> None:
    """Before the run: the format is one we write and its writer is installed."""
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise VideoError(f"--video {path}: write .mp4 or .gif")
    try:
        import imageio.v3  # noqa: F401
    except ImportError:
        raise VideoUnavailable(f"--video needs imageio: {_install()}") from None
    if suffix == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            raise VideoUnavailable(f"--video {path}: .mp4 needs imageio-ffmpeg: {_install()}; or write a .gif") from None


def write_video(path: Path, frames: list[np.ndarray], fps: int = 25) -> None:
    import imageio.v3 as iio

    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix.lower() == ".gif":
        iio.imwrite(path, np.stack(frames), duration=1000 / fps, loop=0)
    else:  # imageio-ffmpeg's writer (the ffmpeg binary ships in its wheel)
        iio.imwrite(path, np.stack(frames), fps=fps, plugin="FFMPEG", macro_block_size=1)
