"""Secured deployment: a private CA, TLS certificates, passwords and the router's access control.

    write_security_profile(out_dir, robot_ids=(1,), router_hosts=("127.0.0.1",), port=7447) -> Profile
        writes into out_dir (0700; keys and passwords 0600):
          ca.pem, ca.key                      the private CA (keep ca.key offline in production)
          router.pem, router.key              router certificate (SAN: localhost + router_hosts)
          <role>-<id>.pem/.key                one client certificate per role and robot (CN = subject name)
          passwords.txt                       the router's user:password dictionary
          router.json5, router.toml           router session (TLS listen, mTLS, usrpwd, access control)
          <role>-<id>.json5, <role>-<id>.toml each role's client session (its certificate and password)
    access_control(robot_ids) -> dict          the router's ACL (Zenoh 1.x `access_control` section)
    subject_name(role, robot_id) -> str        e.g. "controller-1": certificate CN and user name

Why this shape: Zenoh does the transport security, the project only writes its configuration.
Every role is a Zenoh *client* of the router (no peer-to-peer links that bypass the router's
ACL), over `tls/` with mutual TLS (a client needs a certificate of this CA) and user/password
authentication on top (a stolen certificate alone is not enough). The ACL denies by default;
only `controller-<id>` may put on `redbot/<id>/servo/cmd`, only the plant and the supervisor of
that robot may subscribe to it. A subject matches on certificate CN AND user name.
Certificates: EC P-256, SHA-256, via the `cryptography` package.
"""
from __future__ import annotations

import datetime as _dt
import ipaddress
import json
import os
import secrets
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable

from common.config import check_host

ROLES = ("controller", "plant", "supervisor", "operator")

# What each role of robot R may do at the router (keys relative to redbot/R/):
#   put_in:  it may publish on these (ingress put)
#   sub_in:  it may declare subscribers on these (ingress declare_subscriber)
#   put_out: the router may forward publications on these to it (egress put)
# Every role may read status (the container health check, `redbot-hil health`, uses its credentials).
_ROLE_RIGHTS: dict[str, dict[str, tuple[str, ...]]] = {
    "controller": {"put_in": ("servo/cmd", "status"),
                   "sub_in": ("servo/state", "status", "gait/set"),
                   "put_out": ("servo/state", "status", "gait/set")},
    "plant": {"put_in": ("servo/state", "status"), "sub_in": ("servo/cmd", "status"), "put_out": ("servo/cmd", "status")},
    "supervisor": {"put_in": ("status",), "sub_in": ("**",), "put_out": ("**",)},
    "operator": {"put_in": ("gait/set",), "sub_in": ("status",), "put_out": ("status",)},
}
# Host announcements (bus/hosts.py: liveliness tokens) are allowed for every role of the robot.
_LIVELINESS_MESSAGES = ("liveliness_token", "liveliness_query", "declare_liveliness_subscriber", "reply")


def subject_name(role: str, robot_id: int) -> str:
    """Certificate common name and Zenoh user name of one role of one robot."""
    if role not in ROLES:
        raise ValueError(f"role {role!r}: allowed: {', '.join(ROLES)}")
    if not 1 <= int(robot_id) <= 15:
        raise ValueError(f"robot id {robot_id}: allowed 1..15")
    return f"{role}-{int(robot_id)}"


def access_control(robot_ids: Iterable[int]) -> dict:
    """Zenoh 1.x access_control section: default deny, one subject per role and robot."""
    rules, subjects, policies = [], [], []
    for rid in robot_ids:
        for role in ROLES:
            name = subject_name(role, rid)
            subjects.append({"id": name, "cert_common_names": [name], "usernames": [name]})
            rights = _ROLE_RIGHTS[role]
            mine = []
            for right, msg, flow in (("put_in", "put", "ingress"), ("sub_in", "declare_subscriber", "ingress"),
                                     ("put_out", "put", "egress")):
                keys = [f"redbot/{rid}/{k}" for k in rights[right]]
                if keys:
                    rid_rule = f"{name}:{right}"
                    rules.append({"id": rid_rule, "permission": "allow", "flows": [flow], "messages": [msg],
                                  "key_exprs": keys})
                    mine.append(rid_rule)
            # Subscriber declarations forwarded to it (publisher matching status) and host tokens.
            rules.append({"id": f"{name}:meta", "permission": "allow", "flows": ["egress"],
                          "messages": ["declare_subscriber"], "key_exprs": [f"redbot/{rid}/**"]})
            rules.append({"id": f"{name}:hosts", "permission": "allow", "flows": ["ingress", "egress"],
                          "messages": list(_LIVELINESS_MESSAGES), "key_exprs": [f"redbot/{rid}/host/**"]})
            mine += [f"{name}:meta", f"{name}:hosts"]
            policies.append({"id": f"{name}:policy", "rules": mine, "subjects": [name]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


@dataclass
class Profile:
    """Paths written by write_security_profile."""

    out_dir: Path
    ca: Path
    router_json5: Path
    router_toml: Path
    roles: dict[str, Path] = field(default_factory=dict)      # "controller-1" -> its .toml
    sessions: dict[str, Path] = field(default_factory=dict)   # "controller-1" -> its .json5
    passwords: dict[str, str] = field(default_factory=dict)   # "controller-1" -> its password


def _private_dir(path: Path) -> Path:
    path.mkdir(parents=True, exist_ok=True)
    os.chmod(path, 0o700)
    return path


def _write(path: Path, text: str | bytes, secret: bool = False) -> Path:
    data = text.encode() if isinstance(text, str) else text
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600 if secret else 0o644)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, 0o600 if secret else 0o644)
    return path


def _issue(subject_cn: str, issuer_cn: str | None, issuer_key, *, ca: bool, sans: list, days: int):
    """(key, certificate) for subject_cn, signed by issuer_key (self-signed when issuer_cn is None)."""
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, subject_cn)])
    issuer = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, issuer_cn or subject_cn)])
    now = _dt.datetime.now(_dt.timezone.utc)
    b = (x509.CertificateBuilder().subject_name(name).issuer_name(issuer).public_key(key.public_key())
         .serial_number(x509.random_serial_number()).not_valid_before(now - _dt.timedelta(minutes=5))
         .not_valid_after(now + _dt.timedelta(days=days))
         .add_extension(x509.BasicConstraints(ca=ca, path_length=0 if ca else None), critical=True))
    if ca:
        b = b.add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                          content_commitment=False, key_encipherment=False, data_encipherment=False,
                                          key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
    else:
        b = b.add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                            critical=False)
        b = b.add_extension(x509.SubjectAlternativeName(sans), critical=False)
    cert = b.sign(issuer_key or key, hashes.SHA256())
    return key, cert


def _pem_key(key) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())


def _pem_cert(cert) -> bytes:
    from cryptography.hazmat.primitives import serialization

    return cert.public_bytes(serialization.Encoding.PEM)


def _san(host: str):
    from cryptography import x509

    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return x509.DNSName(host)


def _toml_list(items: Iterable[str]) -> str:
    return "[" + ", ".join(json.dumps(i) for i in items) + "]"


def write_security_profile(out_dir: str | Path, robot_ids: Iterable[int] = (1,), router_hosts: Iterable[str] = ("127.0.0.1",),
                           port: int = 7447, days: int = 365, refer_dir: str | Path | None = None) -> Profile:
    """Write CA, certificates, passwords and session files (see the module docstring).

    `router_hosts`: the names/addresses clients use to reach the router (certificate SANs; the
    router listens on the first one, clients connect to it). `refer_dir`: the directory the
    session files name for the certificates (e.g. /certs inside a container); default out_dir."""
    robot_ids = sorted({int(r) for r in robot_ids})
    for r in robot_ids:
        subject_name("controller", r)  # validates the id
    hosts = list(dict.fromkeys(router_hosts)) or ["127.0.0.1"]
    for h in hosts:
        check_host(h)
    if not 1 <= int(port) <= 65535:
        raise ValueError(f"port {port}: allowed 1..65535")
    if not 1 <= int(days) <= 36500:
        raise ValueError(f"days {days}: allowed 1..36500 (certificate validity)")
    out = _private_dir(Path(out_dir).resolve())
    ref = Path(refer_dir) if refer_dir is not None else out

    ca_key, ca_cert = _issue("redbot-hil CA", None, None, ca=True, sans=[], days=days)
    _write(out / "ca.key", _pem_key(ca_key), secret=True)
    _write(out / "ca.pem", _pem_cert(ca_cert))
    sans = [_san(h) for h in dict.fromkeys(["localhost", *hosts])]
    r_key, r_cert = _issue("router", "redbot-hil CA", ca_key, ca=False, sans=sans, days=days)
    _write(out / "router.key", _pem_key(r_key), secret=True)
    _write(out / "router.pem", _pem_cert(r_cert))

    listen = f"tls/{hosts[0]}:{int(port)}" if ":" not in hosts[0] else f"tls/[{hosts[0]}]:{int(port)}"
    prof = Profile(out_dir=out, ca=out / "ca.pem", router_json5=out / "router.json5", router_toml=out / "router.toml")
    dictionary = []
    for rid in robot_ids:
        for role in ROLES:
            name = subject_name(role, rid)
            k, c = _issue(name, "redbot-hil CA", ca_key, ca=False, sans=[_san(name)], days=days)
            _write(out / f"{name}.key", _pem_key(k), secret=True)
            _write(out / f"{name}.pem", _pem_cert(c))
            password = secrets.token_urlsafe(18)
            prof.passwords[name] = password
            dictionary.append(f"{name}:{password}")
            session = {"transport": {
                "link": {"tls": {"root_ca_certificate": str(ref / "ca.pem"), "enable_mtls": True,
                                 "connect_certificate": str(ref / f"{name}.pem"),
                                 "connect_private_key": str(ref / f"{name}.key"),
                                 "verify_name_on_connect": True}},
                "auth": {"usrpwd": {"user": name, "password": password}}}}
            prof.sessions[name] = _write(out / f"{name}.json5", json.dumps(session, indent=2) + "\n", secret=True)
            prof.roles[name] = _write(out / f"{name}.toml", (
                f"# {role} of robot {rid}: Zenoh client of the secured router (deploy/certs.py)\n"
                f"robot_id = {rid}\n\n[transport.zenoh]\nmode = \"client\"\nconnect = {_toml_list([listen])}\n"
                f"listen = []\nzenoh_config = {json.dumps(str(ref / f'{name}.json5'))}\n"))
    _write(out / "passwords.txt", "\n".join(dictionary) + "\n", secret=True)
    router = {"transport": {
        "link": {"tls": {"root_ca_certificate": str(ref / "ca.pem"), "enable_mtls": True,
                         "listen_certificate": str(ref / "router.pem"), "listen_private_key": str(ref / "router.key")}},
        "auth": {"usrpwd": {"dictionary_file": str(ref / "passwords.txt")}}},
        "access_control": access_control(robot_ids)}
    _write(prof.router_json5, json.dumps(router, indent=2) + "\n")
    _write(prof.router_toml, (
        "# Secured Zenoh router (deploy/certs.py): TLS with client certificates, user/password, ACL\n"
        f"[transport.zenoh]\nmode = \"router\"\nlisten = {_toml_list([listen])}\nconnect = []\n"
        f"zenoh_config = {json.dumps(str(ref / 'router.json5'))}\n"))
    return prof
