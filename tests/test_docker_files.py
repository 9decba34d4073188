"""docker/ checked statically (no container engine needed): the compose files parse, every
command they (and the Dockerfile's HEALTHCHECK and CMD) name parses with the real CLI and its
subcommand's --help works, every path the Dockerfile copies exists in the build context."""
from __future__ import annotations

import contextlib
import io
import shlex
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from common.roleargs import paths_elsewhere
from redbot_hil.cli import build_parser

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them

DOCKER = Path(__file__).resolve().parents[1] / "docker"
COMPOSE_FILES = ("compose.yaml", "compose.can.yaml", "compose.secure.yaml")
ROLES = {"router", "controller", "plant", "supervisor"}


def _compose(name: str) -> dict:
    return yaml.safe_load((DOCKER / name).read_text())


def _dockerfile() -> list[tuple[str, str]]:
    """(INSTRUCTION, arguments) with continuation lines joined, comments dropped."""
    out, buf = [], ""
    for line in (DOCKER / "Dockerfile").read_text().splitlines():
        if not buf and (not line.strip() or line.lstrip().startswith("#")):
            continue
        buf += line.rstrip("\\").rstrip() + " " if line.endswith("\\") else line
        if not line.endswith("\\"):
            word, _, rest = buf.strip().partition(" ")
            out.append((word.upper(), rest.strip()))
            buf = ""
    return out


def _parses(argv: list[str]) -> None:
    """The CLI accepts argv (flags and choices included) without running it (paths are the container's)."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), paths_elsewhere():
        try:
            build_parser().parse_args(argv)
        except SystemExit:
            raise AssertionError(f"redbot-hil {' '.join(argv)}: {err.getvalue().strip()}") from None


def _commands() -> list[tuple[str, str, list[str]]]:
    found = []
    for name in COMPOSE_FILES:
        for svc, spec in (_compose(name).get("services") or {}).items():
            if "command" in spec:
                found.append((name, svc, list(spec["command"])))
    return found


def test_compose_has_the_four_roles_one_image_and_a_healthy_router_first():
    c = _compose("compose.yaml")
    services = c["services"]
    assert ROLES <= set(services)
    images = {s.get("image") for s in services.values()}
    assert images == {"redbot-hil:latest"}
    for role in ROLES - {"router"}:
        assert services[role]["depends_on"]["router"]["condition"] == "service_healthy"
        assert services[role]["environment"]["ROLE"] == role
    for spec in services.values():
        build = spec.get("build")
        if build:
            ctx = (DOCKER / build["context"]).resolve()
            assert (ctx / build["dockerfile"]).resolve() == (DOCKER / "Dockerfile").resolve()
            assert "BASE" in build["args"]
    # nothing published beyond the host's loopback
    for spec in services.values():
        for port in spec.get("ports", []):
            assert str(port).startswith("127.0.0.1:"), port


def test_can_variant_bridges_the_host_can_bus_and_keeps_the_simulated_plant_off():
    c = _compose("compose.can.yaml")["services"]
    assert c["bridge"]["network_mode"] == "host"
    cmd = c["bridge"]["command"]
    assert cmd[0] == "bridge" and cmd[cmd.index("--channel") + 1] in ("can0", "vcan0")
    assert c["plant"]["profiles"] == ["sim"]


@pytest.mark.parametrize("where,service,argv", _commands(), ids=lambda v: v if isinstance(v, str) else None)
def test_every_compose_command_parses_with_the_cli(where, service, argv):
    _parses(argv)


def test_every_named_subcommand_has_working_help():
    subcommands = {argv[0] for _, _, argv in _commands()} | {"health"}
    for cmd in sorted(subcommands):
        r = subprocess.run([sys.executable, "-m", "redbot_hil", cmd, "--help"], capture_output=True, text=True, timeout=60)
        assert r.returncode == 0 and "usage: redbot-hil " + cmd in r.stdout, (cmd, r.stderr[-300:])


def test_dockerfile_base_arg_non_root_user_healthcheck_and_entrypoint():
    ins = _dockerfile()
    words = [w for w, _ in ins]
    assert words[0] == "ARG" and ins[0][1].startswith("BASE=")
    assert ins[1] == ("FROM", "${BASE}")
    users = [a for w, a in ins if w == "USER"]
    assert users and users[-1] not in ("root", "0")
    assert words.index("USER") > max(i for i, w in enumerate(words) if w == "RUN")  # installs as root, runs as user
    health = next(a for w, a in ins if w == "HEALTHCHECK").split(" CMD ", 1)[1]
    assert health.startswith("redbot-hil health ")
    for config in ("", "/certs/plant-1.toml"):  # the shell form, expanded by a real sh as the engine does
        env = {"ROLE": "plant", "REDBOT_ROBOT_ID": "1", "REDBOT_CONNECT": "tls/router:7447", "REDBOT_CONFIG": config,
               "PATH": "/usr/bin:/bin"}
        shown = "printf '%s\\n' " + health.removeprefix("redbot-hil ")  # print the argv instead of running it
        r = subprocess.run(["sh", "-c", shown], env=env,
                           capture_output=True, text=True, timeout=10)
        argv = r.stdout.splitlines()
        assert argv[:3] == ["health", "--role", "plant"] and ("--config" in argv) == bool(config), argv
        _parses(argv)
    entry = next(a for w, a in ins if w == "ENTRYPOINT")
    default = next(a for w, a in ins if w == "CMD")
    assert yaml.safe_load(entry) == ["redbot-hil"]
    _parses(yaml.safe_load(default))
    assert any("pip install ." in a for w, a in ins if w == "RUN")


def test_every_path_the_dockerfile_copies_exists_in_the_context():
    context = (DOCKER / "..").resolve()
    copies = [a for w, a in _dockerfile() if w == "COPY"]
    assert copies
    for args in copies:
        *sources, _dest = shlex.split(args)
        for src in sources:
            assert not src.startswith("--"), f"COPY flags not expected: {args}"
            assert (context / src).exists(), f"COPY {src}: missing in {context}"
    ignore = (DOCKER / "Dockerfile.dockerignore").read_text().split()
    for args in copies:
        for src in shlex.split(args)[:-1]:
            assert f"!{src.rstrip('/')}" in ignore or f"!{src.rstrip('/')}/**" in ignore, f"{src} excluded from the context"


def test_podman_smoke_script_is_valid_shell_and_builds_this_dockerfile():
    script = DOCKER / "podman-smoke.sh"
    r = subprocess.run(["sh", "-n", str(script)], capture_output=True, text=True, timeout=10)
    assert r.returncode == 0, r.stderr
    text = script.read_text()
    assert "-f docker/Dockerfile" in text and "--ignorefile docker/Dockerfile.dockerignore" in text
