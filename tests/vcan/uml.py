"""Run vcan0 scenarios on a real SocketCAN: the host's own vcan0, or a user-mode Linux guest.

The host kernel of the build machines has no CAN, so the scenarios (scripts that start several OS
processes talking over vcan0 and write one JSON file of what they observed) run either
- natively, when /sys/class/net/vcan0 exists (a developer's Linux after `modprobe vcan` and
  `ip link add dev vcan0 type vcan && ip link set up vcan0`), or
- inside Debian's user-mode kernel (`linux.uml`, package user-mode-linux): hostfs makes this
  machine's files the guest's root, so the project's venv runs unchanged inside; a generated init
  script loads the CAN modules (insmod, package kmod), creates vcan0 (ip, package iproute2), runs
  every scenario one after the other in the same boot (about 3 s), writes each one's exit code,
  stdout and stderr beside its JSON in a host directory, and powers off.
`backend_or_reason()` says which one applies, or which Debian package is missing.

The guest's console goes to a file (`console.log`); `ScenarioResult.explain()` adds its tail to
assertion messages. The guest runs in its own process group under a hard timeout; the group is
SIGKILLed afterwards whatever happened, and `GuestRun.leftover_pids` lists any host process of it
still alive (tests assert it is empty).

Debian's UML 6.1 keeps only 832 bytes of FPU state per guest thread and the host kernel refuses
to restore a shorter XSAVE area than its own (AVX-512/PKU/AMX hosts): init dies at once with
"ptrace set fp regs failed, errno = 14". `build_xstate_shim` compiles xstate_shim.c (see there)
with the host C compiler; it is LD_PRELOADed into linux.uml, and harmless where not needed.
Timing inside the guest is not host timing (every guest system call is a ptrace round trip):
the scenarios check correctness only.
"""
from __future__ import annotations

import json
import os
import shlex
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

CHANNEL = "vcan0"
UML_BINARY = "linux.uml"
UML_MODULES_ROOT = Path("/usr/lib/uml/modules")
CAN_MODULES = (  # load order matters: each needs the ones before it
    "kernel/net/can/can.ko",
    "kernel/net/can/can-raw.ko",
    "kernel/drivers/net/can/dev/can-dev.ko",
    "kernel/drivers/net/can/vcan.ko",
)
SHIM_SOURCE = Path(__file__).with_name("xstate_shim.c")
FP_REGS_FAILURE = "ptrace set fp regs failed"
PATH = "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"


@dataclass(frozen=True)
class Scenario:
    """One scenario: `argv` is run with `--channel CH --out FILE.json --workdir DIR` appended."""

    name: str
    argv: tuple[str, ...]
    timeout_s: float = 90.0


@dataclass
class ScenarioResult:
    """What one scenario left behind; `result` is its JSON (None if it wrote none)."""

    name: str
    returncode: int | None  # None: it never finished (guest died or timed out first)
    result: dict | None
    stdout: str
    stderr: str
    log_path: Path | None = None  # guest console (UML) or None (native)
    backend: str = "native"

    def explain(self, tail_lines: int = 40) -> str:
        """Everything needed to diagnose a failure from a CI log."""
        parts = [f"scenario {self.name!r} on {self.backend}: exit code {self.returncode}"]
        if self.stderr.strip():
            parts.append("stderr (tail):\n" + tail(self.stderr, tail_lines))
        if self.stdout.strip():
            parts.append("stdout (tail):\n" + tail(self.stdout, tail_lines // 2))
        if self.log_path is not None:
            text = self.log_path.read_text(errors="replace") if self.log_path.exists() else "(no console file)"
            parts.append(f"guest console {self.log_path} (tail):\n" + tail(text, tail_lines))
        return "\n".join(parts)


@dataclass
class GuestRun:
    """Outcome of one run of a list of scenarios."""

    backend: str                      # "native" or "uml"
    results: dict[str, ScenarioResult]
    console: Path | None = None
    returncode: int | None = None     # linux.uml's exit code; None if it had to be killed
    timed_out: bool = False
    leftover_pids: list[int] = field(default_factory=list)
    init_failure: str | None = None   # the init script's own failure (module load, vcan0 setup)


def tail(text: str, lines: int) -> str:
    return "\n".join(text.splitlines()[-lines:])


def native_vcan(channel: str = CHANNEL) -> bool:
    return Path("/sys/class/net", channel).exists()


def uml_modules_dir() -> Path | None:
    """The module tree of the installed UML kernel that has vcan.ko, if any."""
    if not UML_MODULES_ROOT.is_dir():
        return None
    for d in sorted(UML_MODULES_ROOT.iterdir(), reverse=True):
        if all((d / m).is_file() for m in CAN_MODULES):
            return d
    return None


def missing_for_uml() -> list[str]:
    """Debian packages the user-mode path still needs (empty: it can run)."""
    missing = []
    if shutil.which(UML_BINARY) is None or uml_modules_dir() is None:
        missing.append(f"user-mode-linux ({UML_BINARY} and CAN modules under {UML_MODULES_ROOT})")
    if shutil.which("insmod", path=PATH) is None:
        missing.append("kmod (insmod)")
    if shutil.which("ip", path=PATH) is None:
        missing.append("iproute2 (ip)")
    return missing


def backend_or_reason(channel: str = CHANNEL) -> tuple[str | None, str]:
    """("native" | "uml", why) when a vcan0 can be had, else (None, what is missing)."""
    if native_vcan(channel):
        return "native", f"host has {channel}"
    missing = missing_for_uml()
    if not missing:
        return "uml", f"no host {channel}: user-mode kernel"
    return None, (f"no {channel} on this host and the user-mode kernel path needs Debian package(s): "
                  + ", ".join(missing) + "; or create a native vcan0 (docs/vcan.md)")


def build_xstate_shim(out_dir: Path) -> tuple[Path | None, str]:
    """Compile xstate_shim.c into out_dir: (path, "") or (None, why not)."""
    cc = shutil.which("cc") or shutil.which("gcc")
    if cc is None:
        return None, "no C compiler (Debian packages gcc, libc6-dev)"
    out = out_dir / "xstate_shim.so"
    r = subprocess.run([cc, "-O2", "-shared", "-fPIC", "-o", str(out), str(SHIM_SOURCE), "-ldl"],
                       capture_output=True, text=True, timeout=60)
    if r.returncode != 0:
        return None, f"{cc} failed on {SHIM_SOURCE.name} (Debian package libc6-dev missing?): {tail(r.stderr, 5)}"
    return out, ""


def scenario_command(s: Scenario, channel: str, workdir: Path) -> list[str]:
    return [*s.argv, "--channel", channel, "--out", str(workdir / f"{s.name}.json"), "--workdir", str(workdir / s.name)]


def guest_env() -> dict[str, str]:
    """Environment of the scenarios inside the guest (scratch space on the guest's own tmpfs)."""
    return {
        "PATH": f"{Path(sys.executable).parent}:{PATH}",
        "HOME": "/dev/shm/home",
        "TMPDIR": "/dev/shm/tmp",
        "PYTHONDONTWRITEBYTECODE": "1",
        "PYTHONUNBUFFERED": "1",
        "LANG": "C.UTF-8",
    }


def init_script(scenarios: list[Scenario], workdir: Path, modules_dir: Path, cwd: Path,
                channel: str = CHANNEL) -> str:
    """The guest's PID 1: mount, load CAN, create the channel, run each scenario, power off.

    / is the HOST's file system (hostfs): the script writes only into `workdir`; scratch space
    (HOME, TMPDIR, /dev/shm) is a tmpfs of the guest.
    """
    q = shlex.quote
    w = q(str(workdir))
    lines = [
        "#!/bin/sh",
        "# Generated by tests/vcan/uml.py; runs as PID 1 of a user-mode Linux guest.",
        f"export PATH={q(PATH)}",
        f"W={w}",
        'say() { echo "vcan-init: [$(cut -d" " -f1 /proc/uptime 2>/dev/null)] $*"; }',
        'fail() { say "FAILED: $*"; echo "$*" > "$W/init.failed"; sync; poweroff -f; }',
        "mount -t proc proc /proc || fail 'mount proc'",
        "mount -t sysfs sys /sys || fail 'mount sysfs'",
        # /dev must be the guest's devtmpfs before anything is created under it (else it is the host's /dev)
        "grep -q ' /dev devtmpfs ' /proc/mounts || mount -t devtmpfs devtmpfs /dev || fail 'mount devtmpfs'",
        "mkdir -p /dev/shm && mount -t tmpfs -o size=256m tmpfs /dev/shm || fail 'mount tmpfs /dev/shm'",
        "mkdir -p /dev/shm/tmp /dev/shm/home",
    ]
    for k, v in guest_env().items():
        lines.append(f"export {k}={q(v)}")
    for m in CAN_MODULES:
        lines.append(f"insmod {q(str(modules_dir / m))} || fail {q('insmod ' + m)}")
    lines += [
        "ip link set lo up || fail 'ip link set lo up'",
        f"ip link add dev {q(channel)} type vcan || fail 'ip link add {channel}'",
        f"ip link set up {q(channel)} || fail 'ip link set up {channel}'",
        f"say \"$(uname -r): {channel} up\"",
        f"cd {q(str(cwd))} || fail 'cd {cwd}'",
        'echo ready > "$W/init.ready"',
    ]
    for s in scenarios:
        n = q(s.name)
        cmd = " ".join(q(a) for a in scenario_command(s, channel, workdir))
        lines += [
            f"say 'scenario {s.name}: start'",
            f"mkdir -p \"$W\"/{n}",
            f"timeout -k 5 {int(s.timeout_s)} {cmd} > \"$W\"/{n}.stdout 2> \"$W\"/{n}.stderr",
            f"rc=$?; echo $rc > \"$W\"/{n}.rc; say \"scenario {s.name}: exit $rc\"",
        ]
    lines += ['echo done > "$W/init.done"', "sync", "say 'power off'", "poweroff -f", ""]
    return "\n".join(lines)


def collect(scenarios: list[Scenario], workdir: Path, backend: str, console: Path | None) -> dict[str, ScenarioResult]:
    out = {}
    for s in scenarios:
        def read(suffix: str, s: Scenario = s) -> str:
            p = workdir / f"{s.name}{suffix}"
            return p.read_text(errors="replace") if p.exists() else ""
        rc_text = read(".rc").strip()
        result_text = read(".json")
        try:
            result = json.loads(result_text) if result_text else None
        except json.JSONDecodeError:
            result = None
        out[s.name] = ScenarioResult(s.name, int(rc_text) if rc_text else None, result,
                                     read(".stdout"), read(".stderr"), console, backend)
    return out


def group_members(pgid: int) -> list[int]:
    """Live (non-zombie) processes of a process group, read from /proc."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if fields[0] != "Z" and int(fields[2]) == pgid:
            pids.append(int(d.name))
    return pids


def kill_group(pgid: int, grace_s: float = 3.0) -> list[int]:
    """SIGKILL a process group, wait for it to go; return the PIDs that are still alive."""
    try:
        os.killpg(pgid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    deadline = time.monotonic() + grace_s
    while (alive := group_members(pgid)) and time.monotonic() < deadline:
        time.sleep(0.05)
    return alive


def run_native(scenarios: list[Scenario], workdir: Path, channel: str = CHANNEL, cwd: Path | None = None) -> GuestRun:
    """Run each scenario as a host process group on the host's own channel."""
    leftovers: list[int] = []
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    for s in scenarios:
        (workdir / s.name).mkdir(parents=True, exist_ok=True)
        with open(workdir / f"{s.name}.stdout", "w") as so, open(workdir / f"{s.name}.stderr", "w") as se:
            p = subprocess.Popen(scenario_command(s, channel, workdir), stdin=subprocess.DEVNULL, stdout=so,
                                 stderr=se, cwd=cwd, env=env, start_new_session=True)
            try:
                rc = p.wait(timeout=s.timeout_s)
                (workdir / f"{s.name}.rc").write_text(f"{rc}\n")
            except subprocess.TimeoutExpired:
                pass
            finally:
                leftovers += kill_group(p.pid)
                p.wait()
    return GuestRun("native", collect(scenarios, workdir, "native", None), leftover_pids=leftovers)


def run_uml(scenarios: list[Scenario], workdir: Path, *, cwd: Path, mem: str = "1G",
            boot_timeout_s: float = 60.0, hard_timeout_s: float | None = None, shim: Path | None = None,
            channel: str = CHANNEL) -> GuestRun:
    """Boot the user-mode kernel once and run all scenarios in it; hard timeout, then kill all.

    The hard timeout is `hard_timeout_s`, by default the boot allowance plus every scenario's own.
    """
    modules_dir = uml_modules_dir()
    if modules_dir is None:
        raise RuntimeError(f"no UML module tree with {CAN_MODULES[-1]} under {UML_MODULES_ROOT}")
    workdir.mkdir(parents=True, exist_ok=True)
    init = workdir / "init.sh"
    init.write_text(init_script(scenarios, workdir, modules_dir, cwd, channel))
    init.chmod(0o755)
    console = workdir / "console.log"
    uml_dir = workdir / "uml"  # UML's mconsole/pid dir, instead of ~/.uml (left behind on a kill)
    uml_dir.mkdir(exist_ok=True)
    argv = [shutil.which(UML_BINARY) or UML_BINARY, f"mem={mem}", "rootfstype=hostfs", "rootflags=/", "rw",
            f"init={init}", "con=null", "con0=fd:0,fd:1", f"uml_dir={uml_dir}/"]
    env = {"PATH": PATH, "HOME": str(workdir), "TMPDIR": str(workdir)}
    if shim is not None:
        env["LD_PRELOAD"] = str(shim)
    timeout_s = hard_timeout_s if hard_timeout_s is not None else boot_timeout_s + sum(s.timeout_s + 5 for s in scenarios)
    timed_out = False
    rc: int | None = None
    with open(console, "wb") as log:
        # stdin is /dev/null (no TTY in CI); the console is fd 1 only.
        p = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT,
                             env=env, start_new_session=True)
        try:
            rc = p.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            timed_out = True
        finally:
            leftovers = kill_group(p.pid)
            p.wait()
    failed = workdir / "init.failed"
    init_failure = failed.read_text().strip() if failed.exists() else None
    if init_failure is None and not (workdir / "init.ready").exists():
        text = console.read_text(errors="replace")
        init_failure = ("guest could not run its init: " + FP_REGS_FAILURE) if FP_REGS_FAILURE in text \
            else "guest never reached the scenarios"
    return GuestRun("uml", collect(scenarios, workdir, "uml", console), console, None if timed_out else rc,
                    timed_out, leftovers, init_failure)
