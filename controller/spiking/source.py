"""Seed A's network as the controller's CPG (`--cpg ifa`, controller.cpgs): the parameter file
(controller.params, default the bundled 1.5 Hz human gait) stepped tick by tick.

The network keeps its parameter file's integration step dt_s: a controller tick is tick_period / dt_s
integration steps, which must be a whole number (else the file is refused, one line).
"""
from __future__ import annotations

from pathlib import Path

from common.config import Config
from common.errors import UsageError
from controller.cpgs import Cpg
from controller.feedback import feedback_from_dict
from controller.spiking.params import NetworkParams, ParamsError, bundled_params_path, load_params, period_of


def params_path(config: Config) -> Path:
    """The parameter file the config names (controller.params), else the bundled one."""
    return Path(config.controller.params) if config.controller.params else bundled_params_path()


def substeps(params: NetworkParams, tick_period_s: float) -> int:
    """Integration steps per controller tick; UsageError when the tick is not a whole number of them."""
    n = tick_period_s / params.dt_s
    k = round(n)
    if k < 1 or abs(n - k) > 1e-9 * max(1.0, n):
        raise UsageError(f"--params: the network's dt_s {params.dt_s * 1e3:g} ms does not divide the controller tick "
                         f"{tick_period_s * 1e3:g} ms (controller.tick_hz); evolve it at a step that does")
    return int(k)


def load(config: Config) -> NetworkParams:
    try:
        return load_params(params_path(config))
    except ParamsError as e:
        where = f"--params {config.controller.params}: " if config.controller.params else ""
        raise UsageError(f"{where}{e}") from None


def preflight(config: Config) -> None:
    substeps(load(config), config.controller.tick_period_s)


def build(config: Config) -> Cpg:
    return from_params(load(config), config)


def from_params(params: NetworkParams, config: Config) -> Cpg:
    """The CPG of one network (its file's `feedback` section included) at the config's tick."""
    from controller.spiking.stepper import NetworkStepper

    k = substeps(params, config.controller.tick_period_s)
    # the first step loads (or compiles) the numba kernels: done on a throwaway copy, not on a deadline
    warm = NetworkStepper(params, substeps=k)
    warm.step()
    warm.step_many(2)
    reflexes, startup = feedback_from_dict(params.feedback)
    return Cpg(source=NetworkStepper(params, substeps=k), servo_map=params.servo_map, servos=tuple(config.servos),
               params=params, period_s=period_of(params), reflexes=reflexes, startup=startup,
               report=lambda: {"cpg": "ifa", "substeps": k, "feedback": bool(params.feedback)})
