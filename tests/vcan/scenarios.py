"""Scenario drivers run on vcan0 (natively or inside the user-mode guest), one JSON result each.

`python scenarios.py NAME --channel CH --out FILE.json --workdir DIR`: starts the scenario's
processes (tests/vcan/roles.py, Debian's can-utils, the bridge), waits for them, ends every one
it started, and writes what each observed; the host-side test decides pass or fail from that.
"""
from __future__ import annotations

import argparse
import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import can

from common.ports import free_port

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]
ROLES = str(HERE / "roles.py")
PY = sys.executable
DBC = REPO / "bus" / "redbot.dbc"
CANTOOLS = [PY, "-m", "cantools"]
SYNC_ID = 0x7F2  # unknown function of robot 2: nobody's frame; marks "capture is running"
EXCHANGE_TICKS = 500   # x 2 frames (4 servos) = 1000 frames
CANDUMP_TICKS = 30
BRIDGE_TICKS = 50

# Injected with cansend (bytes made by cantools from the DBC, not by our codec):
GOOD = [
    ("SERVO_CMD_0", {"pulse0_us": 1234, "enable0": 1, "pulse1_us": 1800, "enable1": 0, "seq": 77, "stamp_us": 123456}),
    ("SERVO_CMD_1", {"pulse2_us": 700, "enable2": 1, "pulse3_us": 2300, "enable3": 1, "seq": 78, "stamp_us": 16777215}),
]
BAD_PULSE = ("SERVO_CMD_0", {"pulse0_us": 4000, "enable0": 1, "pulse1_us": 1500, "enable1": 1, "seq": 79, "stamp_us": 1})
BAD_SHORT = "011#DEADBE"            # servo command of robot 1 with 3 data bytes
BAD_UNKNOWN = "7F1#0102030405060708"  # robot 1, function code 0x7F: not a RedBot frame
# Bridge markers: robot 1 frames of an unknown function, so the bridge forwards them (it copies
# bytes, it does not decode) and the Zenoh subscriber (all of robot 1) gets them.
BRIDGE_START, BRIDGE_END, BRIDGE_BACK_END = "7F1#00", "7F1#01", "7F1#02"


class Procs:
    """Processes of one scenario; every one still running is killed and all are reaped on exit."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []

    def start(self, argv: list[str], **kw) -> subprocess.Popen:
        kw.setdefault("stdin", subprocess.DEVNULL)
        p = subprocess.Popen(argv, **kw)
        self.procs.append(p)
        return p

    def __enter__(self) -> "Procs":
        return self

    def __exit__(self, *exc: object) -> None:
        for p in self.procs:
            if p.poll() is None:
                p.kill()
            p.wait()


def wait_line(p: subprocess.Popen, word: str, who: str) -> None:
    """Block until process p prints `word` on a line; raise if it exits first."""
    assert p.stdout is not None
    for line in p.stdout:
        if line.strip() == word:
            return
    raise RuntimeError(f"{who} exited with code {p.wait()} before printing {word}")


def load(path: Path) -> dict:
    return json.loads(path.read_text()) if path.exists() else {}


def receiver(ps: Procs, a, out: Path, count: int) -> subprocess.Popen:
    rx = ps.start([PY, ROLES, "receive", "--channel", a.channel, "--count", str(count), "--out", str(out)],
                  stdout=subprocess.PIPE, text=True)
    wait_line(rx, "READY", "receiver")
    return rx


def sender(ps: Procs, a, out: Path, ticks: int) -> subprocess.Popen:
    return ps.start([PY, ROLES, "send", "--channel", a.channel, "--ticks", str(ticks), "--out", str(out)])


def sync_until(channel: str, marker: int, seen, what: str, attempts: int = 200) -> None:
    """Send SYNC_ID frames with data byte `marker` until seen() is true (the capture has them)."""
    with can.Bus(interface="socketcan", channel=channel) as bus:
        for _ in range(attempts):
            bus.send(can.Message(arbitration_id=SYNC_ID, data=bytes([marker]), is_extended_id=False))
            time.sleep(0.05)
            if seen():
                return
    raise RuntimeError(f"{what} did not see a sync frame after {attempts} tries")


# ---------------------------------------------------------------------------------------------


def exchange(a: argparse.Namespace) -> dict:
    """A sender process and a receiver process: 1000 command frames over the channel."""
    w = Path(a.workdir)
    with Procs() as ps:
        rx = receiver(ps, a, w / "rx.json", 2 * EXCHANGE_TICKS)
        tx = sender(ps, a, w / "tx.json", EXCHANGE_TICKS)
        rcs = {"tx_rc": tx.wait(), "rx_rc": rx.wait()}
    return {"ticks": EXCHANGE_TICKS, **rcs, **load(w / "tx.json"), **load(w / "rx.json")}


def parse_candump_log(text: str) -> list[list]:
    """[[can_id, hex]] of `candump -L` lines '(time) chan ID#HEX'."""
    out = []
    for line in text.splitlines():
        m = re.match(r"\(\d+\.\d+\)\s+\S+\s+([0-9A-Fa-f]+)#([0-9A-Fa-f]*)", line)
        if m:
            out.append([int(m.group(1), 16), m.group(2).lower()])
    return out


_DECODED = re.compile(r"::\s*(\w+)\((.*)\)\s*$")


def parse_cantools_decode(text: str) -> list[dict | str]:
    """One entry per `cantools decode --single-line -c` line: {name, signals} or the error text."""
    out: list[dict | str] = []
    for line in text.splitlines():
        m = _DECODED.search(line)
        if not m:
            out.append(line.split("::", 1)[-1].strip())
            continue
        sig = {}
        for part in m.group(2).split(","):
            k, v = part.split(":", 1)
            num = v.strip().split()[0]
            sig[k.strip()] = float(num) if "." in num else int(num)
        out.append({"name": m.group(1), "signals": sig})
    return out


def candump_cantools(a: argparse.Namespace) -> dict:
    """Our sender's frames captured by Debian's candump and decoded by `cantools decode` and our codec."""
    from bus.codec import decode, signals
    from bus.raw import RawFrame

    w = Path(a.workdir)
    log = w / "candump.log"
    with Procs() as ps:
        with open(log, "w") as f:
            dump = ps.start(["candump", "-L", a.channel], stdout=f)
            # start marker: candump is capturing; end marker (after the sender is done): it has
            # written everything before it (one socket queue, in order)
            sync_until(a.channel, 0, lambda: f"{SYNC_ID:03X}#00" in log.read_text(), "candump (start)")
            tx_rc = sender(ps, a, w / "tx.json", CANDUMP_TICKS).wait()
            sync_until(a.channel, 1, lambda: f"{SYNC_ID:03X}#01" in log.read_text(), "candump (end)")
            dump.send_signal(signal.SIGINT)
            dump_rc = dump.wait(timeout=10)
    frames = [fr for fr in parse_candump_log(log.read_text()) if fr[0] != SYNC_ID]
    text = "\n".join(f"(0.000000) {a.channel} {i:03X}#{h.upper()}" for i, h in frames) + "\n"
    dec = subprocess.run([*CANTOOLS, "decode", "--single-line", "-c", str(DBC)], input=text,
                         capture_output=True, text=True, timeout=60)
    codec = [{"can_id": i, "signals": signals(decode(RawFrame(i, bytes.fromhex(h))))} for i, h in frames]
    return {"tx_rc": tx_rc, "candump_rc": dump_rc, "cantools_rc": dec.returncode, "cantools_stderr": dec.stderr,
            "candump": frames, "cantools": parse_cantools_decode(dec.stdout), "codec": codec,
            **load(w / "tx.json")}


def cansend_inject(a: argparse.Namespace) -> dict:
    """cansend puts well-formed (cantools-encoded) and malformed frames; our receiver decodes/counts."""
    import cantools

    db = cantools.database.load_file(str(DBC))

    def frame(name: str, values: dict) -> str:
        m = db.get_message_by_name(name)
        return f"{m.frame_id:03X}#{m.encode(values).hex().upper()}"

    sequence = [frame(*GOOD[0]), BAD_SHORT, frame(*BAD_PULSE), BAD_UNKNOWN, frame(*GOOD[1])]
    w = Path(a.workdir)
    rcs = []
    with Procs() as ps:
        rx = receiver(ps, a, w / "rx.json", len(sequence))
        for fr in sequence:
            rcs.append(subprocess.run(["cansend", a.channel, fr], capture_output=True, text=True, timeout=30).returncode)
        rx_rc = rx.wait()
    return {"injected": sequence, "cansend_rcs": rcs, "rx_rc": rx_rc, **load(w / "rx.json")}




def bridge_command(channel: str, endpoints: list[str]) -> list[str]:
    """`redbot-hil bridge` for robot 1 between `channel` and Zenoh peers listening at `endpoints`."""
    connect = [arg for ep in endpoints for arg in ("--connect", ep)]
    return [PY, "-m", "redbot_hil", "bridge", "--robot-id", "1", "--channel", channel, "--interface", "socketcan",
            *connect]


def send_marker(channel: str, text: str) -> None:
    can_id, data = text.split("#")
    with can.Bus(interface="socketcan", channel=channel) as bus:
        bus.send(can.Message(arbitration_id=int(can_id, 16), data=bytes.fromhex(data), is_extended_id=False))


def bridge_zenoh(a: argparse.Namespace) -> dict:
    """Both directions through `redbot-hil bridge`, every process on this machine.

    CAN -> Zenoh: our sender on the channel, a Zenoh subscriber; a receiver on the channel
    records the CAN bus meanwhile: the bridge must not copy anything back (no loop, no
    duplicate). Start marker frames go out until one reaches the Zenoh side (the bridge is up),
    the end marker after the sender is done. Zenoh -> CAN: a Zenoh publisher (waits for the
    bridge's subscription) sends ticks and its own end marker; a receiver on the channel takes them.
    """
    import threading

    w = Path(a.workdir)
    ep_sub, ep_pub = (f"tcp/127.0.0.1:{free_port()}" for _ in range(2))
    with Procs() as ps:
        sub = ps.start([PY, ROLES, "zenoh-sub", "--listen", ep_sub, "--marker", BRIDGE_START, "--marker", BRIDGE_END,
                        "--out", str(w / "zenoh_rx.json")], stdout=subprocess.PIPE, text=True)
        pub = ps.start([PY, ROLES, "zenoh-pub", "--listen", ep_pub, "--ticks", str(BRIDGE_TICKS),
                        "--end-marker", BRIDGE_BACK_END, "--out", str(w / "zenoh_tx.json")],
                       stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
        wait_line(sub, "READY", "zenoh subscriber")
        wait_line(pub, "READY", "zenoh publisher")
        marker_seen = threading.Event()
        threading.Thread(target=lambda: (wait_line(sub, "MARKER", "zenoh subscriber"), marker_seen.set()),
                         daemon=True).start()
        with open(w / "bridge.out", "w") as out:
            bridge = ps.start(bridge_command(a.channel, [ep_sub, ep_pub]), stdout=out, stderr=subprocess.STDOUT)
            for _ in range(400):
                send_marker(a.channel, BRIDGE_START)
                if marker_seen.wait(0.1) or bridge.poll() is not None:
                    break
            if not marker_seen.is_set():
                raise RuntimeError(f"no marker frame reached the Zenoh side (bridge exit code {bridge.poll()}): "
                                   + (w / "bridge.out").read_text()[-2000:])
            # CAN -> Zenoh
            rx = receiver_until(ps, a, w / "can_rx.json", BRIDGE_END)
            tx_rc = sender(ps, a, w / "can_tx.json", BRIDGE_TICKS).wait()
            send_marker(a.channel, BRIDGE_END)
            sub_rc = sub.wait(timeout=60)
            rx_rc = rx.wait(timeout=60)
            # Zenoh -> CAN
            back = receiver_until(ps, a, w / "can_back.json", BRIDGE_BACK_END)
            pub.stdin.write("GO\n")
            pub.stdin.flush()
            pub_rc = pub.wait(timeout=60)
            back_rc = back.wait(timeout=60)
            bridge_alive = bridge.poll() is None
            bridge.send_signal(signal.SIGINT)
            try:
                bridge_rc = bridge.wait(timeout=10)
            except subprocess.TimeoutExpired:
                bridge_rc = None
    return {"endpoints": [ep_sub, ep_pub], "rcs": {"can_tx": tx_rc, "zenoh_rx": sub_rc, "can_rx": rx_rc,
                                                   "zenoh_tx": pub_rc, "can_back": back_rc},
            "bridge_alive": bridge_alive, "bridge_rc": bridge_rc,
            "bridge_output": (w / "bridge.out").read_text()[-3000:],
            "can_tx": load(w / "can_tx.json"), "zenoh_rx": load(w / "zenoh_rx.json"), "can_rx": load(w / "can_rx.json"),
            "zenoh_tx": load(w / "zenoh_tx.json"), "can_back": load(w / "can_back.json")}


def receiver_until(ps: Procs, a, out: Path, marker: str) -> subprocess.Popen:
    rx = ps.start([PY, ROLES, "receive", "--channel", a.channel, "--count", "1000000", "--until", marker,
                   "--out", str(out)], stdout=subprocess.PIPE, text=True)
    wait_line(rx, "READY", "CAN receiver")
    return rx


FREE_GAITS = {name: REPO / "controller" / "data" / f"gait_{name}_free.json" for name in ("2hz", "1p5hz", "1hz")}
WALK_S = 60


def walk_can(a: argparse.Namespace) -> dict:
    """The free planar RedBot walking over the CAN channel: `redbot-hil run --transport can`, three processes,
    WALK_S seconds in lock step with each bundled free gait. Not in real time: the guest's timing is not the
    host's (a 1 kHz tick in the user-mode kernel falls behind; the robot falls within a second)."""
    out = {}
    for gait, path in FREE_GAITS.items():
        cmd = [PY, "-m", "redbot_hil", "run", "--transport", "can", "--channel", a.channel, "--interface", "socketcan",
               "--params", str(path), "--root", "planar", "--mode", "lockstep", "--seconds", str(WALK_S), "--json",
               "--ready-timeout", "400"]   # the guest loads numba and MuJoCo slowly
        t0 = time.monotonic()
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=WALK_S * 4 + 500, stdin=subprocess.DEVNULL)
        out[gait] = {"rc": p.returncode, "wall_s": round(time.monotonic() - t0, 1), "stderr": p.stderr[-3000:],
                     "report": json.loads(p.stdout.strip().splitlines()[-1]) if p.returncode == 0 else None}
    return out


SCENARIOS = {"exchange": exchange, "walk_can": walk_can, "candump_cantools": candump_cantools, "cansend_inject": cansend_inject,
             "bridge_zenoh": bridge_zenoh}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("name", choices=sorted(SCENARIOS))
    p.add_argument("--channel", required=True)
    p.add_argument("--out", required=True)
    p.add_argument("--workdir", required=True)
    a = p.parse_args(argv)
    Path(a.workdir).mkdir(parents=True, exist_ok=True)
    result = SCENARIOS[a.name](a)
    Path(a.out).write_text(json.dumps(result))
    return 0


if __name__ == "__main__":
    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    sys.exit(main())
