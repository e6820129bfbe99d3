"""Exceptions raised by edrm.

Every error edrm raises on purpose derives from :class:`EdrmError`, so a caller can tell
"the input or the simulated system is wrong" from a bug.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = [
    "AnimationError",
    "ConfigError",
    "DivergenceError",
    "EdrmError",
    "SimulationError",
    "SingularityError",
    "StudyError",
    "StudyInterrupted",
    "SweepError",
    "WorkspaceError",
]


class EdrmError(Exception):
    """Base class of all errors raised deliberately by edrm."""


class ConfigError(EdrmError, ValueError):
    """A parameter, option or scenario file is invalid.

    The message names the field, the value given and what is allowed.
    """


class AnimationError(EdrmError, RuntimeError):
    """The encoder of an animation (ffmpeg) could not be started or failed; the message holds what it said."""


class WorkspaceError(EdrmError, ValueError):
    """A task-space point cannot be reached by the arm (inverse kinematics has no solution)."""


class SimulationError(EdrmError, RuntimeError):
    """A simulation stopped before its horizon.

    Attributes
    ----------
    time : float
        Simulated time at which the run stopped, s.
    state : numpy.ndarray
        Plant state at that time (q, q', and the armature currents when L > 0).
    partial_result : object or None
        The :class:`~edrm.simulation.SimulationResult` of the samples logged before the stop,
        so that nothing already computed is lost.
    """

    def __init__(self, reason: str, *, time: float, state: Any, partial_result: Any = None) -> None:
        self.reason = reason
        self.time = float(time)
        self.state = np.array(state, dtype=float, copy=True)
        self.partial_result = partial_result
        state_text = np.array2string(self.state, precision=6, separator=", ")
        super().__init__(f"{reason} at t = {self.time:.6g} s; state = {state_text}")


class DivergenceError(SimulationError):
    """The plant state became non-finite or a joint speed exceeded the runaway limit."""


class SingularityError(SimulationError):
    """The task-space Jacobian became (nearly) singular: Assumption 1 of the paper is violated."""


class StudyError(EdrmError, RuntimeError):
    """A chunk of a study failed on its worker.

    Its task raised (a bug), or Dask gave up on it because the workers running it kept dying. A trial
    that diverges is not this: it is a row with its reason. The message names the chunk's trials.
    """


class SweepError(StudyError):
    """A chunk of a sweep failed (see :class:`StudyError`).

    The message names the cell (index and values) and the trials; the chunks already stored are kept, so a
    rerun into the same folder resumes.
    """


class StudyInterrupted(KeyboardInterrupt):
    """A long study (Monte Carlo, comparison, benchmark) was interrupted (Ctrl-C, SIGINT).

    It derives from :class:`KeyboardInterrupt`, so code that does not catch it stops as on any
    Ctrl-C; a caller that does catch it gets what was finished.

    Attributes
    ----------
    partial : object
        What was complete when the interrupt arrived: a :class:`~edrm.studies.MonteCarloResult`
        holding only the finished trials, a :class:`~edrm.studies.ComparisonResult`, or the
        benchmark's dict of the numbers measured so far.
    """

    def __init__(self, message: str, *, partial: Any = None) -> None:
        super().__init__(message)
        self.partial = partial
