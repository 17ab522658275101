"""Rendering the cameras in a child process, pipelined: a camera's reading is taken at its tick but
its image is needed only when a receptor reads it, one camera period later, so the child renders
while the simulation goes on (on a second core) and the parent only collects the finished image.

The child gets the parent's compiled model once (pickled) and, per frame, the state the picture
depends on (joint positions, mocap poses, and the geoms' colour, position and size, which fault
injection changes); it recomputes the kinematics as the parent would (``mj_kinematics``,
``mj_comPos``, ``mj_camlight``) and renders with the same settings (:func:`make_renderer`), so the
images are bit-identical to rendering in the parent (tests/test_world.py checks this).

Protocol, on two pipes (not stdin/stdout, which libraries may write to): parent -> child
length-prefixed messages (first the pickled setup, then one per frame: camera index + state);
child -> parent one byte when ready, then each image's raw bytes, in request order.
"""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import atexit
import collections
import fcntl
import pickle
import select
import signal
import struct
import subprocess
import sys
import time
from typing import Any

import mujoco
import numpy as np

_LEN = struct.Struct("<I")
_CAMERA = struct.Struct("<Q")  # 8 bytes: the state after it stays aligned
#: frames submitted but not collected before the oldest is collected anyway (bounds what the
#: child may have to hold; a consumer that never reads a frame cannot stall it)
_MAX_OUTSTANDING = 4


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """The offscreen renderer of a camera: shadows, reflections and the skybox multiply the cost
    of a frame; the scenes need none of them."""
    r = mujoco.Renderer(model, height=height, width=width)
    r.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
    r.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
    r.scene.flags[mujoco.mjtRndFlag.mjRND_SKYBOX] = 0
    return r


def render_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """What a picture depends on, as one float64 vector (float32 colours convert exactly)."""
    return np.concatenate((data.qpos, data.mocap_pos.ravel(), data.mocap_quat.ravel(),
                           model.geom_rgba.ravel(), model.geom_pos.ravel(), model.geom_size.ravel()))


def apply_state(model: mujoco.MjModel, data: mujoco.MjData, state: np.ndarray) -> None:
    """The inverse of :func:`render_state`, then the kinematics the renderer reads."""
    k = 0
    for dst in (data.qpos, data.mocap_pos, data.mocap_quat, model.geom_rgba, model.geom_pos, model.geom_size):
        n = dst.size
        dst.reshape(-1)[:] = state[k:k + n]
        k += n
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_camlight(model, data)


def _read_exact(fd: int, view: memoryview) -> bool:
    """Fill ``view`` from ``fd``; False at end of file."""
    got = 0
    while got < len(view):
        n = os.readv(fd, [view[got:]])
        if n == 0:
            return False
        got += n
    return True


def _write_all(fd: int, data: bytes | memoryview) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _send(fd: int, payload: bytes) -> None:
    _write_all(fd, _LEN.pack(len(payload)) + payload)


def _receive(fd: int) -> bytes | None:
    head = bytearray(_LEN.size)
    if not _read_exact(fd, memoryview(head)):
        return None
    body = bytearray(_LEN.unpack(head)[0])
    if not _read_exact(fd, memoryview(body)):
        return None
    return bytes(body)


def _widen(fd: int, size: int) -> None:
    """Let the pipe ``fd`` hold ``size`` bytes (as far as the system allows, Linux's
    ``/proc/sys/fs/pipe-max-size``): with the default 64 KiB the child blocks in the middle of an
    image until the parent collects it, and the parent then waits for the rest, chunk by chunk."""
    setsize = getattr(fcntl, "F_SETPIPE_SZ", None)
    if setsize is None or size <= 0:
        return
    try:
        with open("/proc/sys/fs/pipe-max-size") as f:
            size = min(size, int(f.read()))
    except (OSError, ValueError):
        size = min(size, 1 << 20)
    try:
        fcntl.fcntl(fd, setsize, size)
    except OSError:  # (not allowed: the default size works, more slowly)
        pass


def _child_environment() -> dict[str, str]:
    """The child's environment: the parent's, with Mesa's software rasteriser (llvmpipe) drawing in
    the child's own thread unless the user chose otherwise (``LP_NUM_THREADS``). Its worker threads
    would draw a 320x240 frame in about the same wall time but ~1.6x the CPU time, taken from the core
    the simulation runs on; the pixels are the same."""
    return {"LP_NUM_THREADS": "0", **os.environ}


class _Child:
    """A child process started, importing MuJoCo (most of its start-up), before its setup is sent."""

    def __init__(self) -> None:
        req_r, self.request_fd = os.pipe()
        self.result_fd, res_w = os.pipe()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", __name__, str(req_r), str(res_w)], pass_fds=(req_r, res_w),
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, close_fds=True, env=_child_environment())
        os.close(req_r)
        os.close(res_w)

    def close(self) -> None:
        """Close both pipes; the child sees their end and exits (killed after 2 s if it does not)."""
        for fd in (self.request_fd, self.result_fd):
            try:
                os.close(fd)
            except OSError:
                pass
        try:
            self.proc.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


_spare: _Child | None = None


def start_ahead() -> None:
    """Start the next render process's child now, so that it has imported MuJoCo by the time a
    world asks for one (a fraction of a second a run need not wait for): what a caller does first,
    before compiling a spec, when its run will render in a render process. Unused, it ends at exit."""
    global _spare
    if _spare is None:
        _spare = _Child()
        atexit.register(_close_spare)


def _take_spare() -> _Child | None:
    global _spare
    child, _spare = _spare, None
    if child is not None and child.proc.poll() is not None:  # (it ended: start another)
        child.close()
        return None
    return child


def _close_spare() -> None:
    child = _take_spare()
    if child is not None:
        child.close()


class RenderProcess:
    """The child process rendering the cameras ``cameras`` (camera id, width, height) of ``model``.
    :meth:`submit` a frame, :meth:`collect` it later. Until the child has started (it imports
    MuJoCo and creates its GL context, a fraction of a second), :attr:`ready` is false and the
    caller renders itself."""

    def __init__(self, model: mujoco.MjModel, cameras: list[tuple[int, int, int]]) -> None:
        self._sizes = [(h, w) for _, w, h in cameras]
        self._child: _Child | None = _take_spare() or _Child()
        self._req, self._res = self._child.request_fd, self._child.result_fd
        _widen(self._res, _MAX_OUTSTANDING * max((w * h * 3 for _, w, h in cameras), default=0))
        _send(self._req, pickle.dumps({"model": model, "cameras": cameras}, protocol=pickle.HIGHEST_PROTOCOL))
        self._ready = False
        self._next = 0
        self._pending: collections.deque[tuple[int, int]] = collections.deque()  # (job, camera) in order
        self._done: dict[int, np.ndarray] = {}
        #: seconds the caller spent waiting for frames it collected (the rendering it could not overlap)
        self.waited_s = 0.0

    def wait_ready(self, timeout_s: float) -> bool:
        """Wait up to ``timeout_s`` for the child to be ready (set-up work: a run's loop then
        renders nothing itself); whether it is. RuntimeError if it ended instead."""
        if not self._ready and self._proc is not None:
            select.select([self._res], [], [], timeout_s)
        return self.ready

    @property
    def ready(self) -> bool:
        if not self._ready and self._proc is not None:
            if select.select([self._res], [], [], 0.0)[0]:
                if os.read(self._res, 1) != b"R":
                    self._fail()
                self._ready = True
        return self._ready

    def cpu_s(self) -> float | None:
        """The CPU time (user + system, seconds) the child has used so far, from Linux's
        ``/proc/PID/stat``; None where that cannot be read (another system, the child gone)."""
        proc = self._proc
        if proc is None:
            return None
        try:
            with open(f"/proc/{proc.pid}/stat", "rb") as f:
                fields = f.read().rsplit(b")", 1)[1].split()
            return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, ValueError, IndexError):
            return None

    def submit(self, camera: int, state: np.ndarray) -> int:
        """Ask for a frame of camera ``camera`` (index into ``cameras``) in ``state``; a job number."""
        if len(self._pending) >= _MAX_OUTSTANDING:
            self._take()
        job = self._next
        self._next += 1
        _send(self._req, _CAMERA.pack(camera) + state.tobytes())
        self._pending.append((job, camera))
        return job

    def collect(self, job: int) -> np.ndarray:
        """The image (h, w, 3) uint8 of ``job``, read-only; waits for the child if it is not done.
        RuntimeError once the process has ended (closed, or interrupted while an image arrived)."""
        if job not in self._done:
            t0 = time.perf_counter()
            try:
                while job not in self._done:
                    if self._proc is None:
                        raise RuntimeError("the render process has ended; this frame was not collected before")
                    self._take()
            finally:
                self.waited_s += time.perf_counter() - t0
        return self._done.pop(job)

    def _take(self) -> None:
        if not self._pending:
            raise RuntimeError("render process: no frame is pending")
        job, camera = self._pending.popleft()
        h, w = self._sizes[camera]
        image = np.empty((h, w, 3), dtype=np.uint8)
        try:
            complete = _read_exact(self._res, image.data.cast("B"))
        except BaseException:  # interrupted mid-image (Ctrl-C): the stream is out of step, end it
            self.close()
            raise
        if not complete:
            self._fail()
        image.setflags(write=False)
        self._done[job] = image

    def _fail(self) -> None:
        code = None if self._proc is None else self._proc.poll()
        self.close()
        raise RuntimeError(f"the render process ended unexpectedly (exit status {code}); see its messages above")

    @property
    def _proc(self) -> subprocess.Popen | None:
        """The child process, None once closed."""
        return None if self._child is None else self._child.proc

    def close(self) -> None:
        child, self._child = self._child, None
        if child is not None:
            child.close()


def _child(req_fd: int, res_fd: int) -> int:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle; it closes the pipes
    setup = _receive(req_fd)
    if setup is None:
        return 0
    init: dict[str, Any] = pickle.loads(setup)
    model: mujoco.MjModel = init["model"]
    data = mujoco.MjData(model)
    cameras = init["cameras"]
    renderers = [make_renderer(model, w, h) for _, w, h in cameras]
    _write_all(res_fd, b"R")
    while True:
        msg = _receive(req_fd)
        if msg is None:
            return 0
        (camera,) = _CAMERA.unpack_from(msg)
        apply_state(model, data, np.frombuffer(msg, dtype=np.float64, offset=_CAMERA.size))
        r = renderers[camera]
        r.update_scene(data, camera=cameras[camera][0])
        try:
            _write_all(res_fd, r.render().data)
        except BrokenPipeError:
            return 0


if __name__ == "__main__":
    raise SystemExit(_child(int(sys.argv[1]), int(sys.argv[2])))
