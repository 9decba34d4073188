"""Reference joint-angle profiles: the bundled human curve (controller/data, see data/SOURCE.md) or a user CSV.

A CSV has a header with at least `gait_cycle_percent`, `hip_flexion_deg`, `knee_flexion_deg` (degrees,
flexion positive) and rows covering one cycle, percent ascending within [0, 100]. Seed A scores one period
at n = 67 samples (one 1.5 Hz period at 100 Hz); `resample` does that, treating the cycle as periodic.
"""
from __future__ import annotations

import csv
import dataclasses
import io
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

REQUIRED_COLUMNS = ("gait_cycle_percent", "hip_flexion_deg", "knee_flexion_deg")
HUMAN_CSV = "human_gait_sagittal.csv"


class GaitDataError(ValueError):
    """A gait CSV is missing, empty or malformed; the message names the file, row or column."""


@dataclass(frozen=True)
class GaitProfile:
    percent: np.ndarray
    hip_deg: np.ndarray
    knee_deg: np.ndarray
    source: str

    def resample(self, n: int = 67) -> tuple[np.ndarray, np.ndarray]:
        """(hip, knee) at cycle fractions k/n, k = 0..n-1, by periodic linear interpolation."""
        pct = self.percent
        hip, knee = self.hip_deg, self.knee_deg
        if pct[-1] >= 100.0 and pct[0] <= 0.0:  # 100 % repeats 0 %: keep one of them
            pct, hip, knee = pct[:-1], hip[:-1], knee[:-1]
        x = np.arange(n) * 100.0 / n
        return np.interp(x, pct, hip, period=100.0), np.interp(x, pct, knee, period=100.0)


def parse_gait_csv(text: str, source: str) -> GaitProfile:
    """Validate and parse CSV text (see module docstring)."""
    if not text.strip():
        raise GaitDataError(f"gait CSV {source}: file is empty")
    reader = csv.reader(io.StringIO(text))
    header = [h.strip() for h in next(reader)]
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise GaitDataError(f"gait CSV {source}: missing column(s) {missing}; header is {header}")
    cols = [header.index(c) for c in REQUIRED_COLUMNS]
    rows = []
    for line_no, row in enumerate(reader, start=2):
        if not row or all(not x.strip() for x in row):
            continue
        vals = []
        for c, name in zip(cols, REQUIRED_COLUMNS):
            try:
                v = float(row[c])
            except (IndexError, ValueError):
                raise GaitDataError(f"gait CSV {source}: line {line_no} column {name!r} is not a number: "
                                    f"{row[c] if c < len(row) else '<missing>'!r}") from None
            if not np.isfinite(v):
                raise GaitDataError(f"gait CSV {source}: line {line_no} column {name!r} is not finite")
            vals.append(v)
        rows.append(vals)
    if len(rows) < 3:
        raise GaitDataError(f"gait CSV {source}: needs at least 3 data rows, got {len(rows)}")
    arr = np.array(rows)
    pct = arr[:, 0]
    if np.any(np.diff(pct) <= 0):
        raise GaitDataError(f"gait CSV {source}: column 'gait_cycle_percent' must be strictly ascending")
    if pct[0] < 0 or pct[-1] > 100:
        raise GaitDataError(f"gait CSV {source}: column 'gait_cycle_percent' must lie within [0, 100]")
    return GaitProfile(pct, arr[:, 1], arr[:, 2], source)


def load_gait_csv(path: str | Path) -> GaitProfile:
    """A user profile CSV; a missing file is a GaitDataError naming it."""
    p = Path(path)
    try:
        text = p.read_text()
    except OSError as e:
        raise GaitDataError(f"gait CSV {str(p)!r}: cannot read ({e.strerror})") from None
    return dataclasses.replace(parse_gait_csv(text, repr(str(p))), source=str(p))   # quoted in messages only


def human_profile() -> GaitProfile:
    """The bundled measured adult curve (Fukuchi, Fukuchi & Duarte 2018, PeerJ 6:e4640, CC BY 4.0)."""
    text = (resources.files("controller") / "data" / HUMAN_CSV).read_text()
    return parse_gait_csv(text, f"controller/data/{HUMAN_CSV}")


def load_profile(spec: str) -> GaitProfile:
    """'human' for the bundled curve, otherwise a CSV path; its source is the spec (what load_profile reloads)."""
    return dataclasses.replace(human_profile() if spec == "human" else load_gait_csv(spec), source=spec)
