"""The named choices of the seed B pipeline, as plain data, so the command line lists them without
importing the numerical modules (SciPy)."""
from __future__ import annotations

CONVENTIONS = ("guarded", "ds_hull_toe")
"""Support-region conventions of the ZMP check (controller.matsuoka.zmp; SEED-NOTES B5)."""

CMAC_INPUTS = {
    "state": ("(u_f - u_e, its derivative) of each joint's oscillator. Default [C]: with f = sin the output "
              "y = sin u_f - sin u_e has caps (|u| > pi/2) where y returns to +-2 with dy/dt = 0 twice per cap, "
              "so (y, dy/dt) names two phases ~12 deg of plan apart and no CMAC can map it (the seed's input gives "
              "5-9 deg test RMSE at Q = 100); the inner-state difference is the same oscillation without caps"),
    "output": "(y, dy/dt), the seed's literal input; reported beside the default in every run",
}
