# One image for every role: router, controller, plant, supervisor, bridge (redbot-hil <role>).
#   docker build -f docker/Dockerfile -t redbot-hil .            (context: the repository root)
#   docker build --build-arg BASE=python:3.12-slim-bookworm ...  (any Debian-based Python >= 3.11)
ARG BASE=python:3.11-slim-bookworm
FROM ${BASE}

# MuJoCo needs no GL to simulate; rendering (run --video) is not offered in the image.
# A venv: works on python:* images and on plain Debian (python3, python3-venv; PEP 668).
ENV PYTHONDONTWRITEBYTECODE=1 PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1 PATH=/opt/venv/bin:$PATH
# Behind a TLS-intercepting proxy: --build-arg PIP_CERT=/path/in/build (mount the CA bundle with
# `podman build -v HOSTCA:/path:ro`); unset by default.
ARG PIP_CERT
WORKDIR /opt/redbot-hil
COPY pyproject.toml README.md ./
COPY bus ./bus
COPY controller ./controller
COPY plant ./plant
COPY supervisor ./supervisor
COPY fmu ./fmu
COPY redbot_hil ./redbot_hil
RUN python3 -m venv /opt/venv \
 && pip install . \
 && useradd --create-home --uid 10001 --user-group redbot \
 && mkdir -p /data /certs && chown redbot:redbot /data

USER redbot
# numba's cache=True needs a writable cache: site-packages is root's (found running the image).
ENV NUMBA_CACHE_DIR=/home/redbot/.cache/numba MPLCONFIGDIR=/home/redbot/.cache/matplotlib
# ROLE: which status the health check waits for (router: a session to REDBOT_CONNECT opens);
# REDBOT_CONFIG: optional profile (e.g. /certs/plant-1.toml from `redbot-hil certs --refer-dir /certs`).
ENV ROLE=router REDBOT_ROBOT_ID=1 REDBOT_CONNECT=tcp/127.0.0.1:7447 REDBOT_CONFIG=
HEALTHCHECK --interval=15s --timeout=10s --start-period=90s --retries=3 \
  CMD redbot-hil health --role "$ROLE" --robot-id "$REDBOT_ROBOT_ID" ${REDBOT_CONFIG:+--config "$REDBOT_CONFIG"} --zenoh-mode client --connect "$REDBOT_CONNECT" --timeout 5
ENTRYPOINT ["redbot-hil"]
CMD ["router", "--listen", "tcp/0.0.0.0:7447"]
