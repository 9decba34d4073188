"""Command-line flags every command shares, the argparse types of every kind of value, and how a command
runs: bad input is one line and exit code 2, anything else that escapes a handler one line and exit code 1.

    add_config_args(parser)      --config FILE, -o KEY=VALUE, --robot-id, --mode
    add_role_args(parser, ...)   --seconds S, --report FILE and --json of a long-running role
    config_from_args(args)       config file (or the run file) < -o overrides < explicit flags -> Config
    Number, TextFile, InputFile, OutputFile, OutputDir, Endpoint, Host, KeyValue, NameOrFile
                                 argparse types: each refuses a bad value with one line naming the value
                                 and what is allowed (argparse adds the option), e.g.
                                 `argument --speed: '-1': allowed: a number > 0`
    seconds, port, robot_id      instances of those types shared by many flags
    OneLineParser, HelpFormatter argparse with one-line errors, `a|b` metavars for choices, kept example lines
    add_command(sub, name, ...)  a subcommand with its help, description, examples and --version
    guard(prog, fn)              the top-level guard of every entry point (REDBOT_HIL_DEBUG=1: tracebacks)
    role_main, subcommands_main, run_parsed   `python -m <role>`, `python -m <package>`, `redbot-hil`
    RUN_FILE, run_file_header    the run file `redbot-hil run` leaves in its run directory (a config file)

The bus flags (--transport, --listen, --connect, ...) are added by bus.args, whose choices come from
the transport registry; config_from_args maps them all, so a flag means the same in every process.
"""
from __future__ import annotations

import argparse
import contextlib
import logging
import math
import os
import re
import sys
import textwrap
from pathlib import Path

from common.config import Config, check_endpoint, check_host, load_config, parse_override
from common.errors import UsageError

FLAG_KEYS = {   # flag attribute -> config key
    "robot_id": "robot_id",
    "mode": "mode",
    "transport": "transport.kind",
    "zenoh_mode": "transport.zenoh.mode",
    "channel": "transport.can.channel",
    "interface": "transport.can.interface",
    "listen": "transport.zenoh.listen",
    "connect": "transport.zenoh.connect",
}
MODES = ("realtime", "lockstep")
DEBUG_ENV = "REDBOT_HIL_DEBUG"   # set to 1: an unexpected error prints its traceback too
RUN_FILE = ".redbot-run.toml"    # written by `redbot-hil run` into its run directory while it runs
_RUN_PID = re.compile(r"^# redbot-hil run pid (\d+)")
log = logging.getLogger(__name__)
_paths = {"checked": True}   # paths_elsewhere() turns the path checks off


# -- argparse types: one line naming the value and what is allowed ------------------------------------


class _Type:
    """Base of the argparse types here: `kind` says which bad inputs apply (tests/test_cli_inputs.py)."""

    kind = "value"

    def __repr__(self) -> str:   # argparse names the type in some messages
        return type(self).__name__

    @staticmethod
    def fail(text: str, why: str):
        raise argparse.ArgumentTypeError(f"{text!r}: {why}")


class Number(_Type):
    """A finite number (or integer) in a range: lo <= v (v > lo with above=True), v <= hi."""

    kind = "number"

    def __init__(self, lo: float | None = None, hi: float | None = None, *, above: bool = False,
                 integer: bool = False, unit: str = ""):
        self.lo, self.hi, self.above, self.integer, self.unit = lo, hi, above, integer, unit

    def allowed(self) -> str:
        what = "an integer" if self.integer else "a number"
        unit = f" {self.unit}" if self.unit else ""
        fmt = (lambda v: f"{v:g}") if not self.integer else (lambda v: str(int(v)))
        if self.lo is not None and self.hi is not None and not self.above:
            return f"{what} {fmt(self.lo)}..{fmt(self.hi)}{unit}"
        parts = []
        if self.lo is not None:
            parts.append(f"{'>' if self.above else '>='} {fmt(self.lo)}")
        if self.hi is not None:
            parts.append(f"<= {fmt(self.hi)}")
        unit = f" ({self.unit})" if self.unit else ""
        return f"{what} {' and '.join(parts)}{unit}" if parts else ("an integer" if self.integer else "a finite number")

    def __call__(self, text: str) -> float | int:
        try:
            v = int(text, 10) if self.integer else float(text)
        except ValueError:
            self.fail(text, f"not {'an integer' if self.integer else 'a number'}; allowed: {self.allowed()}")
        if not math.isfinite(v) or (self.lo is not None and (v <= self.lo if self.above else v < self.lo)) \
                or (self.hi is not None and v > self.hi):
            self.fail(text, f"allowed: {self.allowed()}")
        return v


seconds = Number(0, above=True, unit="seconds")               # every duration flag
port = Number(1, 65535, integer=True)                     # a TCP/UDP port
robot_id = Number(1, 15, integer=True)                    # the robot id (Zenoh namespace, CAN id)


@contextlib.contextmanager
def paths_elsewhere():
    """Parse command lines meant for another host (a container's): path options are not checked against this
    host's files (their syntax and every other value still are)."""
    _paths["checked"] = False
    try:
        yield
    finally:
        _paths["checked"] = True


def paths_checked() -> bool:
    return _paths["checked"]


def _existing(text: str) -> Path:
    p = Path(text)
    if not p.exists():
        _Type.fail(text, "no such file")
    return p


class InputFile(_Type):
    """An existing, readable regular file (any content: its reader checks that)."""

    kind = "input_file"

    def __init__(self, what: str = "file"):
        self.what = what

    def check(self, text: str) -> Path:
        p = _existing(text)
        if p.is_dir():
            self.fail(text, f"is a directory; expected a {self.what}")
        if not p.is_file():
            self.fail(text, f"is not a regular file; expected a {self.what}")
        if not os.access(p, os.R_OK):
            self.fail(text, "cannot be read (permission denied)")
        return p

    def __call__(self, text: str) -> str:
        if _paths["checked"]:
            self.check(text)
        return text


class TextFile(InputFile):
    """An existing, readable UTF-8 text file (config, parameter file, topology, gait profile)."""

    kind = "text_file"

    def __call__(self, text: str) -> str:
        if not _paths["checked"]:
            return text
        data = self.check(text).read_bytes()
        bad = data.find(b"\0")
        try:
            data.decode("utf-8")
        except UnicodeDecodeError as e:
            bad = e.start if bad < 0 else min(bad, e.start)
        if bad >= 0:
            self.fail(text, f"not UTF-8 text (byte 0x{data[bad]:02x} at offset {bad}); expected a {self.what}")
        return text


class NameOrFile(TextFile):
    """A built-in name, or (when it names an existing path or ends in one of `suffixes`) a UTF-8 text file."""

    def __init__(self, what: str, suffixes: tuple[str, ...]):
        super().__init__(what)
        self.suffixes = suffixes

    def __call__(self, text: str) -> str:
        if Path(text).exists() or text.lower().endswith(self.suffixes) or os.sep in text:
            return super().__call__(text)
        return text   # a name: the handler checks it against its list


def _creatable(text: str, what: str) -> None:
    """The nearest existing ancestor of `text` is a writable directory."""
    p = Path(text).absolute()
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                _Type.fail(text, f"{str(parent)!r} is a file; expected a {what}")
            if not os.access(parent, os.W_OK | os.X_OK):
                _Type.fail(text, f"cannot create it in {str(parent)!r} (permission denied)")
            return


class OutputDir(_Type):
    """A directory to write into: an existing one, or one that can be created; never an existing file."""

    kind = "output_dir"

    def __call__(self, text: str) -> str:
        p = Path(text)
        if not _paths["checked"]:
            return text
        if p.exists():
            if not p.is_dir():
                self.fail(text, "is a file; expected a directory (existing, or one to create)")
            if not os.access(p, os.W_OK | os.X_OK):
                self.fail(text, "directory is not writable")
        else:
            _creatable(text, "directory (existing, or one to create)")
        return text


class InputDir(_Type):
    """An existing directory."""

    kind = "input_dir"

    def __call__(self, text: str) -> str:
        p = Path(text)
        if _paths["checked"] and not p.is_dir():
            self.fail(text, "is a file; expected a directory" if p.exists() else "no such directory")
        return text


class OutputFile(_Type):
    """A file to write: its directory exists (with create_parent: can be created, and is), it is not a
    directory, and (if `suffixes`) it has one of them."""

    kind = "output_file"

    def __init__(self, suffixes: tuple[str, ...] = (), create_parent: bool = False):
        self.suffixes = suffixes
        self.create_parent = create_parent

    def __call__(self, text: str) -> str:
        p = Path(text)
        if self.suffixes and p.suffix.lower() not in self.suffixes:
            self.fail(text, f"unknown extension {p.suffix!r}; allowed: {', '.join(self.suffixes)}")
        if not _paths["checked"]:
            return text
        if p.is_dir():
            self.fail(text, "is a directory; expected a file name")
        parent = p.absolute().parent
        if not parent.is_dir() and self.create_parent:
            _creatable(str(parent), "directory for it")
            try:
                parent.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                self.fail(text, f"cannot create its directory ({e.strerror})")
        if not parent.is_dir():
            self.fail(text, f"directory {str(parent)!r} does not exist")
        if not os.access(p if p.exists() else parent, os.W_OK):
            self.fail(text, "cannot be written (permission denied)")
        return text


class _ConfigRule(_Type):
    """A value checked by the config model's own rule (`rule(text)` raises ValueError saying what is wrong)."""

    rule = staticmethod(str)

    def __call__(self, text: str) -> str:
        try:
            return self.rule(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None


class Endpoint(_ConfigRule):
    """A Zenoh endpoint PROTO/HOST:PORT (common.config.check_endpoint, the same rule as the config's)."""

    kind = "endpoint"
    rule = staticmethod(check_endpoint)


class Host(_ConfigRule):
    """An IPv4 or IPv6 address or a host name (common.config.check_host)."""

    kind = "host"
    rule = staticmethod(check_host)


class KeyValue(_Type):
    """KEY=VALUE; with `keys`, KEY one of them (the value is checked by the handler)."""

    kind = "key_value"

    def __init__(self, keys: tuple[str, ...] | None = None):
        self.keys = keys

    def __call__(self, text: str) -> str:
        key, sep, _ = text.partition("=")
        if not sep or not key.strip():
            self.fail(text, "expected KEY=VALUE, e.g. controller.tick_hz=500" if self.keys is None else
                      f"expected KEY=VALUE with KEY one of {', '.join(self.keys)}")
        if self.keys is not None and key.strip() not in self.keys:
            self.fail(text, f"unknown key {key.strip()!r}; allowed: {', '.join(self.keys)}")
        return text


class Spec(_Type):
    """A small spec language of one flag (e.g. IMPULSE_NS@TIME_S), parsed by `parse`, which raises UsageError;
    `bad` are inputs it refuses (tests/test_cli_inputs.py feeds them)."""

    kind = "spec"

    def __init__(self, parse, bad: tuple[str, ...]):
        self.parse, self.bad = parse, bad

    def __call__(self, text: str) -> str:
        try:
            self.parse(text)
        except UsageError as e:
            raise argparse.ArgumentTypeError(re.sub(r"^--[\w-]+ '.*?': ", f"{text!r}: ", str(e), count=1)) from None
        return text


# -- the shared flags ---------------------------------------------------------------------------------


def add_config_file_args(g) -> None:
    """--config FILE and -o/--override KEY=VALUE (every command that reads the config model)."""
    g.add_argument("--config", metavar="FILE", type=TextFile("TOML config file"),
                   help="TOML configuration file (common/config.py)")
    g.add_argument("-o", "--override", dest="overrides", metavar="KEY=VALUE", action="append", default=[],
                   type=KeyValue(), help="override one config key, e.g. -o controller.tick_hz=500 (repeatable)")


def add_config_args(parser: argparse.ArgumentParser) -> argparse._ArgumentGroup:
    g = parser.add_argument_group("configuration")
    add_config_file_args(g)
    g.add_argument("--robot-id", type=robot_id, metavar="N", help="robot id 1..15 (Zenoh namespace and CAN id)")
    g.add_argument("--mode", choices=MODES, help="loop mode (default realtime)")
    return g


def add_role_args(parser: argparse.ArgumentParser, seconds_help: str = "stop after S s (default: until SIGTERM)",
                  report_help: str = "write the role's JSON report here at exit", seconds_aliases=()) -> None:
    g = parser.add_argument_group("run")
    g.add_argument("--seconds", *seconds_aliases, dest="seconds", type=seconds, metavar="S", help=seconds_help)
    g.add_argument("--report", metavar="FILE", type=OutputFile(), help=report_help)
    g.add_argument("--json", action="store_true", help="also print the report as one JSON line on stdout at exit")


def add_run_dir_arg(parser, help: str) -> None:
    parser.add_argument("--run-dir", metavar="DIR", type=InputDir(), help=help)


def run_file_header(pid: int) -> str:
    """The first line of a run file: who wrote it (a tool ignores the file once that process has ended)."""
    return f"# redbot-hil run pid {pid}: the endpoints of a running `redbot-hil run`; removed when it ends\n"


def _run_alive(path: Path) -> int | None:
    """The pid of the run that wrote `path` if it still runs, else None."""
    try:
        m = _RUN_PID.match(path.read_text(encoding="utf-8", errors="replace"))
        pid = int(m.group(1)) if m else None
        return pid if pid is not None and b"redbot" in Path(f"/proc/{pid}/cmdline").read_bytes() else None
    except OSError:
        return None


def live_run_file(run_dir: str | Path) -> Path | None:
    """run_dir/RUN_FILE if a running `redbot-hil run` wrote it, else None."""
    path = Path(run_dir) / RUN_FILE
    return path if path.is_file() and _run_alive(path) is not None else None


def run_file_of(args: argparse.Namespace) -> Path | None:
    """The run file a bus tool reads: --run-dir's, or the working directory's when no --config, --connect,
    --listen or --transport says where to go; None when there is none (the tool uses the defaults)."""
    if not hasattr(args, "run_dir"):
        return None
    if args.run_dir is None:
        if any(getattr(args, a, None) for a in ("config", "connect", "listen", "transport")):
            return None
        return live_run_file(".")
    found = live_run_file(args.run_dir)
    if found is None:
        raise UsageError(f"--run-dir {args.run_dir!r}: no running `redbot-hil run` left a {RUN_FILE} there")
    return found


def config_from_args(args: argparse.Namespace, extra: dict | None = None) -> Config:
    """Config file (or the run file, run_file_of) < -o overrides < explicit flags < `extra` (a role's own flags
    as config keys). Raises common.errors.ConfigError (exit code 2 in the CLI)."""
    overrides: dict = {}
    for text in getattr(args, "overrides", None) or []:
        k, v = parse_override(text)
        overrides[k] = v
    for attr, key in FLAG_KEYS.items():
        v = getattr(args, attr, None)
        if v is not None:
            overrides[key] = list(v) if isinstance(v, list) else v
    overrides.update(extra or {})
    path = getattr(args, "config", None)
    run_file = run_file_of(args) if path is None else None
    if run_file is not None:
        args.run_file = str(run_file)
        log.info("endpoints from %s (a running redbot-hil run)", run_file)
    return load_config(path or run_file, overrides)


# -- parsers, help and the entry points ---------------------------------------------------------------


def version() -> str:
    """`redbot-hil X.Y.Z` from the installed package's metadata."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    try:
        return f"redbot-hil {dist_version('redbot-hil')}"
    except PackageNotFoundError:
        return "redbot-hil (not installed: no package metadata)"


class HelpFormatter(argparse.HelpFormatter):
    """Choices as `a|b|c` (one metavar style), paragraphs wrapped, indented lines (examples) kept as written."""

    def _metavar_formatter(self, action, default_metavar):
        if action.metavar is None and action.choices is not None and not isinstance(action.choices, dict):
            return lambda size: ("|".join(map(str, action.choices)),) * size
        return super()._metavar_formatter(action, default_metavar)

    def _fill_text(self, text, width, indent):
        out = []
        for line in text.splitlines():
            out.append(indent + line if line[:1].isspace() or not line.strip() else
                       textwrap.fill(line, width, initial_indent=indent, subsequent_indent=indent))
        return "\n".join(out)


class OneLineParser(argparse.ArgumentParser):
    """argparse whose bad-argument message is one line on stderr with exit code 2, as for any bad input.
    add_subparsers() makes its subcommands of the same class (argparse's default parser_class)."""

    def __init__(self, *args, role: str | None = None, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        self.role = role

    def error(self, message: str):
        self.exit(2, f"{self.role or self.prog}: error: {message} (see {self.prog} --help)\n")


def add_version(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--version", action="version", version=version(), help="print the version and exit")


def add_command(sub: argparse._SubParsersAction, name: str, *, help: str, description: str,
                examples: tuple[str, ...] | list[str], func=None) -> argparse.ArgumentParser:
    """One subcommand: its one-line help, a description, examples (shown under --help) and --version."""
    epilog = "examples:\n" + "\n".join(f"  {e}" for e in examples)
    p = sub.add_parser(name, help=help, description=description, epilog=epilog)
    add_version(p)
    if func is not None:
        p.set_defaults(func=func)
    return p


def one_line(e: BaseException) -> str:
    """An error's text on one line (a ConfigError lists one problem per line: joined with '; ')."""
    return "; ".join(ln.strip() for ln in str(e).splitlines() if ln.strip()) or type(e).__name__


def guard(prog: str, fn) -> int:
    """Run `fn()` as a command: its exit code; a UsageError (ConfigError too) is one line `prog: error: ...`
    and 2, Ctrl-C 130, a closed stdout pipe 141, and any other exception one line and 1 (with
    REDBOT_HIL_DEBUG=1 the traceback as well)."""
    debug = os.environ.get(DEBUG_ENV, "") not in ("", "0")
    try:
        return int(fn() or 0)
    except UsageError as e:
        if debug:
            import traceback

            traceback.print_exc()
        print(f"{prog}: error: {one_line(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:   # `redbot-hil dump | head`: the reader has gone
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 141
    except Exception as e:  # noqa: BLE001 - the top-level guard: nothing reaches the user as a traceback
        if debug:
            import traceback

            traceback.print_exc()
        print(f"{prog}: internal error: {type(e).__name__}: {one_line(e)} "
              f"({DEBUG_ENV}=1 shows the traceback)", file=sys.stderr)
        return 1


def parse(parser: argparse.ArgumentParser, argv: list[str] | None) -> argparse.Namespace | int:
    """parser.parse_args(argv), or the exit code of argparse's own exit (--help, --version, bad arguments)."""
    try:
        return parser.parse_args(argv)
    except SystemExit as e:
        return e.code if isinstance(e.code, int) else 0 if e.code is None else 2


def role_main(role: str, add_args, handler, argv: list[str] | None, description: str) -> int:
    """`python -m <role>`: parse the role's flags, run `handler(args)` under guard() (the same flags and exit
    codes as `redbot-hil <role>`)."""
    parser = OneLineParser(prog=f"python -m {role}", description=description, role=role)
    add_version(parser)
    add_args(parser)
    args = parse(parser, argv)
    return args if isinstance(args, int) else guard(role, lambda: handler(args))


def run_parsed(args: argparse.Namespace, prog: str) -> int:
    """Run a parsed subcommand's handler under guard()."""
    return guard(f"{prog} {args.command}", lambda: args.func(args))


def build_parser(registers, prog: str = "redbot-hil",
                 description: str = "Spiking-CPG biped hardware-in-the-loop co-simulation.") -> OneLineParser:
    """The parser of the subcommands that each `register(subparsers)` adds."""
    parser = OneLineParser(prog=prog, description=description,
                           epilog=f"Every COMMAND has --help with examples. {DEBUG_ENV}=1 shows tracebacks.")
    add_version(parser)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for register in registers:
        register(sub)
    return parser


def subcommands_main(register, argv: list[str] | None = None, prog: str = "redbot-hil") -> int:
    """`python -m <package>`: a parser of this package's subcommands only (`register(subparsers)`), so a
    role starts even while another package's CLI is broken; the same flags and exit codes as redbot-hil."""
    args = parse(build_parser([register], prog), sys.argv[1:] if argv is None else argv)
    return args if isinstance(args, int) else run_parsed(args, prog)
