"""`redbot-hil run`: supervisor, plant and controller as three OS processes on the bus, then the report.

    RunOptions(...)                          what the user asked for (see redbot_hil/run_cli.py)
    compose(opts) -> Config                  the one config of every role: file, overrides, run's flags, the
                                             registries' preflights (UsageError / ConfigError -> exit code 2)
    prepare(opts) -> Plan                    compose, check the output paths, pick free ports, write the config
    Loop(plan)                               the three role processes (context manager: ends every one)
        .start(role) -> ready_ns             start `python -m <role>`, wait for its `READY <role>` line
        .kill(role, sig=SIGKILL)             e.g. kill -9 the plant (fault tests)
        .stop(role) -> exit code             SIGTERM, SIGKILL after the grace period
        .close()                             stop all (plant, controller, then supervisor), never leaves one
        .report() -> dict                    the supervisor's report (after it stopped) + every role's own report
    run(opts) -> dict                        the whole thing: start, run S seconds, stop, report

Every role reads one config file (workdir/run.toml) and writes its report to workdir/<role>.json.
Topology (Zenoh): the config's transport.zenoh.peers gives each role its own free port
tcp/127.0.0.1:P_role, which it listens on, and the other two, which it connects to (peer mode,
multicast scouting off: common/config.py defaults). Start order supervisor ->
plant -> controller, each after the previous one's READY, so the supervisor sees the loop from its
first command. Stop order plant -> controller -> supervisor: the plant goes first so that
stopping the controller does not trip its watchdog; the supervisor last, so it saw everything.

Every child gets PR_SET_PDEATHSIG (SIGTERM) so that even a kill -9 of `run` ends the roles.
"""
from __future__ import annotations

import ctypes
import json
import math
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from common.clock import NS_PER_S, now_ns
from common.config import Config, load_config, parse_override, write_config
from common.errors import UsageError
from common.ports import free_ports, port_free

ROLES = ("supervisor", "plant", "controller")
MODES = ("realtime", "lockstep")
READY_TIMEOUT_S = 60.0       # start-up includes MuJoCo and numba imports on a loaded 2-core host
STOP_GRACE_S = 5.0           # SIGTERM -> SIGKILL (roles promise to stop within 1 s)
LOCKSTEP_MARGIN_S = 120.0    # a lock-step controller ends by itself after S s of plant time; wait this long


class RoleError(RuntimeError):
    """A role died or did not become ready; the message carries its stderr tail."""




@dataclass
class RunOptions:
    seconds: float = 10.0
    transport: str | None = None          # default: config transport.kind
    plant: str | None = None              # mujoco | fmu:PATH (default: config plant.kind)
    mode: str | None = None               # realtime | lockstep
    params: str | None = None
    config: str | None = None
    overrides: list[str] = field(default_factory=list)
    plot: str | None = None
    baseline: bool = False
    viewer: bool = False
    video: str | None = None
    root: str | None = None               # boom | planar (plant flag)
    ports: tuple[int, int, int] | None = None   # supervisor, plant, controller
    ready_timeout_s: float = READY_TIMEOUT_S
    extra: dict[str, list[str]] = field(default_factory=dict)   # additional flags per role
    cpg: str | None = None                # ifa | matsuoka (default: config controller.cpg); matsuoka: plant --ankles
    trajectory: str | None = None         # keep the plant's per-command qpos/qvel dump (.npz) here


@dataclass
class Plan:
    opts: RunOptions
    config: Config                        # composed once; every role reads it from config_path
    ports: dict[str, int]
    workdir: Path
    config_path: Path
    trajectory_path: Path | None
    gl: str | None = None                 # offscreen GL backend for --video

    def cleanup(self) -> None:
        """Remove the work directory (the config, stderr logs, the reports, the trajectory)."""
        shutil.rmtree(self.workdir, ignore_errors=True)

    def report_path(self, role: str) -> Path:
        return self.workdir / f"{role}.json"

    def command(self, role: str) -> list[str]:
        """argv of one role: `python -m <role>` with the run's config file and the role's own flags."""
        o = self.opts
        argv = [sys.executable, "-m", role, "--config", str(self.config_path), "--report", str(self.report_path(role))]
        if role == "supervisor":
            argv += ["--plot", o.plot] if o.plot else []
            argv += ["--baseline"] if o.baseline else []
        elif role == "plant":
            if self.trajectory_path is not None:
                argv += ["--trajectory", str(self.trajectory_path)]
        elif role == "controller":
            if self.config.mode == "lockstep":
                argv += ["--seconds", repr(float(o.seconds))]
        return argv + list(o.extra.get(role, ()))


def gl_backend() -> str | None:
    """An offscreen GL backend MuJoCo can use here ('egl' or 'osmesa'), else None (probed in a child)."""
    probe = ("import mujoco; m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><geom size=\"1\"/>"
             "</worldbody></mujoco>'); mujoco.Renderer(m, 8, 8)")
    for backend in ("egl", "osmesa"):
        env = {**os.environ, "MUJOCO_GL": backend, "PYOPENGL_PLATFORM": backend}
        try:
            if subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, timeout=60).returncode == 0:
                return backend
        except (OSError, subprocess.SubprocessError):
            pass
    return None


def compose(opts: RunOptions) -> Config:
    """The one config every role of the run reads: the file and -o overrides, then run's own flags, then
    what the chosen CPG needs (controller.cpgs entry `implies`); each part's preflight has passed."""
    from bus.transports import TRANSPORTS
    from controller.cpgs import CPGS
    from plant.plants import PLANTS

    overrides: dict = {}
    for text in opts.overrides:
        k, v = parse_override(text)
        overrides[k] = v
    if opts.transport is not None:
        TRANSPORTS.entry(opts.transport, "--transport")
        overrides["transport.kind"] = opts.transport
    if opts.mode is not None:
        if opts.mode not in MODES:
            raise UsageError(f"--mode {opts.mode!r}: allowed: {', '.join(MODES)}")
        overrides["mode"] = opts.mode
    if opts.plant is not None:
        overrides.update(PLANTS.overrides(opts.plant, "--plant"))
    if opts.root is not None:
        overrides["plant.root"] = opts.root
    if opts.cpg is not None:
        CPGS.entry(opts.cpg, "--cpg")
        overrides["controller.cpg"] = opts.cpg
    if opts.params is not None:
        overrides["controller.params"] = opts.params
    cfg = load_config(opts.config, overrides)          # ConfigError names the key
    implied = dict(CPGS.entry(cfg.controller.cpg).implies)
    if implied:
        cfg = load_config(opts.config, {**overrides, **implied})
    TRANSPORTS.preflight(cfg.transport.kind, cfg)
    PLANTS.preflight(cfg.plant.kind, cfg)
    CPGS.preflight(cfg.controller.cpg, cfg)
    return cfg


def _check_ports(ports: tuple[int, int, int]) -> list[int]:
    if len(set(ports)) != 3:
        raise UsageError(f"--ports {ports}: need three different ports (supervisor, plant, controller)")
    for p in ports:
        if not 1 <= p <= 65535:
            raise UsageError(f"--ports: {p} is not a TCP port (1..65535)")
        if not port_free(p):
            raise UsageError(f"--ports: port {p} on 127.0.0.1 is in use")
    return list(ports)


def _check_outputs(opts: RunOptions) -> str | None:
    """--plot, --video, --trajectory, --viewer; returns the offscreen GL backend --video needs."""
    if opts.plot is not None:
        try:
            Path(opts.plot).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise UsageError(f"--plot {opts.plot!r}: cannot create the directory ({e.strerror})") from None
    if opts.viewer:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise UsageError("--viewer: no display here (DISPLAY and WAYLAND_DISPLAY are unset); "
                             "use --video FILE.gif to render offscreen")
        raise UsageError("--viewer: the plant process has no viewer window yet; use --video FILE.gif")
    if opts.trajectory is not None and not Path(opts.trajectory).resolve().parent.is_dir():
        raise UsageError(f"--trajectory {opts.trajectory!r}: directory does not exist")
    if opts.video is None:
        return None
    if not opts.video.lower().endswith(".gif"):
        raise UsageError(f"--video {opts.video!r}: only .gif can be written here (no ffmpeg); name it FILE.gif")
    if not Path(opts.video).resolve().parent.is_dir():
        raise UsageError(f"--video {opts.video!r}: directory does not exist")
    gl = gl_backend()
    if gl is None:
        raise UsageError("--video: no offscreen GL backend (EGL or OSMesa) works on this host")
    return gl


def prepare(opts: RunOptions) -> Plan:
    """Check the request (one clear UsageError/ConfigError each), compose the roles' config, plan ports and files."""
    if not (isinstance(opts.seconds, (int, float)) and math.isfinite(opts.seconds) and opts.seconds > 0):
        raise UsageError(f"--seconds {opts.seconds!r}: must be a number > 0")
    if not (math.isfinite(opts.ready_timeout_s) and opts.ready_timeout_s > 0):
        raise UsageError(f"ready timeout {opts.ready_timeout_s!r}: must be > 0")
    cfg = compose(opts)
    gl = _check_outputs(opts)
    ports = _check_ports(opts.ports) if opts.ports is not None else free_ports(3)
    ports_by_role = dict(zip(ROLES, ports))
    if cfg.transport.kind == "zenoh":
        peers = {r: f"tcp/127.0.0.1:{p}" for r, p in ports_by_role.items()}
        cfg = cfg.model_copy(update={"transport": cfg.transport.model_copy(
            update={"zenoh": cfg.transport.zenoh.model_copy(update={"peers": peers})})})
    workdir = Path(tempfile.mkdtemp(prefix="redbot-run-"))
    trajectory = None
    if opts.trajectory is not None:
        trajectory = Path(opts.trajectory).resolve()
    elif opts.video is not None:
        trajectory = workdir / "trajectory.npz"
    config_path = workdir / "run.toml"
    write_config(cfg, config_path)
    return Plan(opts, cfg, ports_by_role, workdir, config_path, trajectory, gl)


def _die_with_parent() -> None:
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
    except OSError:
        pass


class RoleProcess:
    """One child: stdout lines read by a thread (READY, the final JSON line), stderr to a file."""

    def __init__(self, role: str, argv: list[str], workdir: Path, generation: int):
        self.role = role
        self.argv = argv
        self.stderr_path = workdir / f"{role}.{generation}.stderr"
        self._err = open(self.stderr_path, "wb")
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        self.proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=self._err,
                                     env=env, preexec_fn=_die_with_parent)
        self.pid = self.proc.pid
        self.lines: list[str] = []
        self.ready = threading.Event()
        self.ready_ns = 0
        self._reader = threading.Thread(target=self._read, name=f"{role}-stdout", daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for raw in self.proc.stdout:
            line = raw.decode(errors="replace").rstrip("\n")
            if not self.ready.is_set() and line.strip() == f"READY {self.role}":
                self.ready_ns = now_ns()
                self.ready.set()
            self.lines.append(line)

    def stderr_tail(self, n: int = 5) -> str:
        try:
            text = self.stderr_path.read_text(errors="replace")
        except OSError:
            return ""
        return " | ".join(ln for ln in text.strip().splitlines()[-n:])

    def wait_ready(self, timeout_s: float) -> int:
        deadline = time.monotonic() + timeout_s
        while not self.ready.wait(0.05):
            code = self.proc.poll()
            if code is not None:
                self._reader.join(1.0)
                if self.ready.is_set():
                    break
                tail = self.stderr_tail()
                if code == 2:   # the role refused its input (port in use, bad file, config out of range)
                    line = re.sub(r"^(redbot-hil |python -m )?\w+: error: ", "", self.stderr_tail(1))
                    raise UsageError(f"{self.role}: {line or 'exit code 2'}")
                raise RoleError(f"{self.role} exited with code {code} before READY: {tail}")
            if time.monotonic() > deadline:
                raise RoleError(f"{self.role} not READY after {timeout_s:g} s: {self.stderr_tail() or 'no stderr'}")
        return self.ready_ns

    def alive(self) -> bool:
        return self.proc.poll() is None

    def signal(self, sig: int) -> None:
        if self.alive():
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                pass

    def stop(self, grace_s: float = STOP_GRACE_S) -> int:
        """SIGTERM, then SIGKILL after grace_s; returns the exit code (negative: killed by that signal)."""
        self.signal(signal.SIGTERM)
        try:
            code = self.proc.wait(grace_s)
        except subprocess.TimeoutExpired:
            self.signal(signal.SIGKILL)
            code = self.proc.wait()
        self._reader.join(2.0)
        self._err.close()
        return code


class Loop:
    """The three role processes of one run; see the module docstring."""

    def __init__(self, plan: Plan):
        self.plan = plan
        self.procs: dict[str, RoleProcess] = {}
        self.history: list[RoleProcess] = []      # every process ever started (restarts included)
        self.exit_codes: dict[str, list[int]] = {r: [] for r in ROLES}

    def __enter__(self) -> "Loop":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def start(self, role: str, timeout_s: float | None = None) -> int:
        """Start one role (again, after a kill) and wait for READY; returns the READY arrival on common.clock."""
        old = self.procs.get(role)
        if old is not None and old.alive():
            raise RuntimeError(f"{role} is already running (pid {old.pid})")
        p = RoleProcess(role, self.plan.command(role), self.plan.workdir, len(self.history))
        self.procs[role] = p
        self.history.append(p)
        return p.wait_ready(self.plan.opts.ready_timeout_s if timeout_s is None else timeout_s)

    def start_all(self) -> None:
        for role in ROLES:
            self.start(role)

    def kill(self, role: str, sig: int = signal.SIGKILL) -> None:
        p = self.procs[role]
        p.signal(sig)
        p.proc.wait()
        self.exit_codes[role].append(p.proc.returncode)

    def stop(self, role: str, grace_s: float = STOP_GRACE_S) -> int | None:
        p = self.procs.get(role)
        if p is None:
            return None
        was_alive = p.alive()
        code = p.stop(grace_s)
        if was_alive:
            self.exit_codes[role].append(code)
        return code

    def wait_exit(self, role: str, timeout_s: float) -> int | None:
        try:
            return self.procs[role].proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def pids(self) -> list[int]:
        return [p.pid for p in self.history]

    def close(self) -> None:
        """Stop every role, plant first, supervisor last; never leaves a process behind."""
        for role in ("plant", "controller", "supervisor"):
            try:
                self.stop(role)
            except Exception:                       # keep going: the others must be ended too
                p = self.procs.get(role)
                if p is not None:
                    p.signal(signal.SIGKILL)
        for p in self.history:                     # restarted roles' earlier processes
            if p.alive():
                p.signal(signal.SIGKILL)
                p.proc.wait()

    def role_report(self, role: str) -> dict | None:
        """What `role` wrote to its --report file at exit (the last process of that role), or None."""
        try:
            return json.loads(self.plan.report_path(role).read_text())
        except (OSError, ValueError):
            return None

    def report(self) -> dict:
        """The supervisor's report (read after it stopped) plus each role's own report."""
        rep = self.role_report("supervisor")
        if rep is None:
            sup = self.procs.get("supervisor")
            raise RoleError(f"supervisor wrote no report: {sup.stderr_tail() if sup else ''}")
        rep["roles"] = {role: {"pid": p.pid, "exit_codes": self.exit_codes[role], "report": self.role_report(role)}
                        for role in ROLES if (p := self.procs.get(role)) is not None}
        rep["ports"] = self.plan.ports if self.plan.config.transport.kind == "zenoh" else None
        return rep


def run(opts: RunOptions, plan: Plan | None = None, progress=None) -> dict:
    """Start the roles, run opts.seconds (real time: wall clock; lock step: plant time), stop, report."""
    plan = plan or prepare(opts)
    with Loop(plan) as loop:
        loop.start_all()
        started = now_ns()
        if plan.config.mode == "lockstep":
            if loop.wait_exit("controller", opts.seconds + LOCKSTEP_MARGIN_S) is None:
                raise RoleError(f"lock-step controller did not finish {opts.seconds:g} s of plant time "
                                f"within {opts.seconds + LOCKSTEP_MARGIN_S:g} s of wall time")
            loop.exit_codes["controller"].append(loop.procs["controller"].proc.returncode)
        else:
            end = started + int(opts.seconds * NS_PER_S)
            while (t := now_ns()) < end:
                for role, p in loop.procs.items():
                    if not p.alive():
                        raise RoleError(f"{role} died during the run (exit code {p.proc.returncode}): "
                                        f"{p.stderr_tail()}")
                time.sleep(min(0.2, (end - t) / NS_PER_S))
        loop.close()
        rep = loop.report()
    rep["run"] = {"seconds": opts.seconds, "mode": plan.config.mode, "transport": plan.config.transport.kind,
                  "plant": opts.plant or plan.config.plant.kind, "root": plan.config.plant.root,
                  "cpg": plan.config.controller.cpg}
    if opts.video and plan.trajectory_path is not None:
        from plant.video import render_gif

        rep["video"] = render_gif(plan.config, plan.trajectory_path, opts.video, backend=plan.gl)
    plan.cleanup()   # kept when a role failed: its stderr log is there
    return rep
