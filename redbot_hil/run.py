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
    run(opts, stop=event) -> dict            the whole thing: start, run S seconds, stop, report; `stop` set
                                             (Ctrl-C, SIGTERM) ends it early with the partial report and
                                             report["interrupted"] = {"after_s", "during"}
    endpoints(plan), settings(plan)          where the roles listen; what the run ran (the report's "run")

Every role reads one config file (workdir/run.toml) and writes its report to workdir/<role>.json.
While the roles run, the same config goes to the run file (RUN_DIR/.redbot-run.toml, common.roleargs.RUN_FILE)
with a first line naming run's pid: bus tools started there (set, dump, record, ...) load it as their config
and so connect to the three roles; it is removed at the end (a tool ignores a run file whose run has ended).
Topology (Zenoh): the config's transport.zenoh.peers gives each role its own free port
tcp/127.0.0.1:P_role, which it listens on, and the other two, which it connects to (peer mode,
multicast scouting off: common/config.py defaults). Start order supervisor ->
plant -> controller, each after the previous one's READY, so the supervisor sees the loop from its
first command. Stop order plant -> controller -> supervisor: the plant goes first so that
stopping the controller does not trip its watchdog; the supervisor last, so it saw everything.

Every child gets PR_SET_PDEATHSIG (SIGTERM) so that even a kill -9 of `run` ends the roles, and its own
process group, so that a terminal's Ctrl-C reaches `run` alone, which then stops the roles in order.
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
from common.roleargs import RUN_FILE, live_run_file, run_file_header

ROLES = ("supervisor", "plant", "controller")
MODES = ("realtime", "lockstep")
READY_TIMEOUT_S = 60.0       # start-up includes MuJoCo and numba imports on a loaded 2-core host
STOP_GRACE_S = 5.0           # SIGTERM -> SIGKILL (roles promise to stop within 1 s)
REPORT_GRACE_S = 15.0        # ... the supervisor longer: its report is the run's result (a loaded host is slow)
LOCKSTEP_MARGIN_S = 120.0    # a lock-step controller ends by itself after S s of plant time; wait this long more
LOCKSTEP_SLOWDOWN = 5.0      # plus this many times S: lock step on a slow host runs slower than real time (3x in
                             # the user-mode kernel of tests/vcan)


class RoleError(RuntimeError):
    """A role died or did not become ready; the message carries its stderr tail."""


class Interrupted(Exception):
    """The run's stop event was set (Ctrl-C, SIGTERM) while the roles started or ran."""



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
    run_dir: str | None = None            # write the run file there while the roles run (None: no run file)
    pushes: list[str] = field(default_factory=list)     # IMPULSE_NS@TIME_S each (plant.disturbances.parse_push)
    slope_deg: float | None = None        # ground slope, uphill along +x
    friction: float | None = None         # ground sliding friction
    faults: list[str] = field(default_factory=list)     # [cmd:|fb:]KIND=VALUE each (bus.faults.parse_fault)


@dataclass
class Plan:
    opts: RunOptions
    config: Config                        # composed once; every role reads it from config_path
    ports: dict[str, int]
    workdir: Path
    config_path: Path
    trajectory_path: Path | None
    gl: str | None = None                 # offscreen GL backend for --video
    run_file: Path | None = None          # RUN_DIR/.redbot-run.toml, written once every role is READY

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
            argv += ["--json"]   # not its table: run prints the report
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
    from controller.cli import check_params_key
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
    overrides.update(_world_overrides(opts))
    cfg = load_config(opts.config, overrides)          # ConfigError names the key
    implied = dict(CPGS.entry(cfg.controller.cpg).implies)
    if implied:
        cfg = load_config(opts.config, {**overrides, **implied})
    check_params_key(cfg)
    TRANSPORTS.preflight(cfg.transport.kind, cfg)
    PLANTS.preflight(cfg.plant.kind, cfg)
    CPGS.preflight(cfg.controller.cpg, cfg)
    return cfg


def _world_overrides(opts: RunOptions) -> dict:
    """--push, --slope-deg, --friction and --fault as config overrides; one UsageError naming the flag each."""
    from bus.faults import merge_faults
    from common.config import FRICTION_RANGE, SLOPE_MAX_DEG
    from plant.disturbances import parse_push

    out: dict = {}
    if opts.pushes:
        pushes = [parse_push(text) for text in opts.pushes]
        for text, (t, _) in zip(opts.pushes, pushes):
            if t >= opts.seconds:
                raise UsageError(f"--push {text!r}: at {t:g} s, but the run ends at {opts.seconds:g} s")
        out["plant.pushes"] = [list(p) for p in pushes]
    for flag, value, (low, high), key, unit in (
            ("--slope-deg", opts.slope_deg, (-SLOPE_MAX_DEG, SLOPE_MAX_DEG), "plant.slope_deg", " deg"),
            ("--friction", opts.friction, FRICTION_RANGE, "plant.friction", "")):
        if value is None:
            continue
        if not (isinstance(value, (int, float)) and math.isfinite(value) and low <= value <= high):
            raise UsageError(f"{flag} {value!r}: the model takes {low:g}..{high:g}{unit}")
        out[key] = float(value)
    out.update(merge_faults(opts.faults))
    return out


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
    run_file = _check_run_dir(opts.run_dir)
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
    return Plan(opts, cfg, ports_by_role, workdir, config_path, trajectory, gl, run_file)


def _check_run_dir(run_dir: str | None) -> Path | None:
    """The run file to write; refused while another run that uses the same directory runs."""
    if run_dir is None:
        return None
    other = live_run_file(run_dir)
    if other is not None:
        raise UsageError(f"--run-dir {run_dir!r}: another `redbot-hil run` is running there ({other}); "
                         f"stop it or give another --run-dir")
    try:
        Path(run_dir).mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UsageError(f"--run-dir {run_dir!r}: cannot create the directory ({e.strerror})") from None
    return Path(run_dir) / RUN_FILE


def endpoints(plan: Plan) -> dict[str, str]:
    """Where each role listens (Zenoh), or the CAN channel they share."""
    t = plan.config.transport
    if t.kind == "zenoh":
        return dict(t.zenoh.peers)
    if t.kind == "can":
        return {"can": f"{t.can.channel} ({t.can.interface})"}
    return {t.kind: "(see the config)"}


def _gait(cfg: Config) -> str:
    """The gait in words: the parameter file's target (ifa) or the seed B model (matsuoka)."""
    if cfg.controller.cpg != "ifa":
        return f"{cfg.controller.cpg} CPG (controller.cpgs)"
    from controller.spiking.params import bundled_params_path

    path = cfg.controller.params or bundled_params_path()
    try:
        target = json.loads(Path(path).read_text()).get("target") or {}
    except (OSError, ValueError):
        target = {}
    words = [f"{target['frequency_hz']:g} Hz" if "frequency_hz" in target else None,
             f"knee lag {target['phase_deg']:g} deg" if "phase_deg" in target else None,
             f"{target['profile']} joint profile" if target.get("profile") else None]
    return ", ".join(w for w in words if w) or "as its parameter file says"


def settings(plan: Plan) -> dict:
    """What the run ran: the report's "run" section (print_table shows it under the verdict)."""
    cfg, o = plan.config, plan.opts
    return {"seconds": o.seconds, "mode": cfg.mode, "transport": cfg.transport.kind, "endpoints": endpoints(plan),
            "plant": o.plant or cfg.plant.kind, "root": cfg.plant.root, "cpg": cfg.controller.cpg,
            "params": cfg.controller.params, "gait": _gait(cfg), "robot_id": cfg.robot_id,
            "tick_hz": cfg.controller.tick_hz, "command_hz": cfg.controller.command_hz,
            "run_file": None if plan.run_file is None else os.path.join(o.run_dir, RUN_FILE)}


def _die_with_parent() -> None:
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)   # PR_SET_PDEATHSIG
    except OSError:
        pass
    os.setpgrp()   # a terminal's Ctrl-C goes to `run`, which stops the roles in order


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

    def wait_ready(self, timeout_s: float, stop: threading.Event | None = None) -> int:
        deadline = time.monotonic() + timeout_s
        while not self.ready.wait(0.05):
            if stop is not None and stop.is_set():
                raise Interrupted(self.role)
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

    def start(self, role: str, timeout_s: float | None = None, stop: threading.Event | None = None) -> int:
        """Start one role (again, after a kill) and wait for READY; returns the READY arrival on common.clock.
        Raises Interrupted when `stop` is set meanwhile."""
        old = self.procs.get(role)
        if old is not None and old.alive():
            raise RuntimeError(f"{role} is already running (pid {old.pid})")
        p = RoleProcess(role, self.plan.command(role), self.plan.workdir, len(self.history))
        self.procs[role] = p
        self.history.append(p)
        return p.wait_ready(self.plan.opts.ready_timeout_s if timeout_s is None else timeout_s, stop)

    def start_all(self, stop: threading.Event | None = None, progress=None) -> None:
        for role in ROLES:
            if progress is not None:
                progress("start", role=role)
            self.start(role, stop=stop)

    def check_alive(self, roles=ROLES) -> None:
        for role in roles:
            p = self.procs.get(role)
            if p is not None and not p.alive():
                raise RoleError(f"{role} died during the run (exit code {p.proc.returncode}): {p.stderr_tail()}")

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
                self.stop(role, REPORT_GRACE_S if role == "supervisor" else STOP_GRACE_S)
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


def _write_run_file(plan: Plan) -> None:
    if plan.run_file is not None:
        plan.run_file.write_text(run_file_header(os.getpid()) + plan.config_path.read_text())


def _remove_run_file(plan: Plan) -> None:
    if plan.run_file is not None:
        try:
            if plan.run_file.read_text().startswith(run_file_header(os.getpid())):
                plan.run_file.unlink()
        except OSError:
            pass


def _run_roles(loop: Loop, opts: RunOptions, stop: threading.Event, progress, announce) -> int:
    """Start the roles, write the run file, announce, run the asked length; returns when the roles started."""
    plan = loop.plan
    loop.start_all(stop, progress)
    _write_run_file(plan)
    if announce is not None:
        announce(plan)
    started = now_ns()
    if plan.config.mode == "lockstep":
        limit = LOCKSTEP_SLOWDOWN * opts.seconds + LOCKSTEP_MARGIN_S
        while loop.wait_exit("controller", 0.2) is None:
            elapsed = (now_ns() - started) / NS_PER_S
            if stop.is_set():
                raise Interrupted(started)
            if elapsed > limit:
                raise RoleError(f"lock-step controller did not finish {opts.seconds:g} s of plant time "
                                f"within {limit:g} s of wall time")
            loop.check_alive(("supervisor", "plant"))
            if progress is not None:
                progress("running", elapsed_s=elapsed)
        loop.exit_codes["controller"].append(loop.procs["controller"].proc.returncode)
    else:
        end = started + int(opts.seconds * NS_PER_S)
        while (t := now_ns()) < end:
            loop.check_alive()
            if progress is not None:
                progress("running", elapsed_s=(t - started) / NS_PER_S, total_s=opts.seconds)
            if stop.wait(min(0.2, (end - t) / NS_PER_S)):
                raise Interrupted(started)
    return started


def run(opts: RunOptions, plan: Plan | None = None, progress=None, stop: threading.Event | None = None,
        announce=None) -> dict:
    """Start the roles, run opts.seconds (real time: wall clock; lock step: plant time), stop, report.
    `progress(stage, role=, elapsed_s=, total_s=)`: called with "start", "running", "stopping" (a display);
    `announce(plan)`: called once every role is READY and the run file is written.
    `stop` set meanwhile: the roles are stopped and the partial report has "interrupted"."""
    from supervisor.closedloop import summarize
    from supervisor.report import fell_at_s

    plan = plan or prepare(opts)
    stop = stop or threading.Event()
    t0, started, interrupted = now_ns(), None, False
    try:
        with Loop(plan) as loop:
            try:
                started = _run_roles(loop, opts, stop, progress, announce)
            except Interrupted as e:
                interrupted = True
                started = e.args[0] if e.args and isinstance(e.args[0], int) else None
            stopped = now_ns()
            _remove_run_file(plan)
            if progress is not None:
                progress("stopping")
            loop.close()
            if opts.trajectory is not None and not interrupted and not plan.trajectory_path.exists():
                raise RoleError(f"--trajectory {opts.trajectory}: the plant wrote none (its exit codes "
                                f"{loop.exit_codes['plant']}; its log: {plan.workdir})")
            try:
                rep = loop.report()
            except RoleError:
                if not interrupted:
                    raise
                rep = {}
    finally:
        _remove_run_file(plan)
    if interrupted:
        rep["interrupted"] = {"after_s": (stopped - (started or t0)) / NS_PER_S,
                              "during": "start-up" if started is None else "the run"}
    rep["run"] = settings(plan)
    rep["endpoints"] = endpoints(plan)
    rep["fell_at_s"] = fell_at_s(rep)
    rep.update(summarize(rep, plan.config.faults.model_dump(), rep["fell_at_s"]))
    if opts.video and plan.trajectory_path is not None and not interrupted:
        from plant.video import render_gif

        rep["video"] = render_gif(plan.config, plan.trajectory_path, opts.video, backend=plan.gl)
    plan.cleanup()   # kept when a role failed: its stderr log is there
    return rep
