"""`redbot-hil run`: supervisor, plant and controller as three OS processes on the bus, then the report.

    RunOptions(...)                          what the user asked for (see redbot_hil/run_cli.py)
    prepare(opts) -> Plan                    validate everything that can be checked before a process starts
                                             (UsageError / ConfigError -> exit code 2); pick free ports
    Loop(plan)                               the three role processes (context manager: ends every one)
        .start(role) -> ready_ns             start `python -m <role>`, wait for its `READY <role>` line
        .kill(role, sig=SIGKILL)             e.g. kill -9 the plant (fault tests)
        .stop(role) -> exit code             SIGTERM, SIGKILL after the grace period
        .close()                             stop all (plant, controller, then supervisor), never leaves one
        .report() -> dict                    the supervisor's JSON report (after it stopped) + the roles' own lines
    run(opts) -> dict                        the whole thing: start, run S seconds, stop, report

Topology (Zenoh): each role listens on its own free port tcp/127.0.0.1:P_role and connects to the
other two (peer mode, multicast scouting off: common/config.py defaults). Start order supervisor ->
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
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from common.clock import NS_PER_S, now_ns
from common.config import Config, load_config, parse_override

ROLES = ("supervisor", "plant", "controller")
TRANSPORTS = ("zenoh", "can")
MODES = ("realtime", "lockstep")
READY_TIMEOUT_S = 60.0       # start-up includes MuJoCo and numba imports on a loaded 2-core host
STOP_GRACE_S = 5.0           # SIGTERM -> SIGKILL (roles promise to stop within 1 s)
LOCKSTEP_MARGIN_S = 120.0    # a lock-step controller ends by itself after S s of plant time; wait this long


class RoleError(RuntimeError):
    """A role died or did not become ready; the message carries its stderr tail."""


def _usage(msg: str) -> Exception:
    from redbot_hil.cli import UsageError

    return UsageError(msg)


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
    config: Config
    ports: dict[str, int]
    workdir: Path
    report_path: Path
    trajectory_path: Path | None
    gl: str | None = None                 # offscreen GL backend for --video

    def cleanup(self) -> None:
        """Remove the work directory (stderr logs, the report file, the trajectory)."""
        shutil.rmtree(self.workdir, ignore_errors=True)

    def command(self, role: str) -> list[str]:
        """argv of one role: `python -m <role>` with the shared flags and its own."""
        o, cfg = self.opts, self.config
        argv = [sys.executable, "-m", role]
        if o.config:
            argv += ["--config", o.config]
        for ov in o.overrides:
            argv += ["-o", ov]
        argv += ["--transport", cfg.transport.kind, "--mode", cfg.mode]
        if cfg.transport.kind == "zenoh":
            argv += ["--listen", f"tcp/127.0.0.1:{self.ports[role]}"]
            for other in ROLES:
                if other != role:
                    argv += ["--connect", f"tcp/127.0.0.1:{self.ports[other]}"]
        if role == "supervisor":
            argv += ["--report", str(self.report_path)]
            if o.plot:
                argv += ["--plot", o.plot]
            if o.baseline:
                argv += ["--baseline"]
        elif role == "plant":
            if o.plant:
                argv += ["--plant", o.plant]
            if o.root:
                argv += ["--root", o.root]
            if self.trajectory_path is not None:
                argv += ["--trajectory", str(self.trajectory_path)]
            if cfg.controller.cpg == "matsuoka":
                argv += ["--ankles"]
        elif role == "controller":
            if o.params:
                argv += ["--params", o.params]
            argv += ["--cpg", cfg.controller.cpg]
            if o.root:   # the seed B servo map's hip offset depends on the root (controller/matsuoka/source.py)
                argv += ["-o", f'plant.root="{o.root}"']
            if cfg.mode == "lockstep":
                argv += ["--seconds", repr(float(o.seconds))]
        return argv + list(o.extra.get(role, ()))


def port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            return False
    return True


def free_ports(n: int) -> list[int]:
    """n distinct TCP ports on 127.0.0.1 that were free a moment ago (chosen by the kernel)."""
    socks, ports = [], []
    try:
        for _ in range(n):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
            ports.append(s.getsockname()[1])
    finally:
        for s in socks:
            s.close()
    return ports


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


def prepare(opts: RunOptions) -> Plan:
    """Check the request (one clear UsageError/ConfigError each) and plan ports and files."""
    if not (isinstance(opts.seconds, (int, float)) and math.isfinite(opts.seconds) and opts.seconds > 0):
        raise _usage(f"--seconds {opts.seconds!r}: must be a number > 0")
    if opts.transport is not None and opts.transport not in TRANSPORTS:
        raise _usage(f"--transport {opts.transport!r}: allowed: {', '.join(TRANSPORTS)}")
    if opts.mode is not None and opts.mode not in MODES:
        raise _usage(f"--mode {opts.mode!r}: allowed: {', '.join(MODES)}")
    overrides: dict = {}
    for text in opts.overrides:
        k, v = parse_override(text)
        overrides[k] = v
    if opts.transport:
        overrides["transport.kind"] = opts.transport
    if opts.mode:
        overrides["mode"] = opts.mode
    if opts.plant is not None:
        kind, sep, path = opts.plant.partition(":")
        if opts.plant == "mujoco":
            overrides["plant.kind"] = "mujoco"
        elif kind == "fmu" and sep and path:
            if not Path(path).is_file():
                raise _usage(f"--plant fmu:{path}: file {path!r} does not exist")
            overrides["plant.kind"], overrides["plant.fmu_path"] = "fmu", path
        else:
            raise _usage(f"--plant {opts.plant!r}: allowed: mujoco, fmu:PATH")
    if opts.root is not None:
        if opts.root not in ("boom", "planar"):
            raise _usage(f"--root {opts.root!r}: allowed: boom, planar")
        overrides["plant.root"] = opts.root
    if opts.cpg is not None:
        if opts.cpg not in ("ifa", "matsuoka"):
            raise _usage(f"--cpg {opts.cpg!r}: allowed: ifa, matsuoka")
        overrides["controller.cpg"] = opts.cpg
    cfg = load_config(opts.config, overrides)          # ConfigError names the key
    if cfg.controller.cpg == "matsuoka" and opts.params is not None:
        raise _usage(f"--params {opts.params!r}: an IFA parameter file; --cpg matsuoka trains its own CMACs")
    if opts.params is not None:
        if not Path(opts.params).is_file():
            raise _usage(f"--params {opts.params!r}: file does not exist")
        from controller.spiking.params import ParamsError, load_params

        try:
            load_params(opts.params)
        except ParamsError as e:
            raise _usage(f"--params {opts.params!r}: {e}") from None
    if opts.plot is not None:
        try:
            Path(opts.plot).mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise _usage(f"--plot {opts.plot!r}: cannot create the directory ({e.strerror})") from None
    if opts.viewer:
        if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
            raise _usage("--viewer: no display here (DISPLAY and WAYLAND_DISPLAY are unset); "
                         "use --video FILE.gif to render offscreen")
        raise _usage("--viewer: the plant process has no viewer window yet; use --video FILE.gif")
    trajectory = gl = None
    if opts.video is not None:
        if not opts.video.lower().endswith(".gif"):
            raise _usage(f"--video {opts.video!r}: only .gif can be written here (no ffmpeg); name it FILE.gif")
        if not Path(opts.video).resolve().parent.is_dir():
            raise _usage(f"--video {opts.video!r}: directory does not exist")
        gl = gl_backend()
        if gl is None:
            raise _usage("--video: no offscreen GL backend (EGL or OSMesa) works on this host")
    if cfg.transport.kind == "can":
        c = cfg.transport.can
        if c.interface == "virtual":
            raise _usage("--transport can: python-can's 'virtual' interface is in-process only; "
                         "separate processes need transport.can.interface = socketcan")
        if not Path(f"/sys/class/net/{c.channel}").exists():
            raise _usage(f"--transport can: CAN channel {c.channel!r} does not exist on this host "
                         f"(no vcan/can interface; see docs/vcan.md)")
    if opts.ports is not None:
        if len(set(opts.ports)) != 3:
            raise _usage(f"--ports {opts.ports}: need three different ports (supervisor, plant, controller)")
        for p in opts.ports:
            if not 1 <= p <= 65535:
                raise _usage(f"--ports: {p} is not a TCP port (1..65535)")
            if not port_free(p):
                raise _usage(f"--ports: port {p} on 127.0.0.1 is in use")
        ports = list(opts.ports)
    else:
        ports = free_ports(3)
    if not (math.isfinite(opts.ready_timeout_s) and opts.ready_timeout_s > 0):
        raise _usage(f"ready timeout {opts.ready_timeout_s!r}: must be > 0")
    workdir = Path(tempfile.mkdtemp(prefix="redbot-run-"))
    if opts.video is not None:
        trajectory = workdir / "trajectory.npz"
    if opts.trajectory is not None:
        if not Path(opts.trajectory).resolve().parent.is_dir():
            shutil.rmtree(workdir, ignore_errors=True)
            raise _usage(f"--trajectory {opts.trajectory!r}: directory does not exist")
        trajectory = Path(opts.trajectory).resolve()
    return Plan(opts, cfg, dict(zip(ROLES, ports)), workdir, workdir / "supervisor_report.json", trajectory, gl)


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
                    raise _usage(f"{self.role}: {line or 'exit code 2'}")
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

    def json_lines(self) -> list[dict]:
        out = []
        for ln in self.lines:
            if ln.startswith("{"):
                try:
                    out.append(json.loads(ln))
                except ValueError:
                    pass
        return out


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

    def report(self) -> dict:
        """The supervisor's report (read after it stopped) plus what each role said about itself."""
        try:
            rep = json.loads(self.plan.report_path.read_text())
        except (OSError, ValueError) as e:
            sup = self.procs.get("supervisor")
            raise RoleError(f"supervisor wrote no report ({e}): {sup.stderr_tail() if sup else ''}") from None
        roles = {}
        for role in ROLES:
            p = self.procs.get(role)
            if p is None:
                continue
            own = None
            if role == "controller":
                js = p.json_lines()
                own = js[-1] if js else None
            elif role == "plant":
                text = p.stderr_path.read_text(errors="replace") if p.stderr_path.exists() else ""
                for ln in reversed(text.splitlines()):
                    if ln.startswith("plant: stopped "):
                        try:
                            own = json.loads(ln[len("plant: stopped "):])
                        except ValueError:
                            pass
                        break
            roles[role] = {"pid": p.pid, "exit_codes": self.exit_codes[role], "report": own}
        rep["roles"] = roles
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
