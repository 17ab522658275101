"""``spec-run``: compile a spec and run one behaviour of its agent in the simulated world."""
from __future__ import annotations

import argparse
import difflib
import hashlib
import math
import os
import signal
import sys
from pathlib import Path
from typing import Any

import numpy as np

from easpec.compiler import __version__

from .extras import MissingExtra

os.environ.setdefault("MUJOCO_GL", "egl")

DESCRIPTION = """\
Run one behaviour of an agent against a MuJoCo world in simulated time. PATH is a .spec file,
a folder of them (compiled in memory; several agents run together as one system, linked through
their transmission buffers, unless --agent picks one), or a generated module (a .py file written
by spec-compile, or a dotted name such as easpec.generated.a_1). The world is --world FILE, else
world.toml in the spec's folder (PATH's folder, or PATH when it is one; the paper's world is
spec/world.toml: IRp-6-like arm, conveyor with a blue ball, stand-alone and eye-in-hand cameras);
no world is built in: without either (or for a module given by name, without --world) spec-run
stops before the run, exit status 2. Writes to --out:
  metrics.json   RMS/max/final error after the settle window, measured from MuJoCo's ground
                 truth as the world file's [metrics.BEHAVIOUR] says, real-time factor, control
                 steps, frames, frames without target, ?? fallbacks per spec line, stale and
                 non-finite inputs per buffer, the faults injected and the check of every
                 motor command, the spec's invariants checked at every step (per invariant:
                 spec line, checks, violations, time of the first); "status": running (a
                 checkpoint), completed, task ended (a task entered a final state: the
                 run ends there; "task_ended" says which, when), interrupted or invariant
                 violated (--strict); the loop's wall time by part (time_split_s) and the
                 render process's CPU time over it (render_process_cpu_s: near wall_s, the
                 software renderer on the second core bounds the real-time factor)
  trace.npz      time, every [truth] quantity of the world, desired position, approach axis,
                 the running counts of fallbacks, stale and non-finite inputs and frames
                 without target, recorded buffers (record/NAME; images as image/NAME)
  tracking.png   like the paper's Figs. 13/14: (a) target (solid) and follower (dashed)
                 along the target's track, (b) the measured error
  cameras.png    the last image of each camera
and, with --rerun FILE.rrd, a recording for the Rerun viewer (open it with: rerun FILE.rrd):
camera images, ground truth, the controller's position and pose estimates in 3-D, desired
position, machines, recorded buffers, behaviours and faults on the simulated-time timeline
"""

EPILOG = """\
examples:
  spec-run spec/ --behaviour pb_eol_eih --duration 20 --out out/eih
  spec-run spec/a1.spec --behaviour position --duration 6 --out out/position
  spec-run spec/ --behaviour pb_eol_eih_ff --behaviour a_2=convey --out out/ff   (both agents)
  spec-run spec/ --behaviour pb_eol_sac --record "c_1.^r_x c_{1,1}" --video out/sac.mp4
  spec-run spec/ -b pb_eol_eih --set "c_1.^E_O T_d=pose(0, 0, 0.3, 0, 0, 0)" --out out/far
  spec-run generated/a_1.py -b pb_eol_eih --world spec/world.toml --out out/generated
  spec-run examples/ur5e -b pb_eol_eih --out out/ur5e
  spec-run spec/ -b pb_eol_sac --duration 12 --fault burst:5-6 --fault noise:20 --out out/faults
  spec-run spec/ -b pb_eol_eih --duration 10 --rerun out/run.rrd   (then: rerun out/run.rrd)

trace.npz and metrics.json are rewritten every 2 simulated seconds and every output is written
atomically: a killed run leaves the previous file or a complete one, never a partial file.

exit status: 0 run completed (or ended in a task's final state), 1 the spec does not compile, does not fit the world, the run
failed, or (--strict) a step broke an invariant, 2 usage error (a run without a world too),
130 interrupted by SIGINT (Ctrl-C), 143 by SIGTERM (outputs of the steps so far are still written).

"""


def _parser() -> argparse.ArgumentParser:
    from .faults import FAULT_HELP

    p = argparse.ArgumentParser(prog="spec-run", description=DESCRIPTION, epilog=EPILOG + FAULT_HELP,
                                formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    p.add_argument("path", metavar="PATH", help="a .spec file, a folder of them, or a generated module")
    p.add_argument("--behaviour", "-b", required=True, action="append", metavar="NAME",
                   help="behaviour of the control subsystem to run, or a task (its behaviours as a state machine); "
                        "with several agents, the subsystems that lack it run their first behaviour unless "
                        "AGENT=NAME (or ELEMENT=NAME, e.g. c_2=convey) chooses (repeatable)")
    p.add_argument("--agent", help="agent to run when the spec defines several (e.g. a_1)")
    p.add_argument("--duration", type=float, default=20.0, metavar="S", help="simulated seconds (default 20)")
    p.add_argument("--settle", type=float, default=2.0, metavar="S",
                   help="seconds excluded from the error statistics (default 2)")
    p.add_argument("--out", default="out", metavar="DIR", help="output folder (default out)")
    p.add_argument("--world", metavar="FILE", help="world description (TOML, docs/worlds.md); default: "
                   "world.toml in the spec's folder (needed for a module given by name)")
    p.add_argument("--set", action="append", default=[], metavar="ELEMENT.FIELD=VALUE", dest="settings",
                   help="override a memory field's initial value, written as in the spec, e.g. "
                        "'c_1.^E_O T_d=pose(0, 0, 0.3, 0, 0, 0)' (repeatable)")
    p.add_argument("--amplitude", type=float, metavar="M",
                   help="amplitude A of the world's machines, x(t) = A(1 - cos 2 pi f t) (default: the world file's)")
    p.add_argument("--frequency", type=float, metavar="HZ", help="frequency f of the world's machines (default: the world file's)")
    p.add_argument("--offset", type=float, metavar="M",
                   help="desired follower-to-target distance along the approach axis: sets the memory field "
                        "the run's metric's offset names (the paper's ^E_O T_d, 0.25 m)")
    p.add_argument("--target", choices=("python", "cpp"), default="python",
                   help="python: every step in Python (default); cpp: the steps the C++ target covers in C++ "
                        "(spec-compile --target cpp; built when the run starts, cached; the native extra and a "
                        "C++ compiler), the others in Python")
    p.add_argument("--native", action="store_const", const="cpp", dest="target",
                   help="the same as --target cpp")
    p.add_argument("--metric", metavar="TABLE",
                   help="measure the run by the world's [metrics.TABLE] (default: the behaviour's own table, "
                        "else [metrics.default]; 'none': no error figures)")
    p.add_argument("--image-size", metavar="WxH", help="resolution of every camera (default: the world file's)")
    p.add_argument("--record", action="append", default=[], metavar="ELEMENT.NAME",
                   help="also log a buffer or memory field by its spec symbol, e.g. 'c_1.^r_x c_{1,1}' "
                        "or 'c_1.^0_E T_p' (repeatable; images go to image/NAME in trace.npz)")
    p.add_argument("--video", metavar="FILE", help="write what the behaviour's camera saw, .mp4 or .gif "
                   "(needs the video extra)")
    p.add_argument("--rerun", metavar="FILE.rrd", help="also record the run for the Rerun viewer "
                   "(needs the rerun extra)")
    p.add_argument("--debug", action="store_true", help="check every buffer write against its declared type")
    p.add_argument("--strict", action="store_true", help="stop at the first step that breaks an invariant of the "
                   "spec, print it with its snapshot and exit 1")
    p.add_argument("--no-monitor", action="store_true", help="do not check the spec's invariants at every step")
    p.add_argument("--allow-library", action="append", default=[], metavar="MODULE",
                   help="let operations bind to MODULE (and its submodules) besides easpec.runtime.ops")
    p.add_argument("--fault", action="append", default=[], metavar="FAULT",
                   help="inject a fault, e.g. drop:0.3, burst:5-6, occlude:8-10, noise:20, "
                        "nan-encoders:7-7.1 (repeatable; the list is below)")
    p.add_argument("--fault-seed", type=int, default=0, metavar="N", help="seed of the random faults (default 0)")
    g = p.add_argument_group("separate processes (docs/processes.md; needs the processes extra)")
    g.add_argument("--processes", nargs="?", const="agents", choices=("agents", "receptors", "elements"),
                   help="run each agent's virtual elements in an OS process of its own, buffers carried over "
                        "Zenoh, in lock step with the world: the trace is the single-process one bit for bit; "
                        "'receptors': each running virtual receptor in a process of its own too; 'elements': "
                        "every running virtual element alone")
    g.add_argument("--realtime", action="store_true",
                   help="pace simulated time to the wall clock (for agents run against something live; "
                        "warns when the run falls behind it)")
    g.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint the world process listens on, e.g. tls/192.168.1.5:7447 (default: a Unix "
                        "socket in the run's private folder; with --remote-process tls/127.0.0.1 on a free port); "
                        "tcp/ is taken as tls/: TLS with mutual authentication, certificates made for the run "
                        "unless --zenoh-config gives yours")
    g.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT",
                   help="Zenoh endpoint the world process connects to (a process that listens); tcp/ as tls/")
    g.add_argument("--zenoh-config", metavar="FILE",
                   help="a Zenoh configuration file (JSON5) of yours, for the world process and the processes it "
                        "starts: your TLS certificates (transport.link.tls), for a run across machines "
                        "(docs/processes.md)")
    g.add_argument("--insecure-transport", action="store_true",
                   help="let tcp/ (and other unauthenticated) endpoints stay plain: anyone who reaches them can read "
                        "the run's buffers and join it (its messages are still sealed); warned about")
    g.add_argument("--zenoh-key", metavar="PREFIX", help="key-expression prefix of the run (default easpec/<random>); "
                   "spec-agent --zenoh-key must give the same")
    g.add_argument("--remote-process", action="append", default=[], metavar="NAME",
                   help="do not start process NAME: wait for a spec-agent started by hand (another machine)")
    g.add_argument("--process-timeout", type=float, default=2.0, metavar="S",
                   help="a process that does not reply within S wall seconds is lost (default 2)")
    g.add_argument("--startup-timeout", type=float, default=60.0, metavar="S",
                   help="wall seconds to wait for every process to join (default 60)")
    g.add_argument("--run-secret-file", metavar="FILE",
                   help="the run's secret, which seals every message between the processes (HMAC-SHA256): read "
                        "from FILE, or written there fresh (owner-only) when it does not exist; needed to start a "
                        "process by hand (spec-agent --run-secret-file); default: a fresh secret in memory")
    g.add_argument("--kill-process", action="append", default=[], metavar="NAME:T",
                   help="send SIGKILL to process NAME at simulated time T (the fault test; repeatable)")
    p.add_argument("--no-plot", action="store_true", help="skip tracking.png")
    p.add_argument("--quiet", "-q", action="store_true", help="no progress output")
    p.add_argument("--version", action="version", version=f"spec-run {__version__}")
    return p


def main(argv: list[str] | None = None) -> int:
    p = _parser()
    args = p.parse_args(argv)
    args.command = ["spec-run", *(sys.argv[1:] if argv is None else argv)]
    chosen = _behaviour_choices(p, args)
    try:
        size = _check_options(p, args)
    except MissingExtra as exc:  # every missing extra alike: a message, exit 1
        print(f"spec-run: error: {exc}", file=sys.stderr)
        return 1
    _start_rendering_ahead(args)
    loaded = _load(p, args, chosen)
    if isinstance(loaded, int):
        return loaded
    module, world, memory = loaded
    processes = _process_options(p, args)
    if isinstance(processes, int):
        return processes
    native = _native(args)
    if isinstance(native, int):
        return native
    from .experiment import RunOptions

    options = RunOptions(args.behaviour, args.duration, args.settle, args.amplitude, args.frequency,
                         size[0], size[1], args.debug, tuple(args.record), video_frames=bool(args.video), memory=memory,
                         world=world, behaviours=chosen, monitor=not args.no_monitor,
                         strict=args.strict, processes=processes, realtime=args.realtime, metric=args.metric,
                         native=native)
    plan = _fault_plan(p, args, module)
    # SIGINT (Ctrl-C) and SIGTERM stop the run at the next sample; the handlers stay installed
    # until every output is written, so a second signal cannot cut the writing short
    interrupted = {"flag": False, "signal": None}

    def on_signal(signum, frame):
        interrupted["flag"] = True
        interrupted["signal"] = interrupted["signal"] or signum

    lock = _OutputLock(Path(args.out))
    busy = lock.take()
    if busy is not None:
        print(f"spec-run: error: --out {args.out}: {busy}", file=sys.stderr)
        return 1
    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _run_and_write(args, module, options, plan, interrupted)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        lock.release()


def _start_rendering_ahead(args) -> None:
    """A run long enough to render in a render process starts its child before the spec is
    compiled, so that it is ready when the world wants it (runtime/world/render_process.py)."""
    from easpec.runtime.world.render_process import start_ahead
    from easpec.runtime.world.scene import render_process_helps

    from .experiment import render_process_wanted

    if render_process_wanted(args.duration) and render_process_helps():
        start_ahead()


class _OutputLock:
    """One run writes into an output folder at a time: a second spec-run with the same --out
    would interleave its checkpoints with the first's. An advisory lock (flock) on a file in the
    folder, held while the run writes, released (and the file removed, and the folder if the run
    made it and wrote nothing there) when it is done; a run killed outright leaves the file, not
    the lock."""

    NAME = ".spec-run.lock"

    def __init__(self, folder: Path) -> None:
        self.path = folder / self.NAME
        self._file: Any = None
        self._made = not folder.exists()

    def take(self) -> str | None:
        """None when the lock is held; else why not (another run's pid)."""
        import fcntl

        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            f = open(self.path, "a+", encoding="utf-8")
        except OSError as exc:
            return f"cannot write into it: {exc.strerror or exc}"
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            f.seek(0)
            holder = f.read().strip() or "?"
            f.close()
            return f"another spec-run (pid {holder}) is writing into this folder; give another --out"
        f.seek(0)
        f.truncate()
        f.write(str(os.getpid()))
        f.flush()
        self._file = f
        return None

    def release(self) -> None:
        if self._file is not None:
            try:
                self.path.unlink()
                if self._made and not any(self.path.parent.iterdir()):
                    self.path.parent.rmdir()  # (a run refused before its first step leaves no folder)
            except OSError:
                pass
            self._file.close()  # (closing releases the lock)
            self._file = None


def _unwritable(folder: Path) -> str | None:
    """Why the outputs cannot be written into ``folder`` (None: they can): found before the run,
    not after it."""
    for parent in (folder, *folder.parents):
        if parent.exists():
            if not parent.is_dir():
                return f"{parent} is not a folder"
            if not os.access(parent, os.W_OK | os.X_OK):
                return f"{parent} is not writable"
            return None
    return None


def _behaviour_choices(p: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, str]:
    """The run's behaviour (into ``args.behaviour``) and the other agents' (AGENT=NAME), returned."""
    plain = [b for b in args.behaviour if "=" not in b]
    chosen: dict[str, str] = {}
    for b in args.behaviour:
        if "=" in b:
            key, _, name = b.partition("=")
            chosen[key.strip()] = name.strip()
    if len(plain) != 1:
        p.error(f"--behaviour: give the run's behaviour exactly once (got {', '.join(plain) or 'none'}); "
                "other agents' are given as AGENT=NAME")
    args.behaviour = plain[0]
    return chosen


def _check_options(p: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[int | None, int | None]:
    """The options that need nothing loaded, checked; the image size (None: the world file's)."""
    w = h = None
    if args.image_size is not None:
        try:
            w, h = (int(v) for v in args.image_size.lower().split("x"))
        except ValueError:
            p.error(f"--image-size must be WxH, e.g. 320x240, got {args.image_size!r}")
        if w <= 0 or h <= 0:
            p.error(f"--image-size must be positive, got {args.image_size!r}")
    for option, value in (("--duration", args.duration), ("--settle", args.settle), ("--amplitude", args.amplitude),
                          ("--frequency", args.frequency), ("--offset", args.offset),
                          ("--process-timeout", args.process_timeout), ("--startup-timeout", args.startup_timeout)):
        if value is not None and not math.isfinite(value):
            p.error(f"{option} must be a finite number, got {value}")
    if args.duration <= 0 or args.settle < 0:
        p.error("--duration must be positive and --settle non-negative")
    problem = _unwritable(Path(args.out))
    if problem is not None:
        p.error(f"--out {args.out}: {problem}")
    if args.strict and args.no_monitor:
        p.error("--strict stops at a violation of an invariant, which --no-monitor does not check")
    if args.settle >= args.duration:
        p.error(f"--settle {args.settle:g} must be shorter than --duration {args.duration:g}: "
                "no sample would be left for the error statistics")
    if args.video:
        from .video import VideoError, check_video

        try:
            check_video(Path(args.video))
        except VideoError as exc:
            p.error(str(exc))
    if args.rerun:
        from .recording_rerun import require_rerun

        require_rerun()  # (MissingExtra: the command line is right, the installation lacks a part)
    return w, h


def _load(p: argparse.ArgumentParser, args: argparse.Namespace, chosen: dict[str, str]):
    """The agent's module, its world and the memory --set and --offset give it, each checked;
    an exit code when one fails."""
    from .binding import BindingError, memory_field, parse_settings
    from .loader import NoWorldError, SpecError, allow_libraries, load_agent_module, require_world

    allow_libraries(args.allow_library)
    try:  # what PATH is (a spec that compiles, a generated module) is said first, then a missing world
        module = load_agent_module(args.path, args.agent)
        world_file = require_world(args.path, args.world)
    except NoWorldError as exc:
        print(exc, file=sys.stderr)
        return 2
    except SpecError as exc:
        sys.stdout.write(exc.report)
        return 1
    except ImportError as exc:  # an operation bound to a module that is not allowed or not there
        print(f"spec-run: error: {exc}", file=sys.stderr)
        return 1
    behaviours = module.AGENT.behaviours + module.AGENT.tasks
    if args.behaviour not in behaviours:
        near = difflib.get_close_matches(args.behaviour, behaviours, n=1)
        p.error(f"agent {module.AGENT.name} has no behaviour or task {args.behaviour!r}"
                f"{f' (did you mean {near[0]}?)' if near else ''}; choose one of: {', '.join(behaviours)}")
    from easpec.runtime.scheduler import Scheduler

    try:  # every choice of behaviour is checked before the world is built
        Scheduler.choose_behaviours(module.AGENT, args.behaviour, chosen)
    except ValueError as exc:
        p.error(f"--behaviour: {exc}")
    from easpec.runtime.world.description import WorldError, load_world

    try:
        world = load_world(world_file)
        memory = parse_settings(module, args.settings)
        metric = world.metric_for(args.behaviour, args.metric)  # (an unknown --metric is said here)
        if args.offset is not None:
            if metric is None or metric.offset is None:
                raise BindingError(f"--offset: {world.path} has no metric for {args.behaviour} with an offset "
                                   "field; use --set ELEMENT.FIELD=VALUE")
            ref = memory_field(module.AGENT, metric.offset, "--offset")
            t = np.eye(4)
            t[2, 3] = args.offset
            memory.setdefault(ref.element, {})[ref.field] = t
    except WorldError as exc:
        print(f"spec-run: error: {'--metric: ' if args.metric and 'metrics.' in str(exc) else ''}{exc}", file=sys.stderr)
        return 1
    except BindingError as exc:
        print(f"spec-run: error: {exc}", file=sys.stderr)
        return 1
    return module, world, memory


def _native(args: argparse.Namespace):
    """--target cpp: the C++ steps of the spec, built now (None for the Python target; 1 when they cannot be)."""
    if args.target != "cpp":
        return None
    if args.debug:
        print("spec-run: error: --target cpp with --debug: not supported (debug mode checks every value of the "
              "Python steps)", file=sys.stderr)
        return 1
    from .native import NativeUnavailable, native_for_run

    try:
        native = native_for_run(args.path)
    except NativeUnavailable as exc:
        print(f"spec-run: error: {exc}", file=sys.stderr)
        return 1
    if not args.quiet:
        print(f"spec-run: --target cpp: in C++ {', '.join(native.summary()['steps']) or 'nothing'}", file=sys.stderr)
    return native


def _process_options(p: argparse.ArgumentParser, args: argparse.Namespace):
    """--processes and its options (None: one process); an exit code when Zenoh is missing."""
    processes = None
    if args.processes is None:
        used = [o for o, v in (("--zenoh-listen", args.zenoh_listen), ("--zenoh-connect", args.zenoh_connect),
                               ("--zenoh-key", args.zenoh_key), ("--remote-process", args.remote_process),
                               ("--kill-process", args.kill_process), ("--run-secret-file", args.run_secret_file),
                               ("--zenoh-config", args.zenoh_config),
                               ("--insecure-transport", args.insecure_transport)) if v]
        if used:
            p.error(f"{', '.join(used)} need --processes")
    else:
        from .processes import ProcessError, ProcessOptions, require_zenoh

        kills = []
        for k in args.kill_process:
            name, _, t = k.rpartition(":")
            try:
                kills.append((name, float(t)))
            except ValueError:
                p.error(f"--kill-process expects NAME:T (simulated seconds), got {k!r}")
            if not name:
                p.error(f"--kill-process expects NAME:T (simulated seconds), got {k!r}")
        if args.process_timeout <= 0 or args.startup_timeout <= 0:
            p.error("--process-timeout and --startup-timeout must be positive")
        try:
            require_zenoh()
        except ProcessError as exc:
            print(f"spec-run: error: {exc}", file=sys.stderr)
            return 1
        if args.zenoh_config is not None and not Path(args.zenoh_config).is_file():
            p.error(f"--zenoh-config {args.zenoh_config}: no such file")
        if args.insecure_transport:  # said before the run, even with --quiet (and in metrics.json)
            print("spec-run: warning: --insecure-transport: tcp/ endpoints stay plain TCP: whoever reaches them can "
                  "read every buffer of the run and join its key space (its messages are still sealed)",
                  file=sys.stderr)
        processes = ProcessOptions(args.path, args.agent, args.processes, tuple(args.zenoh_listen),
                                   tuple(args.zenoh_connect), args.zenoh_key, tuple(args.remote_process),
                                   args.process_timeout, args.startup_timeout, tuple(args.allow_library), tuple(kills),
                                   args.run_secret_file, args.zenoh_config, args.insecure_transport, args.target)
    return processes


def _fault_plan(p: argparse.ArgumentParser, args: argparse.Namespace, module):
    """The faults --fault asks for, checked against the agent (None: none)."""
    if not args.fault:
        return None
    from .faults import FaultPlan, FaultSyntaxError

    try:
        plan = FaultPlan(args.fault, seed=args.fault_seed)
        plan.check(module.AGENT)
    except FaultSyntaxError as exc:
        p.error(str(exc))
    return plan


class OutputUnwritable(Exception):
    """A file of --out (or --video) cannot be written: which one, and why."""


def _output(path: Path, write):
    """``write(path, value)`` as a one-argument callable whose OSError names ``path``."""
    def written(value):
        try:
            return write(path, value)
        except OSError as exc:
            raise OutputUnwritable(f"cannot write {path}: {exc.strerror or exc}; the run's outputs are "
                                   "incomplete (free space, or choose another --out)") from exc
    return written


def _write_results(args, out: Path, result) -> None:
    """The run's files: trace and metrics first (the figures), then the plots and the video."""
    from .outputs import write_metrics, write_trace

    _output(out / "trace.npz", write_trace)(result.trace)
    not_finite = _output(out / "metrics.json", write_metrics)(result.metrics)
    if not_finite:  # a figure that cannot be right is said even with --quiet
        print(f"spec-run: warning: {len(not_finite)} figure(s) of the run are not finite, written as null in "
              f"metrics.json: {', '.join(not_finite[:5])}{' ...' if len(not_finite) > 5 else ''}", file=sys.stderr)
    if not args.no_plot and len(result.trace["time"]):
        from .plot import plot_cameras, plot_tracking
        _output(out / "tracking.png", lambda path, r: plot_tracking(path, r.trace, r.metrics))(result)
        _output(out / "cameras.png", lambda path, r: plot_cameras(path, r.camera_frames, r.trace))(result)
    if args.video and result.video:
        from .video import write_video
        _output(Path(args.video), write_video)(result.video)


def _run_and_write(args, module, options, plan, interrupted: dict) -> int:
    from .experiment import run_experiment
    from .outputs import write_metrics, write_trace

    def progress(t: float, total: float, err: float) -> None:
        if not args.quiet:
            print(f"  [{t:6.1f}/{total:.1f} s] error {err * 1000:6.1f} mm", file=sys.stderr, flush=True)

    if not args.quiet:
        world = options.world
        print(f"spec-run: {module.AGENT.name}, behaviour {args.behaviour}, {args.duration:g} s simulated, "
              f"world {world.name} ({world.path})", file=sys.stderr)
        metric = world.metric_for(args.behaviour, args.metric)
        if metric is None:
            print(f"spec-run: note: no metric for {args.behaviour} ({world.path} has no [metrics.{args.behaviour}] "
                  f"nor [metrics.default], or --metric none): no error figures", file=sys.stderr)
        elif metric.behaviour != args.behaviour:
            print(f"spec-run: measured by {world.path}'s [metrics.{metric.behaviour}] ({metric.kind}: "
                  f"{metric.follower}{' on ' + metric.target if metric.target else ''})", file=sys.stderr)
    out = Path(args.out)
    observers = []
    if args.rerun:
        from .recording_rerun import RerunRecording

        observers.append(RerunRecording(args.rerun, module.AGENT, options.world, options.record,
                                        plan.faults if plan is not None else ()))
    provenance = _provenance(args, options.world)
    try:
        result = run_experiment(module, options, progress, stop=lambda: interrupted["flag"],
                                checkpoint=_output(out / "trace.npz", write_trace),
                                checkpoint_metrics=_output(out / "metrics.json",
                                                           lambda path, m: write_metrics(path, {**m, **provenance})),
                                faults=plan, observers=observers)
    except Exception as exc:  # a runtime error already points at the spec line; world errors name the file
        # (a KeyError's str() is its message quoted: say the message)
        message = exc.args[0] if isinstance(exc, KeyError) and exc.args and isinstance(exc.args[0], str) else exc
        print(f"spec-run: error: {message}", file=sys.stderr)
        return 1
    finally:
        for observer in observers:
            observer.close()
    result.metrics.update(provenance)
    try:
        _write_results(args, out, result)
    except OutputUnwritable as exc:  # a full or read-only disk: said, not a traceback; no .tmp is left
        print(f"spec-run: error: {exc}", file=sys.stderr)
        return 1
    m = result.metrics
    if not args.quiet:
        for line in summary_lines(args, out, result):
            print(line, file=sys.stderr)
    warning = pacing_warning(m)
    if warning is not None:  # asked for and not delivered: said even with --quiet
        print(warning, file=sys.stderr)
    for text in m.get("warnings", ()):  # what makes the figures mean less: said even with --quiet
        print(f"spec-run: warning: {text}", file=sys.stderr)
    if result.violation is not None:
        print(f"spec-run: stopped (--strict): {result.violation}", file=sys.stderr)
        return 1
    if not result.interrupted:
        return 0
    return 143 if interrupted["signal"] == signal.SIGTERM else 130


def _provenance(args: argparse.Namespace, world) -> dict:
    """What metrics.json says of how its run was made: the command line, the --set values as
    given, the world file and the SHA-256 of its bytes and of its MJCF's."""
    def sha256(path: Path) -> str | None:
        try:
            return hashlib.sha256(path.read_bytes()).hexdigest()
        except OSError:
            return None
    return {"command": list(args.command), "settings": list(args.settings),
            "world_sha256": sha256(Path(world.path)), "mjcf_sha256": sha256(Path(world.mjcf))}


def summary_lines(args: argparse.Namespace, out: Path, result) -> list[str]:
    """What spec-run says of a run it wrote: the files, the error figures, the switches of
    behaviour, the fallbacks and odd inputs, the processes, faults, pacing and invariants."""
    m = result.metrics
    lines = [f"spec-run: {'interrupted, ' if result.interrupted else ''}wrote {out}/metrics.json, trace.npz"
             + ("" if args.no_plot else ", tracking.png, cameras.png")
             + (f" and {args.rerun} (open it with: rerun {args.rerun})" if args.rerun else "")]
    rms = m["rms_error_m"]
    if rms is not None:
        lines.append(f"  RMS error {rms * 1000:.1f} mm, max {m['max_error_m'] * 1000:.1f} mm after {args.settle:g} s; "
                     f"final {m['final_error_m'] * 1000:.1f} mm; real-time factor {m['realtime_factor']}x; "
                     f"target lost in {m['target_lost_frames']} of {m['frames']} frames "
                     f"({m['target_lost_frames_after_settle']} of {m['frames_after_settle']} after {args.settle:g} s)")
    lines += [f"  {tr['time_s']:7.3f} s: {tr['from']} -> {tr['to']} ({tr['condition']}, {tr['where']})"
              for tr in m.get("transitions", ())]
    ended = m.get("task_ended")
    if ended is not None:
        lines.append(f"  {ended['element']} entered final state {ended['final_state']} at {ended['time_s']:.3f} s: "
                     f"the run ended there (of --duration {args.duration:g} s)")
    lines += [f"  phase {p['behaviour']} from {p['from_s']:.3f} s: RMS {p['rms_error_m'] * 1000:.1f} mm, max "
              f"{p['max_error_m'] * 1000:.1f} mm after {args.settle:g} s" for p in m.get("phases", ())
              if p["rms_error_m"] is not None]
    lines += [f"  {site}: fell back {n} times (??)" for site, n in m["fallbacks"].items()]
    if m["stale_inputs"]:
        lines.append(f"  stale inputs (older than their limit): {m['stale_inputs_by_buffer']}")
    if m["non_finite_inputs"]:
        lines.append(f"  non-finite inputs: {m['non_finite_inputs']}")
    schedule = m.get("schedule") or {}
    if schedule.get("interpreted_because"):
        lines.append(f"  instants interpreted element by element, not compiled: {schedule['interpreted_because']}")
    if "processes" in m:
        lines += _processes_lines(m["processes"])
    if "faults" in m:
        mc = m["faults"]["motor_commands"]
        lines.append(f"  faults injected: {m['faults']['injected']}; motor commands: {mc['count']}, "
                     f"{mc['non_finite']} non-finite, {mc['out_of_limits']} out of limits")
        lines += [f"  fault {text} acts on {', '.join(targets) or 'nothing'}"
                  for text, targets in m["faults"].get("targets", {}).items()]
    return lines + pacing_summary(m) + _invariant_lines(m.get("invariants") or {})


def _processes_lines(pm: dict) -> list[str]:
    lat = pm["message_latency_ms"]
    lines = [f"  processes ({pm['mode']}, Zenoh {', '.join(pm['endpoints'])}, key {pm['key']}): "
             + ", ".join(f"{q['name']} ({', '.join(q['elements'])})" for q in pm["processes"])
             + (f"; per-message latency median {lat['median']:.3f} ms, p99 {lat['p99']:.3f} ms" if lat else "")]
    lines += [f"  lost process {lost['process']} (agent {lost['agent']}: {', '.join(lost['elements'])}) at "
              f"{lost['time_s']:.3f} s: {lost['reason']}" for lost in pm["lost"]]
    if pm["rejected_messages"]:
        lines.append(f"  rejected messages: {pm['rejected_messages']}")
    t = pm.get("transport") or {}
    if t.get("tls"):
        lines.append("  transport: TLS" + (", mutual authentication" if t.get("mutual_authentication") else
                                           ", the world's certificate only") + f"; credentials {t['credentials']}"
                     + (f"; access control {t['access_control']}" if t.get("access_control") else ""))
    elif t.get("private_socket") and not t.get("plain"):
        lines.append("  transport: the run's private Unix socket (its folder is its owner's only)")
    lines += [f"  warning: {w}" for w in pm.get("warnings", ())]
    return lines


def _invariant_lines(invariants: dict) -> list[str]:
    if not invariants:
        return []
    broken = {k: v for k, v in invariants.items() if v["violations"]}
    lines = [f"  invariants: {len(invariants)} monitored, "
             f"{sum(v['checked'] for v in invariants.values())} checks, {len(broken)} violated"]
    lines += [f"  {v['where']}: {k} violated {v['violations']} times of {v['checked']}, first at "
              f"{v['first_time_s']} s" for k, v in broken.items()]
    return lines


#: the share of --realtime's events over 1 ms late from which a run is said to have fallen behind
FELL_BEHIND = 0.01


def pacing_summary(m: dict) -> list[str]:
    """What --realtime did (metrics.json "realtime"): the events paced, the time the loop waited
    for the wall clock, and how many events it reached late."""
    rt = m.get("realtime")
    if not rt:
        return []
    late = rt["late_events"]
    return [f"  --realtime: {rt['events']} events paced to the wall clock, {rt['idle_s']:.2f} s waited for it; "
            f"{late} more than 1 ms late" + (f" (at most {rt['max_lag_ms']:.0f} ms)" if late else "")]


def pacing_warning(m: dict) -> str | None:
    """A warning when --realtime fell behind the wall clock (more than :data:`FELL_BEHIND` of its
    events over 1 ms late): the loop is slower than real time with these options on this machine,
    and whatever it talks to live saw it late."""
    rt = m.get("realtime")
    if not rt or not rt["events"] or rt["late_events"] <= FELL_BEHIND * rt["events"]:
        return None
    share = rt["late_events"] / rt["events"]
    return (f"spec-run: warning: --realtime fell behind the wall clock: {100 * share:.0f} % of its events "
            f"more than 1 ms late, at most {rt['max_lag_ms']:.0f} ms: this machine runs the loop slower than real "
            f"time with these options (--no-monitor and a smaller --image-size make it cheaper)")


if __name__ == "__main__":
    sys.exit(main())
