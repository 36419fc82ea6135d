"""The reference flight loop in Python: any control law, any backend.

Controllers run every ``1 / control_rate`` seconds and their commands are held over the
control period (zero-order hold); the plant is integrated by RK4 at ``plant_dt`` in between.
The law runs on plain Python floats (:data:`slungload.control.ops.FLOAT`): a NumPy call costs
about a microsecond, the whole law for one quadrotor a few. The compiled loop
(:mod:`slungload.flight.kernel`) runs the same law generated as C and is tested against this one.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from slungload.control.ops import FLOAT
from slungload.flight.peaks import PeakTracker
from slungload.flight.plant import Plant
from slungload.flight.setup import FlightSetup
from slungload.integrate import NonFiniteStateError


class FlightDivergedError(NonFiniteStateError):
    """The state stopped being finite at plant step ``step``; what was flown before is kept.

    Attributes
    ----------
    step : int
        First plant step (1-based: after that many RK4 steps) whose state is not finite.
    t : float
        Its time [s].
    where : list of str
        The state slots that are not finite there.
    log, states : numpy.ndarray
        The law's log rows and the output samples up to the last finite state.
    peaks : PeakTracker
        Extremes over every plant step up to the divergence.
    result : object
        Set by :func:`slungload.flight.simulate.simulate`: the partial flight result.
    """

    def __init__(self, message: str, source: str | None, *, step: int, t: float,
                 where: list[str], log: np.ndarray, states: np.ndarray, peaks: PeakTracker):
        super().__init__(message, source)
        self.step, self.t, self.where = step, t, where
        self.log, self.states, self.peaks = log, states, peaks
        self.result: object | None = None


def diverged(setup: FlightSetup, step: int, x: np.ndarray, log: np.ndarray,
             states: np.ndarray, peaks: PeakTracker) -> FlightDivergedError:
    """The error of a flight whose state stopped being finite after plant step ``step``.

    ``log`` and ``states`` are the full buffers; the rows kept are those of the control steps
    before the one whose plant step diverged (``(step - 1) // substeps``, inclusive).
    """
    s = setup.scenario
    t = step * s.plant_dt
    k = (step - 1) // s.substeps
    names = setup.model.layout.state_names
    where = [names[i] for i in np.flatnonzero(~np.isfinite(x))]
    shown = ", ".join(where[:6]) + (f" and {len(where) - 6} more" if len(where) > 6 else "")
    return FlightDivergedError(
        f"state is not finite at t = {t:.6g} s ({shown}): the formation diverged (rotor "
        "limits, an aggressive profile or a too large plant_dt); the flight up to "
        f"t = {k / s.control_rate:.6g} s is kept", s.source, step=step, t=t, where=where,
        log=log[:k + 1], states=states[:k // s.output_every + 1], peaks=peaks)


def fly(setup: FlightSetup, progress: Callable[[float], None] | None = None
        ) -> tuple[np.ndarray, np.ndarray, PeakTracker]:
    """Fly ``setup`` with the law on floats.

    Parameters
    ----------
    setup : FlightSetup
        From :func:`slungload.flight.setup.prepare`.
    progress : callable, optional
        Called with the simulated time at every output sample.

    Returns
    -------
    log : numpy.ndarray
        ``(control_steps + 1, law.log.size)``: the law's log row of every step.
    states : numpy.ndarray
        Plant states at the output samples.
    peaks : PeakTracker
        Tension and stretch extremes over every plant step (:mod:`slungload.flight.peaks`).

    Raises
    ------
    FlightDivergedError
        When the state stops being finite (checked after every plant step).

    """
    s, law = setup.scenario, setup.law
    n, every, h = s.control_steps, s.output_every, 1.0 / s.control_rate
    plant = Plant(setup.model, setup.params, setup.x0, s.plant_dt, s.substeps)
    p = law.parameters.unpack(law.parameter_values.tolist())
    table = setup.table.tolist()
    memory = setup.memory.tolist()
    delay = setup.delay_line()
    states = np.empty((n // every + 1, setup.model.layout.nx))
    log = np.empty((n + 1, law.log.size))
    peaks = PeakTracker.of(setup.model, setup.params)
    u = plant.u
    for k in range(n + 1):
        xs = plant.x.tolist()
        if k % every == 0:
            states[k // every] = plant.x
            if progress is not None:
                progress(k * h)
        pos, vel = plant.kinematics()
        delay.advance(k, memory)
        u[:], memory, row = law.step(FLOAT, k * h, xs, pos, vel, table[k], memory, p)
        log[k] = row
        # Every plant step's state once, with the input applied from it on (as the samples):
        # a period's last state is taken at the next control step, with the new input.
        peaks.update(setup.model, plant.x, u, setup.params, k * s.substeps)
        for j in range(1, s.substeps + 1 if k < n else 1):
            plant.advance(1)
            step = k * s.substeps + j
            if not np.isfinite(plant.x).all():
                raise diverged(setup, step, plant.x, log, states, peaks)
            if j < s.substeps:
                peaks.update(setup.model, plant.x, u, setup.params, step)
    return log, states, peaks
