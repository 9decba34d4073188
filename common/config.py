"""The one configuration model shared by every process (TOML file plus CLI overrides).

`load_config(path, overrides)` returns a validated `Config`; any bad value raises `ConfigError`
whose message names the key, the value and what is allowed, one line per problem.
SI units inside; microseconds and degrees only where a field name says so.
"""
from __future__ import annotations

import ipaddress
import math
import re
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from common import robot
from common.errors import ConfigError
from common.robot import ServoCalibration, with_defaults


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, validate_default=True)


ENDPOINT_PROTOCOLS = ("tcp", "udp", "tls", "quic", "unixsock-stream")
_LABEL = re.compile(r"^(?!-)[A-Za-z0-9-]{1,63}(?<!-)$")


def check_host(host: str) -> str:
    """`host` if it is an IPv4 or IPv6 address or an RFC 1123 host name, else ValueError saying so."""
    try:
        ipaddress.ip_address(host)
        return host
    except ValueError:
        pass
    labels = host.rstrip(".").split(".")
    if len(host) <= 253 and all(_LABEL.match(lb) for lb in labels) and not labels[-1].isdigit():
        return host
    raise ValueError(f"host {host!r} is not an IPv4 or IPv6 address or a host name")


def check_endpoint(ep: str) -> str:
    """`ep` if it is a Zenoh endpoint PROTO/HOST:PORT (HOST an address or host name, PORT 1..65535; IPv6 in
    brackets; unixsock-stream/PATH), else ValueError naming the part that is wrong and what is allowed."""
    proto, sep, rest = ep.partition("/")
    rest = re.split(r"[?#]", rest, maxsplit=1)[0]   # Zenoh's ?config and #metadata suffixes
    if not sep or proto not in ENDPOINT_PROTOCOLS or not rest:
        raise ValueError(f"endpoint {ep!r} must look like tcp/127.0.0.1:7447 "
                         f"(protocol one of {', '.join(ENDPOINT_PROTOCOLS)})")
    if proto == "unixsock-stream":
        return ep
    host, colon, port = rest.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    if not colon or not host:
        raise ValueError(f"endpoint {ep!r}: HOST:PORT expected after {proto}/, e.g. {proto}/127.0.0.1:7447")
    try:
        check_host(host)
    except ValueError as e:
        raise ValueError(f"endpoint {ep!r}: {e}") from None
    if not (port.isdigit() and 1 <= int(port) <= 65535):
        raise ValueError(f"endpoint {ep!r}: port {port!r} is not a port number 1..65535")
    return ep


def _default_servos() -> tuple[ServoCalibration, ...]:
    return with_defaults((), robot.FIVE_LINK_SERVOS)   # RedBot: hips and knees


class ZenohConfig(_Model):
    """Zenoh session settings. Defaults: peer on loopback, multicast scouting off."""

    mode: Literal["peer", "client", "router"] = "peer"
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    multicast_scouting: bool = False
    # Zenoh's low-latency unicast transport: about 2x lower one-way latency here, but no priority
    # lanes, every peer/router must set it too, and a stuck peer can block a sender indefinitely
    # (bus/transports/zenoh.py, docs/transports.md). Off by default.
    low_latency: bool = False
    # Path of a native Zenoh JSON5 config file for what this model does not cover (TLS
    # certificates, user/password authentication, the router's access control: deploy/certs.py
    # writes them). The keys above are applied on top of it. None: no file.
    zenoh_config: str | None = None
    # The endpoints of the roles of one run, by role (redbot-hil run writes them): a role named here
    # listens on its own and connects to all the others; any other process connects to all of them.
    peers: dict[str, str] = {}

    @field_validator("peers")
    @classmethod
    def _peer_endpoints(cls, v: dict[str, str]) -> dict[str, str]:
        cls._endpoints(tuple(v.values()))
        return v

    @field_validator("connect", "listen")
    @classmethod
    def _endpoints(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        for ep in v:
            check_endpoint(ep)
        return v


class CanConfig(_Model):
    """python-can settings: socketcan on vcan0/can0, or python-can's in-process 'virtual' bus."""

    interface: Literal["socketcan", "virtual"] = "socketcan"
    channel: str = "vcan0"


class TransportConfig(_Model):
    # a name of bus.transports.TRANSPORTS (checked there: the registry owns the names)
    kind: str = Field("zenoh", min_length=1)
    zenoh: ZenohConfig = ZenohConfig()
    can: CanConfig = CanConfig()


class ControllerConfig(_Model):
    tick_hz: float = Field(1000.0, gt=0.0, le=20000.0)
    command_hz: float = Field(50.0, gt=0.0, le=1000.0)
    params: str | None = None
    sched_fifo: bool = False
    # Which CPG drives the joints: a name of controller.cpgs.CPGS ("ifa" = seed A's spiking network, params
    # file, four servos; "matsuoka" = seed B's Matsuoka ring + CA-CMACs, which drives the ankles too).
    cpg: str = Field("ifa", min_length=1)
    # Feedback older than this (loop time since it arrived) is not given to the CPG: it runs open loop until
    # fresh feedback comes (counted as a fallback); the plant's watchdog still guards the servos.
    feedback_timeout_s: float = Field(0.1, gt=0.0, le=10.0)
    # Feedback of a CPG that has no parameter file of its own (seed B): reflexes, startup and kimura tables
    # (controller.feedback, controller.matsuoka.source.KIMURA); an IFA network's own come with its file.
    feedback: dict = {}
    # Lock step: resend a command whose feedback has not come in this long (wall clock).
    lockstep_resend_s: float = Field(1.0, gt=0.0, le=60.0)
    # Real time: send every command's frames this many times, back to back (a lossy bus: the plant takes the
    # first complete copy, counts the others `repeat`). Lock step sends once (it resends on a timeout instead).
    command_repeat: int = Field(1, ge=1, le=4)

    @model_validator(mode="after")
    def _command_divides_tick(self) -> "ControllerConfig":
        ratio = self.tick_hz / self.command_hz
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(f"tick_hz ({self.tick_hz}) must be a whole multiple of command_hz ({self.command_hz})")
        return self

    # The tick and command periods: the one place where the rates become periods.
    @property
    def tick_period_ns(self) -> int:
        return int(round(1e9 / self.tick_hz))

    @property
    def tick_period_s(self) -> float:
        return self.tick_period_ns / 1e9

    @property
    def ticks_per_command(self) -> int:
        return int(round(self.tick_hz / self.command_hz))

    @property
    def command_period_ns(self) -> int:
        return self.tick_period_ns * self.ticks_per_command

    @property
    def command_period_s(self) -> float:
        return self.command_period_ns / 1e9


SLOPE_MAX_DEG = 10.0              # ground slope either way; beyond it the rounded feet slip at friction 1
FRICTION_RANGE = (0.05, 5.0)      # the ground's sliding friction coefficient


class PlantConfig(_Model):
    kind: str = Field("mujoco", min_length=1)   # a name of plant.plants.PLANTS
    fmu_path: str | None = None                 # kind "fmu": the FMU file
    root: Literal["boom", "planar"] = "boom"
    ankles_driven: bool = False                 # seven-link model: the ankles have servos too (six servos)
    # The world (plant.disturbances): pushes on the torso as (time_s, impulse N s, + forward), the ground's
    # slope (uphill along +x) and its sliding friction.
    pushes: tuple[tuple[float, float], ...] = ()
    slope_deg: float = Field(0.0, ge=-SLOPE_MAX_DEG, le=SLOPE_MAX_DEG)
    friction: float = Field(1.0, ge=FRICTION_RANGE[0], le=FRICTION_RANGE[1])
    # A training aid of the free planar root (walk evolution's curriculum): a spring (N m/rad) and damper
    # (N m s/rad) that pull the torso towards assist_pitch_deg, like a soft boom. 0: none (every HIL run).
    pitch_assist_nm_per_rad: float = Field(0.0, ge=0.0, le=100.0)
    pitch_assist_damping: float = Field(0.0, ge=0.0, le=10.0)
    assist_pitch_deg: float = Field(15.0, ge=-40.0, le=40.0)
    physics_dt_s: float = Field(0.001, gt=0.0, le=0.01)
    pwm_hz: float = Field(robot.DEFAULT_PWM_HZ, ge=robot.PWM_HZ_MIN, le=robot.PWM_HZ_MAX)
    watchdog_periods: int = Field(3, ge=1, le=1000)
    safe_state: Literal["limp", "hold"] = "limp"
    # the MuJoCo plant's servo model: its C twin (plant/native, built on first use) with the physics steps in one
    # call, or plant/servo.py; the same numbers either way. auto: C when it builds here, else Python.
    servo_code: Literal["auto", "c", "python"] = "auto"

    @field_validator("pushes")
    @classmethod
    def _pushes(cls, v: tuple[tuple[float, float], ...]) -> tuple[tuple[float, float], ...]:
        for t, j in v:
            if not (math.isfinite(t) and t >= 0 and math.isfinite(j) and j != 0 and abs(j) <= 100):
                raise ValueError(f"push ({t}, {j}): (time_s >= 0, impulse N s with 0 < |impulse| <= 100)")
        return v


class SupervisorConfig(_Model):
    fall_height_m: float = Field(0.08, gt=0.0, le=2.0)   # torso below this height = fallen ...
    fall_pitch_deg: float = Field(60.0, gt=0.0, le=180.0)  # ... or tilted further than this (lying on its face)
    report: str | None = None                            # JSON report path
    baseline: bool = False                               # run cyclictest in the same window


class PathFaults(_Model):
    """Faults on one path of the loop (bus.faults): each frame lost with probability `loss`, every frame
    delayed by delay_ms plus a uniform 0..jitter_ms, and every frame lost inside a burst (start_s, length_s)
    of loop time (the frame's command seq times the command period)."""

    loss: float = Field(0.0, ge=0.0, le=1.0)
    delay_ms: float = Field(0.0, ge=0.0, le=10_000.0)
    jitter_ms: float = Field(0.0, ge=0.0, le=10_000.0)
    bursts: tuple[tuple[float, float], ...] = ()

    @field_validator("bursts")
    @classmethod
    def _bursts(cls, v: tuple[tuple[float, float], ...]) -> tuple[tuple[float, float], ...]:
        for start, length in v:
            if not (math.isfinite(start) and start >= 0 and math.isfinite(length) and length > 0):
                raise ValueError(f"burst ({start}, {length}): start must be >= 0 s and length > 0 s")
        return v

    @property
    def active(self) -> bool:
        return bool(self.loss or self.delay_ms or self.jitter_ms or self.bursts)


class FaultsConfig(_Model):
    """Faults injected by the role that sends on each path, seeded, so a lock-step run stays deterministic."""

    cmd: PathFaults = PathFaults()     # servo commands: the controller's sends
    fb: PathFaults = PathFaults()      # feedback and body state: the plant's sends
    seed: int = Field(0, ge=0)

    @property
    def active(self) -> bool:
        """Some path injects a fault."""
        return self.cmd.active or self.fb.active


class Config(_Model):
    """Everything a process needs to know about the robot and the bus."""

    robot_id: int = Field(1, ge=1, le=15)
    # realtime: every role free-runs on the wall clock; lockstep: the plant advances exactly one
    # command period per command and the controller waits for its feedback (deterministic).
    mode: Literal["realtime", "lockstep"] = "realtime"
    transport: TransportConfig = TransportConfig()
    controller: ControllerConfig = ControllerConfig()
    plant: PlantConfig = PlantConfig()
    supervisor: SupervisorConfig = SupervisorConfig()
    faults: FaultsConfig = FaultsConfig()
    servos: tuple[ServoCalibration, ...] = Field(default_factory=_default_servos, min_length=1,
                                             max_length=len(robot.SERVOS))

    @field_validator("servos")
    @classmethod
    def _unique_names(cls, v: tuple[ServoCalibration, ...]) -> tuple[ServoCalibration, ...]:
        names = [s.name for s in v]
        if len(set(names)) != len(names):
            raise ValueError(f"servo names must be unique, got {names}")
        return v

    def servo(self, name: str) -> ServoCalibration:
        for s in self.servos:
            if s.name == name:
                return s
        raise KeyError(f"no servo named {name!r}; configured: {[s.name for s in self.servos]}")


def _format_errors(err: ValidationError) -> str:
    lines = []
    for e in err.errors():
        key = ".".join(str(p) for p in e["loc"]) or "<root>"
        value = e.get("input")
        msg = e["msg"].removeprefix("Value error, ")
        lines.append(f"config key '{key}' = {value!r}: {msg}")
    return "\n".join(lines)


def _set_dotted(tree: dict[str, Any], dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    node = tree
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise ConfigError(f"config key '{dotted}': '{p}' is not a table")
    node[parts[-1]] = value


def parse_override(text: str) -> tuple[str, Any]:
    """Parse one CLI override `key.sub=value`; the value is read as TOML (so 2, 2.5, true, "x", [..])."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise ConfigError(f"override {text!r} must look like key.sub=value")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # bare word: a string
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"config key '{key.strip()}' = {raw!r}: must be a finite number")
    return key.strip(), value


def config_from_dict(tree: dict[str, Any]) -> Config:
    try:
        return Config.model_validate(tree)
    except ValidationError as e:
        raise ConfigError(_format_errors(e)) from None


def load_config(path: str | Path | None = None, overrides: dict[str, Any] | list[str] | None = None) -> Config:
    """Read a TOML file (or start from defaults), apply dotted overrides, validate."""
    tree: dict[str, Any] = {}
    if path is not None:
        p = Path(path)
        try:
            tree = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise ConfigError(f"config file {str(p)!r} does not exist") from None
        except UnicodeDecodeError as e:
            raise ConfigError(f"config file {str(p)!r} is not UTF-8 text (byte 0x{e.object[e.start]:02x} at "
                              f"offset {e.start}); expected a TOML file") from None
        except OSError as e:
            raise ConfigError(f"config file {str(p)!r} cannot be read ({e.strerror or e})") from None
        except tomllib.TOMLDecodeError as e:
            raise ConfigError(f"config file {str(p)!r} is not valid TOML: {e}") from None
    items = overrides.items() if isinstance(overrides, dict) else (parse_override(o) for o in (overrides or []))
    for k, v in items:
        _set_dotted(tree, k, v)
    return config_from_dict(tree)


def write_config(cfg: Config, path: str | Path) -> None:
    """Write a config as a TOML file that load_config reads back to an equal Config (None values left out)."""
    import tomli_w

    Path(path).write_text(tomli_w.dumps(cfg.model_dump(mode="json", exclude_none=True)))


def fallen(height_m: float, pitch_rad: float, cfg: "SupervisorConfig") -> bool:
    """The one fall rule of every role: the torso below fall_height_m or pitched past fall_pitch_deg."""
    return height_m < cfg.fall_height_m or abs(pitch_rad) > math.radians(cfg.fall_pitch_deg)
