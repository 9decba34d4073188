"""Secured profile (deploy/certs.py) with real Zenoh sessions on loopback: TLS + client
certificates + user/password at the router, and its access-control list per role."""
from __future__ import annotations

import json
import stat
import subprocess
import sys
import time

import pytest
import zenoh
from cryptography import x509

from bus.transport import TransportError
from bus.transports import open_transport
from bus.transports.zenoh import session_config
from common.config import load_config
from deploy.certs import ROLES, access_control, subject_name, write_security_profile
from deploy.router import Router

pytestmark = pytest.mark.integration   # real processes or FMU builds: `pytest -m "not integration"` skips them


@pytest.fixture
def secured(tmp_path, free_port):
    prof = write_security_profile(tmp_path / "certs", router_hosts=["127.0.0.1"], port=free_port)
    router = Router(load_config(prof.router_toml, {})).open()
    yield prof, f"tls/127.0.0.1:{free_port}"
    router.close()


def _client(prof, name: str, ep: str) -> zenoh.Session:
    return zenoh.open(session_config("client", connect=[ep], zenoh_config=str(prof.sessions[name])))


def _collect(session: zenoh.Session, key: str) -> list[bytes]:
    got: list[bytes] = []
    session.declare_subscriber(key, lambda s: got.append(s.payload.to_bytes()), allowed_origin=zenoh.Locality.REMOTE)
    return got


def test_only_the_controller_of_the_robot_puts_servo_commands(secured):
    prof, ep = secured
    s = {n: _client(prof, n, ep) for n in ("controller-1", "plant-1", "supervisor-1", "operator-1")}
    try:
        at_plant = _collect(s["plant-1"], "redbot/1/servo/cmd")
        at_operator = _collect(s["operator-1"], "redbot/1/servo/cmd")
        at_supervisor = _collect(s["supervisor-1"], "redbot/1/**")
        time.sleep(0.3)
        deadline = time.monotonic() + 5
        while b"controller" not in at_plant and time.monotonic() < deadline:
            for name in ("plant-1", "supervisor-1", "operator-1", "controller-1"):
                s[name].put("redbot/1/servo/cmd", name.split("-")[0].encode())
            time.sleep(0.05)
        time.sleep(0.3)
        assert set(at_plant) == {b"controller"}
        assert set(at_supervisor) == {b"controller"}  # the supervisor watches, nobody else's command passes
        assert at_operator == []                      # not allowed to subscribe to commands
    finally:
        for x in s.values():
            x.close()


def test_roles_of_another_robot_cannot_command_this_one(tmp_path, free_port):
    prof = write_security_profile(tmp_path / "c", robot_ids=[1, 2], port=free_port)
    ep = f"tls/127.0.0.1:{free_port}"
    with Router(load_config(prof.router_toml, {})):
        plant, other = _client(prof, "plant-1", ep), _client(prof, "controller-2", ep)
        try:
            got = _collect(plant, "redbot/1/servo/cmd")
            time.sleep(0.3)
            for _ in range(20):
                other.put("redbot/1/servo/cmd", b"x")
                time.sleep(0.02)
            time.sleep(0.3)
            assert got == []
        finally:
            plant.close()
            other.close()


@pytest.mark.parametrize("case", ["no client certificate", "wrong password", "plain tcp"])
def test_clients_without_valid_credentials_cannot_connect(secured, tmp_path, case):
    prof, ep = secured
    session = json.loads(prof.sessions["controller-1"].read_text())
    if case == "no client certificate":
        tls = session["transport"]["link"]["tls"]
        del tls["connect_certificate"], tls["connect_private_key"]
    elif case == "wrong password":
        session["transport"]["auth"]["usrpwd"]["password"] = "guess"
    else:
        ep = ep.replace("tls/", "tcp/")
    path = tmp_path / "intruder.json5"
    path.write_text(json.dumps(session))
    cfg = load_config(None, {"transport.zenoh.mode": "client", "transport.zenoh.connect": [ep],
                             "transport.zenoh.zenoh_config": str(path)})
    with pytest.raises(TransportError, match="cannot open zenoh client session"):
        open_transport(cfg, "controller").close()


def test_the_authorised_role_profile_opens_the_project_transport(secured):
    prof, ep = secured
    cfg = load_config(prof.roles["plant-1"], {"transport.zenoh.connect": [ep]})
    t = open_transport(cfg, "plant")
    try:
        assert t.peers() == 1  # the router
    finally:
        t.close()


def test_certificates_keys_and_passwords(tmp_path):
    prof = write_security_profile(tmp_path / "c", robot_ids=[3], router_hosts=["10.0.0.5", "robot.lan"])
    ca = x509.load_pem_x509_certificate((prof.out_dir / "ca.pem").read_bytes())
    router = x509.load_pem_x509_certificate((prof.out_dir / "router.pem").read_bytes())
    assert router.issuer == ca.subject
    sans = router.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert {str(i) for i in sans.get_values_for_type(x509.IPAddress)} == {"10.0.0.5"}
    assert set(sans.get_values_for_type(x509.DNSName)) == {"localhost", "robot.lan"}
    names = {subject_name(r, 3) for r in ROLES}
    assert set(prof.roles) == names
    for n in names:
        cert = x509.load_pem_x509_certificate((prof.out_dir / f"{n}.pem").read_bytes())
        assert cert.subject.get_attributes_for_oid(x509.NameOID.COMMON_NAME)[0].value == n
        assert stat.S_IMODE((prof.out_dir / f"{n}.key").stat().st_mode) == 0o600
    assert stat.S_IMODE(prof.out_dir.stat().st_mode) == 0o700
    lines = (prof.out_dir / "passwords.txt").read_text().split()
    assert sorted(lines) == sorted(f"{n}:{prof.passwords[n]}" for n in names)
    assert len(set(prof.passwords.values())) == len(names)
    assert load_config(prof.router_toml, {}).transport.zenoh.listen == ("tls/10.0.0.5:7447",)


def test_acl_denies_by_default_and_grants_servo_commands_to_the_controller_only():
    acl = access_control([1])
    assert acl["enabled"] and acl["default_permission"] == "deny"
    rules = {r["id"]: r for r in acl["rules"]}
    put_cmd = {p["subjects"][0] for p in acl["policies"] for rid in p["rules"]
               if rules[rid]["messages"] == ["put"] and rules[rid]["flows"] == ["ingress"]
               and any(k in ("redbot/1/servo/cmd", "redbot/1/**") for k in rules[rid]["key_exprs"])}
    assert put_cmd == {"controller-1"}


def test_certs_command_writes_a_profile_and_rejects_a_bad_robot_id(tmp_path):
    ok = subprocess.run([sys.executable, "-m", "redbot_hil", "certs", "--out", str(tmp_path / "c"), "--robot-id", "2"],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0, ok.stderr
    assert (tmp_path / "c" / "controller-2.toml").is_file() and "redbot-hil router --config" in ok.stdout
    bad = subprocess.run([sys.executable, "-m", "redbot_hil", "certs", "--out", str(tmp_path / "d"), "--robot-id", "16"],
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.strip().count("\n") == 0
    assert "--robot-id: '16': allowed: an integer 1..15" in bad.stderr


def test_host_announcements_pass_the_acl(secured):
    from bus import hosts

    prof, ep = secured
    ctrl, sup = _client(prof, "controller-1", ep), _client(prof, "supervisor-1", ep)
    try:
        token = hosts.announce(ctrl, 1, "controller")
        deadline = time.monotonic() + 5
        peers = {}
        while "controller" not in peers and time.monotonic() < deadline:
            peers = hosts.peer_clocks(sup, 1, timeout_s=0.5)
        assert peers["controller"][0].same_clock(hosts.clock_id())
        token.undeclare()
    finally:
        ctrl.close()
        sup.close()
