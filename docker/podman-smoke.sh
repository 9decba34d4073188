#!/bin/sh
# Build the image with Debian's podman from a locally bootstrapped Debian base, then run its
# filesystem as the image's user (router, plant, health checks) on loopback.
#   sudo sh docker/podman-smoke.sh            (needs: podman, debootstrap; root)
#   CA_BUNDLE=/etc/ssl/certs/ca-certificates.crt sudo -E sh docker/podman-smoke.sh   (TLS-intercepting proxy)
#
# Where an OCI runtime works, `podman run --rm localhost/redbot-hil:smoke router --help` is
# the real test. In the sandbox this was written in, crun and runc could not start a container
# (setrlimit RLIMIT_NOFILE/RLIMIT_NPROC denied), so the run step uses chroot into
# `podman image mount` with tmpfs where a container has its writable layer.
set -eu
cd "$(dirname "$0")/.."
BASE_DIR=${BASE_DIR:-/var/tmp/redbot-bookworm-rootfs}
BASE_IMG=localhost/debian-bookworm-min:smoke
IMG=localhost/redbot-hil:smoke
PORT=${PORT:-17601}

if ! podman image exists "$BASE_IMG"; then
  [ -x "$BASE_DIR/usr/bin/python3" ] || debootstrap --variant=minbase --include=python3,python3-pip,python3-venv \
    bookworm "$BASE_DIR" http://deb.debian.org/debian
  tar -C "$BASE_DIR" -c . | podman import - "$BASE_IMG"
fi
set -- --format docker --isolation=chroot --network=host --ignorefile docker/Dockerfile.dockerignore \
  --build-arg BASE="$BASE_IMG" -f docker/Dockerfile -t "$IMG"
if [ -n "${CA_BUNDLE:-}" ]; then
  set -- "$@" -v "$CA_BUNDLE:/etc/ssl/host-ca.crt:ro" --build-arg PIP_CERT=/etc/ssl/host-ca.crt
fi
podman build "$@" .

MNT=$(podman image mount "$IMG")
PIDS=""
cleanup() {
  for p in $PIDS; do kill -TERM "$p" 2>/dev/null || true; done
  sleep 2
  for p in $PIDS; do kill -KILL "$p" 2>/dev/null || true; done
  umount "$MNT/dev/shm" "$MNT/dev" "$MNT/proc" "$MNT/home/redbot" "$MNT/tmp" 2>/dev/null || true
  podman image unmount "$IMG" >/dev/null || true
}
trap cleanup EXIT INT TERM
mount --bind /proc "$MNT/proc"
mount --bind /dev "$MNT/dev"
mount -t tmpfs -o mode=1777 tmpfs "$MNT/dev/shm"
mount -t tmpfs -o uid=10001,gid=10001,mode=0755 tmpfs "$MNT/home/redbot"
mount -t tmpfs -o mode=1777 tmpfs "$MNT/tmp"
ENVV="PATH=/opt/venv/bin:/usr/bin:/bin HOME=/home/redbot NUMBA_CACHE_DIR=/home/redbot/.cache/numba MPLCONFIGDIR=/home/redbot/.cache/matplotlib"
# exec: the PID recorded is the role's own
start() { log=$1; shift; sh -c "exec chroot --userspec=10001:10001 '$MNT' /usr/bin/env -i $ENVV $*" >"$log" 2>&1 & PIDS="$! $PIDS"; }
inimg() { chroot --userspec=10001:10001 "$MNT" /usr/bin/env -i $ENVV "$@"; }

start /tmp/smoke-router.txt redbot-hil router --listen tcp/127.0.0.1:$PORT
sleep 10
grep -q "READY router" /tmp/smoke-router.txt
inimg redbot-hil health --role router --zenoh-mode client --connect tcp/127.0.0.1:$PORT --timeout 5
start /tmp/smoke-plant.txt redbot-hil plant --zenoh-mode client --connect tcp/127.0.0.1:$PORT
sleep 20
grep -q "READY plant" /tmp/smoke-plant.txt
inimg redbot-hil health --role plant --zenoh-mode client --connect tcp/127.0.0.1:$PORT --timeout 5
if inimg redbot-hil health --role controller --zenoh-mode client --connect tcp/127.0.0.1:$PORT --timeout 2; then
  echo "health check passed for a role that is not running" >&2; exit 1
fi
echo "podman-smoke: image built, router and plant ran as uid 10001, health checks answer"
