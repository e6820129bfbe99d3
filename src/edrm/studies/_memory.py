"""What a study keeps in memory, estimated before any work, and the refusal of a study that would not fit.

The budget is the one a single run's arrays have (:func:`edrm.simulation._options.memory_budget_bytes`: half the
memory available when the command starts); only what is counted differs. A study keeps per trial its seed, its
sampled parameters, its metrics, its status and reason and their copies in the result it returns (measured: about
500 to 620 bytes a trial for the paper's 12 parameters and 12 metrics, ``edrm montecarlo`` writing its files
included); :data:`BYTES_PER_VALUE` bytes per value kept leaves a margin above that.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from edrm.analysis import METRIC_KEYS
from edrm.errors import ConfigError
from edrm.simulation._options import ALWAYS_AFFORDABLE_BYTES, MEMORY_SHARE, _bytes_text, memory_budget_bytes

#: Bytes a study holds per value it keeps per trial (the value, its copy in the result, the columns and the file
#: written from them; measured about 17 to 21 per value for ``edrm montecarlo`` on the paper's arm).
BYTES_PER_VALUE = 24
#: Values a trial keeps beside its parameters and metrics: seed, index, status, reason, failure time, finished.
TRIAL_BOOKKEEPING_VALUES = 8
#: The least a worker process takes (Python, numpy and the compiled core loaded; measured 60 to 150 MiB each).
WORKER_PROCESS_BYTES = 64 * 2**20


def worker_part(processes: int, given: int | None = None) -> MemoryPart:
    """The share of ``processes`` local worker processes, started for ``--workers given`` (default: as many)."""
    shown = f" ({processes:,} processes started)" if given is not None and given != processes else ""
    return MemoryPart(
        "--workers", processes, WORKER_PROCESS_BYTES, f"a worker process{shown}", "give fewer --workers", given
    )


#: What a tuning keeps per training or held-out plant in each worker's cache: the sampled parameters, the core's
#: plant pack, the initial state (measured about 2.7 kB a trial with 3 gains, before the outcomes).
TUNE_PLANT_BYTES = 4096
#: What a tuning keeps per evaluation: its gains, its assessment and statistics, its history row (measured <= 2 kB).
TUNE_EVALUATION_BYTES = 4096


def trial_bytes(parameters: int, extra_values: int = 0) -> int:
    """Bytes a study keeps per trial with ``parameters`` sampled parameters and every metric (:data:`METRIC_KEYS`)."""
    return BYTES_PER_VALUE * (parameters + len(METRIC_KEYS) + TRIAL_BOOKKEEPING_VALUES + extra_values)


@dataclass(frozen=True)
class MemoryPart:
    """One share of a study's memory: ``count`` times ``bytes_each``, set by the option ``option``.

    Attributes
    ----------
    option : str
        The option that sets ``count``, as on the command line (``--trials``).
    count : int
        Its value (the processes a ``--workers`` value starts, the trials, the evaluations).
    bytes_each : float
        Bytes per unit of ``count``.
    what : str
        What each unit keeps, for the message ("each trial's sampled parameters and metrics").
    instead : str
        What to do instead when this part is the largest (default: the study's hint).
    given : int, optional
        The option's value as given, when it differs from ``count`` (``--workers`` above the trials).
    """

    option: str
    count: int
    bytes_each: float
    what: str
    instead: str = ""
    given: int | None = None


def require_study_memory(parts: Sequence[MemoryPart], *, study: str, hint: str) -> None:
    """Refuse, before any work, a study whose parts together would not fit in memory.

    Parameters
    ----------
    parts : sequence of MemoryPart
        Everything the study keeps that grows with an option.
    study : str
        The study, for the message ("a Monte Carlo study").
    hint : str
        What to do instead, for the message.

    Raises
    ------
    ConfigError
        Naming the option of the largest part, its value, what it keeps, the estimate, the budget
        (:func:`~edrm.simulation._options.memory_budget_bytes`) and the largest value that fits with the others.
    """
    total = sum(part.count * part.bytes_each for part in parts)
    if total <= ALWAYS_AFFORDABLE_BYTES:
        return
    budget = memory_budget_bytes()
    if total <= budget:
        return
    largest = max(parts, key=lambda part: part.count * part.bytes_each)
    others = total - largest.count * largest.bytes_each
    fits = int((budget - others) // largest.bytes_each)
    if fits > 0:
        most = f"at most {fits:,} fit with the other options as they are"
    else:
        named = ", ".join(f"{p.option} {p.count:,}" for p in parts if p is not largest and p.count)
        most = f"{named} alone take {_bytes_text(others)}"
    value = largest.count if largest.given is None else largest.given
    raise ConfigError(
        f"{largest.option}: {value:,} is not allowed: {study} keeps {largest.what} in memory (about "
        f"{_bytes_text(largest.bytes_each)} each), {_bytes_text(total)} in all, more than it may use "
        f"({_bytes_text(budget)}, {MEMORY_SHARE:.0%} of the memory available now); {most}; {largest.instead or hint}"
    )
