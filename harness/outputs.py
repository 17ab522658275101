"""Run outputs, written atomically: a reader sees the previous file or the complete new one."""
from __future__ import annotations

import io
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np


def _default_mode() -> int:
    """The mode a plain open() would give a new file (0o666 less the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write to a temporary file in the same folder, flush it to disk, then rename it over
    ``path``: a reader (or a run killed at any moment) sees the previous file or the new one."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fchmod(f.fileno(), _default_mode())  # mkstemp makes 0600: keep the outputs readable
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def write_metrics(path: Path, metrics: dict) -> list[str]:
    """metrics.json as strict JSON (RFC 8259 has no NaN or infinity): a figure that is not finite
    is written as null and its place listed in ``non_finite_figures``; returns those places."""
    found: list[str] = []
    data = json_ready(metrics, "", found)
    if found:
        data["non_finite_figures"] = found
    atomic_write_bytes(path, (json.dumps(data, indent=2, sort_keys=False, allow_nan=False) + "\n").encode())
    return found


def json_ready(value: Any, where: str, found: list[str]) -> Any:
    """``value`` with every float that is not finite as None (its place, a dotted path, added to
    ``found``), NumPy scalars and arrays as Python numbers and lists."""
    if isinstance(value, dict):
        return {k: json_ready(v, f"{where}.{k}" if where else str(k), found) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v, f"{where}[{i}]", found) for i, v in enumerate(value)]
    if isinstance(value, np.ndarray):
        return json_ready(value.tolist(), where, found)
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        found.append(where)
        return None
    return value


def write_trace(path: Path, trace: dict[str, np.ndarray]) -> None:
    buf = io.BytesIO()
    columns: dict[str, Any] = {k.replace("/", "__"): v for k, v in trace.items()}
    np.savez_compressed(buf, **columns)
    atomic_write_bytes(path, buf.getvalue())


def read_trace(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        return {k.replace("__", "/"): data[k] for k in data.files}
