"""Arrival statistics of the paper's results: ⟨T(t)⟩, ⟨T|t,Δ⟩, P^>(T), exponential tails, control maps.

Definitions (paper, section "Results" and the naive-swimmer subsection):

- T, the arrival (travel) time, is the time from a swimmer's release at L/3
  from its target to its arrival within L/50 of it.
- ⟨T(t)⟩ = (1/N(t)) Σ_i T_i over the N(t) swimmers arriving at instant t.
- ⟨T|t,Δ⟩ = (1/Δ) ∫_t^{t+Δ} ⟨T(τ)⟩ dτ, with Δ = 10 τ_Ω in the paper.
  Arrivals are discrete, so ⟨T(τ)⟩ exists only at arrival instants. The
  default estimator here is the arrival-weighted mean over all arrivals in
  [t, t+Δ), Σ T_i / N; the paper's time average of instantaneous means
  (each arrival instant, or each bin of width δτ, weighted equally) is
  available with ``time_average=True``. Both are ≤ t + Δ when every swimmer
  was released at time ≥ 0, which is the early growth the paper points out.
- P^>(T) = ∫_T^∞ ℘(τ) dτ, the complementary cumulative distribution, whose
  exponential tail P^> ~ exp(−T/⟨T⟩) is the trapping signature; ⟨T⟩ of a
  strategy is ⟨T|t→∞,Δ⟩, the mean over arrivals after the learning transient.

Censoring. Every mean over arrivals here (:func:`steady_state_mean`,
:func:`mean_with_confidence` of a window's T) is a *window mean, censored
trips excluded*: trips still running at the end of the run never count, so it
is biased low when trips are not short against the run. The censoring-aware
estimators — Kaplan–Meier P^>(T) with Greenwood bands, the restricted mean,
the Kaplan–Meier mean with an exponential tail, the rate-based (Little's law)
⟨T⟩ and a block bootstrap — live in :mod:`.survival` and are re-exported here.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from .columns import ColumnStore
from .params import Parameter
from .survival import (Estimate, SurvivalCurve, Trips, fleet_trips, kaplan_meier,  # noqa: F401 (re-export)
                       km_mean, rate_based_mean, restricted_mean)

MASTER = SMART = 0
SLAVE = 1
NAIVE = 2
ARRIVING_POPULATIONS: tuple[int, ...] = (MASTER, NAIVE)

PARAMETERS: tuple[Parameter, ...] = (
    Parameter("window_tau_omega", 10.0, "averaging window Δ of ⟨T|t,Δ⟩ in units of τ_Ω "
              "(paper: Δ = 10 τ_Ω)", unit="tau_omega", low=0.0, low_open=True),
    Parameter("tail_start_quantile", 0.5, "quantile of T above which P^>(T) is fitted by an exponential",
              low=0.0, high=1.0, high_open=True),
    Parameter("confidence", 0.95, "confidence level of the interval on ⟨T⟩", low=0.0, high=1.0,
              low_open=True, high_open=True),
)

_ARRIVAL_COLUMNS: dict[str, Any] = {
    "swimmer_id": np.uint64,
    "population": np.int8,
    "release_time": np.float64,
    "arrival_time": np.float64,
}


class ArrivalLog:
    """Every arrival: swimmer id, population (0 smart/master, 2 naive), release and arrival time.

    Slaves (population 1) never enter the statistics: they exist only to
    reward their master, so appending one is an error. Appends are vectorised
    and amortised O(1); the columns come back as arrays.
    """

    def __init__(self, capacity: int = 1024) -> None:
        self._columns = ColumnStore(_ARRIVAL_COLUMNS, capacity)

    def __len__(self) -> int:
        return len(self._columns)

    def append(self, swimmer_id: np.ndarray, population: np.ndarray | int, release_time: np.ndarray,
               arrival_time: np.ndarray) -> None:
        """Record a batch of arrivals (scalars broadcast against the batch)."""
        swimmer_id = np.atleast_1d(np.asarray(swimmer_id))
        if swimmer_id.size and np.issubdtype(swimmer_id.dtype, np.signedinteger) and np.any(swimmer_id < 0):
            raise ValueError("swimmer ids must be non-negative")
        columns = np.broadcast_arrays(swimmer_id.astype(np.uint64), np.asarray(population, np.int64),
                                      np.asarray(release_time, np.float64),
                                      np.asarray(arrival_time, np.float64))
        swimmer_id, population, release_time, arrival_time = (np.ravel(c) for c in columns)
        if not np.all((population == MASTER) | (population == NAIVE)):     # ARRIVING_POPULATIONS
            raise ValueError(f"arrival populations must be {MASTER} (smart) or {NAIVE} (naive); "
                             "slaves never arrive in the statistics")
        if np.any(arrival_time < release_time):
            raise ValueError("an arrival precedes its release: travel time T would be negative")
        self._columns.append(dict(zip(_ARRIVAL_COLUMNS, (swimmer_id, population, release_time,
                                                          arrival_time))))

    # the columns, as views of the log's arrays (no copy)
    swimmer_id = property(lambda self: self._columns.view("swimmer_id"))
    population = property(lambda self: self._columns.view("population"))
    release_time = property(lambda self: self._columns.view("release_time"))
    arrival_time = property(lambda self: self._columns.view("arrival_time"))

    @property
    def travel_time(self) -> np.ndarray:
        """T = arrival time − release time."""
        return self.arrival_time - self.release_time

    def of_population(self, population: int) -> tuple[np.ndarray, np.ndarray]:
        """(arrival_time, T) of one population, in recording order."""
        mask = self.population == population
        return self.arrival_time[mask], self.travel_time[mask]

    def to_arrays(self) -> dict[str, np.ndarray]:
        return self._columns.arrays()

    @classmethod
    def from_arrays(cls, data: Any) -> "ArrivalLog":
        log = cls(capacity=max(1, len(data["swimmer_id"])))
        log.append(data["swimmer_id"], data["population"], data["release_time"], data["arrival_time"])
        return log

    def save(self, path: str | Path) -> None:
        """Write to ``.csv`` (header, full float precision) or otherwise to npz."""
        path = Path(path)
        arrays = self.to_arrays()
        if path.suffix.lower() == ".csv":
            with path.open("w", newline="") as handle:
                writer = csv.writer(handle)
                writer.writerow(list(_ARRIVAL_COLUMNS))
                for row in zip(*(arrays[name].tolist() for name in _ARRIVAL_COLUMNS)):
                    writer.writerow([repr(v) if isinstance(v, float) else v for v in row])
        else:
            np.savez(path, **arrays)

    @classmethod
    def load(cls, path: str | Path) -> "ArrivalLog":
        """Read a log written by :meth:`save` (CSV or npz)."""
        path = Path(path)
        if path.suffix.lower() == ".csv":
            with path.open(newline="") as handle:
                rows = list(csv.DictReader(handle))
            data = {"swimmer_id": np.array([int(r["swimmer_id"]) for r in rows], np.uint64),
                    "population": np.array([int(r["population"]) for r in rows], np.int64),
                    "release_time": np.array([float(r["release_time"]) for r in rows], np.float64),
                    "arrival_time": np.array([float(r["arrival_time"]) for r in rows], np.float64)}
            return cls.from_arrays(data)
        with np.load(path, allow_pickle=False) as data:
            return cls.from_arrays({name: data[name] for name in _ARRIVAL_COLUMNS})


def _sorted_by_arrival(arrival_time: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    arrival_time = np.asarray(arrival_time, dtype=np.float64).ravel()
    T = np.asarray(T, dtype=np.float64).ravel()
    if arrival_time.shape != T.shape:
        raise ValueError(f"arrival_time and T differ in length: {arrival_time.size} vs {T.size}")
    order = np.argsort(arrival_time, kind="stable")
    return arrival_time[order], T[order]


def mean_arrival_time(arrival_time: np.ndarray, T: np.ndarray, t_edges: np.ndarray) -> np.ndarray:
    """⟨T(t)⟩ per arrival-time bin [t_edges[k], t_edges[k+1]); NaN where nobody arrived.

    With bins one time step wide this is the paper's instantaneous mean
    (1/N(t)) Σ T_i.
    """
    t_edges = np.asarray(t_edges, dtype=np.float64)
    if t_edges.ndim != 1 or t_edges.size < 2 or np.any(np.diff(t_edges) <= 0):
        raise ValueError("t_edges must be at least two strictly increasing times")
    arrival_time, T = _sorted_by_arrival(arrival_time, T)
    cumulative = np.concatenate([[0.0], np.cumsum(T)])
    bounds = np.searchsorted(arrival_time, t_edges, side="left")
    counts = np.diff(bounds)
    sums = cumulative[bounds[1:]] - cumulative[bounds[:-1]]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)


def windowed_mean_arrival_time(arrival_time: np.ndarray, T: np.ndarray, times: np.ndarray, delta: float,
                               *, time_average: bool = False, bin_width: float | None = None) -> np.ndarray:
    """⟨T|t,Δ⟩ for each t in ``times``: the mean arrival time over arrivals in [t, t+Δ).

    Default (``time_average=False``): the arrival-weighted mean Σ T_i / N over
    every arrival in the window, the unbiased estimator of the mean of T over
    the window. ``time_average=True``: the paper's (1/Δ) ∫ ⟨T(τ)⟩ dτ read as
    the average of instantaneous means ⟨T(τ)⟩ over the instants τ of the window
    at which somebody arrived (each distinct arrival time, or each bin
    [t + jδτ, t + (j+1)δτ) when ``bin_width`` = δτ is given, counts once).
    NaN where the window holds no arrival. Cost O((N + M) log N).
    """
    if not delta > 0:
        raise ValueError(f"window delta = {delta!r} must be positive")
    times = np.asarray(times, dtype=np.float64)
    arrival_time, T = _sorted_by_arrival(arrival_time, T)
    if not time_average:
        cumulative = np.concatenate([[0.0], np.cumsum(T)])
        lo = np.searchsorted(arrival_time, times, side="left")
        hi = np.searchsorted(arrival_time, times + delta, side="left")
        counts = hi - lo
        sums = cumulative[hi] - cumulative[lo]
        return np.where(counts > 0, sums / np.maximum(counts, 1), np.nan)
    out = np.full(times.shape, np.nan)
    for k, t in np.ndenumerate(times):
        lo, hi = np.searchsorted(arrival_time, [t, t + delta], side="left")
        if hi == lo:
            continue
        window_t, window_T = arrival_time[lo:hi], T[lo:hi]
        if bin_width is None:
            _, group = np.unique(window_t, return_inverse=True)
        else:
            if not bin_width > 0:
                raise ValueError(f"bin_width = {bin_width!r} must be positive")
            _, group = np.unique(np.floor((window_t - t) / bin_width).astype(np.int64), return_inverse=True)
        sums = np.bincount(group, weights=window_T)
        counts = np.bincount(group)
        out[k] = float(np.mean(sums / counts))
    return out


def ccdf(T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Empirical P^>(T): sorted T and the fraction of samples ≥ each value.

    The fraction includes the point itself, so the first value is 1, the last
    1/n, and every point can be drawn on a logarithmic axis; tied values share
    one probability.
    """
    T_sorted = np.sort(np.asarray(T, dtype=np.float64).ravel())
    n = T_sorted.size
    if n == 0:
        return T_sorted, np.zeros(0)
    first_index = np.searchsorted(T_sorted, T_sorted, side="left")
    return T_sorted, (n - first_index) / n


def fit_exponential_tail(T: np.ndarray, tail_start_quantile: float = 0.5,
                         confidence: float = 0.95) -> dict[str, float]:
    """Fit P^>(T) ≈ A exp(−rate T) above the ``tail_start_quantile`` of the sample.

    The threshold T0 is an order statistic T_(k) of the sample; by Rényi's
    representation the excesses T_(j) − T0, j > k, of exponential data are an
    iid Exp(rate) sample, so the maximum-likelihood τ = 1/rate is their mean
    (unbiased), with the exact interval from 2 m τ̂ / τ ~ χ²(2m), m the tail
    count. A = (m/n) exp(rate T0) matches P^>(T0). As a check, ``rate_lsq``
    and ``amplitude_lsq`` come from a least-squares line through
    log P^>(T) of the tail points. ``mean`` is ⟨T⟩ of the whole sample: the
    paper's collapse P^> ~ exp(−T/⟨T⟩) means tau ≈ mean.
    """
    if not 0.0 <= tail_start_quantile < 1.0:
        raise ValueError(f"tail_start_quantile = {tail_start_quantile!r} must lie in [0, 1)")
    T_sorted = np.sort(np.asarray(T, dtype=np.float64).ravel())
    n = T_sorted.size
    k = min(int(np.floor(tail_start_quantile * n)), n - 3)
    if k < 0:
        raise ValueError(f"an exponential-tail fit needs at least 3 arrival times, got {n}")
    T0 = T_sorted[k]
    tail = T_sorted[k + 1:]
    m = tail.size
    tau = float(np.mean(tail - T0))
    if not tau > 0:
        raise ValueError("the tail has no spread: all tail arrival times are equal")
    rate = 1.0 / tau
    alpha = 1.0 - confidence
    from scipy import stats as scipy_stats  # here, not at the top: ≈ 1 s of import a node need not pay
    chi_low, chi_high = scipy_stats.chi2.ppf([alpha / 2, 1 - alpha / 2], 2 * m)
    _, P = ccdf(T_sorted)
    slope, intercept = np.polyfit(tail, np.log(P[k + 1:]), 1)
    return {
        "rate": rate,
        "tau": tau,
        "amplitude": float(m / n * np.exp(rate * T0)),
        "rate_low": float(chi_low / (2 * m * tau)),
        "rate_high": float(chi_high / (2 * m * tau)),
        "rate_lsq": float(-slope),
        "amplitude_lsq": float(np.exp(intercept)),
        "fit_start": float(T0),
        "fit_end": float(T_sorted[-1]),
        "n_tail": int(m),
        "n": int(n),
        "mean": float(np.mean(T_sorted)),
    }


def collapse(T: np.ndarray) -> np.ndarray:
    """T / ⟨T⟩: the paper's inset, where P^>(T/⟨T⟩) of different (Ṽ_s, B̃) fall on exp(−x)."""
    T = np.asarray(T, dtype=np.float64)
    return T / np.mean(T)


def t_interval(values: Any, confidence: float = 0.95) -> tuple[float, float, float]:
    """(mean, low, high): the Student-t interval of the mean of ``values``, taken as i.i.d. (e.g. one
    value per seed). Non-finite values are left out; fewer than two give a NaN interval."""
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(np.mean(v))
    if v.size < 2:
        return mean, math.nan, math.nan
    from scipy import stats as scipy_stats  # here, not at the top: ≈ 1 s of import a node need not pay
    half = float(scipy_stats.t.ppf(0.5 + confidence / 2, v.size - 1) * np.std(v, ddof=1) / math.sqrt(v.size))
    return mean, mean - half, mean + half


def mean_with_confidence(T: np.ndarray, confidence: float = 0.95, *, method: str = "t",
                         rng: np.random.Generator | None = None,
                         n_bootstrap: int = 2000) -> tuple[float, float, float]:
    """(⟨T⟩, low, high): Student-t interval, or a percentile bootstrap with the caller's generator."""
    T = np.asarray(T, dtype=np.float64).ravel()
    if T.size < 2:
        raise ValueError(f"a confidence interval needs at least 2 values, got {T.size}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence!r} must lie in (0, 1)")
    mean = float(np.mean(T))
    alpha = 1.0 - confidence
    if method == "t":
        return t_interval(T, confidence)
    if method == "bootstrap":
        if rng is None:
            raise ValueError("the bootstrap needs a numpy.random.Generator (rng=...)")
        means = np.empty(n_bootstrap)
        chunk = max(1, min(n_bootstrap, 2_000_000 // T.size))
        for start in range(0, n_bootstrap, chunk):
            stop = min(start + chunk, n_bootstrap)
            means[start:stop] = T[rng.integers(0, T.size, size=(stop - start, T.size))].mean(axis=1)
        low, high = np.quantile(means, [alpha / 2, 1 - alpha / 2])
        return mean, float(low), float(high)
    raise ValueError(f"unknown method {method!r}: 't' or 'bootstrap'")


def control_map_history(snapshot_steps: np.ndarray, q_snapshots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(steps, maps (n, S)): the greedy action per state in each Q snapshot (ties to action 0 = T̂)."""
    steps = np.asarray(snapshot_steps, dtype=np.int64).ravel()
    q_snapshots = np.asarray(q_snapshots, dtype=np.float64)
    if q_snapshots.ndim != 3 or q_snapshots.shape[0] != steps.size:
        raise ValueError(f"need one Q (S, A) per step: {steps.size} steps, Q stack {q_snapshots.shape}")
    return steps, np.argmax(q_snapshots, axis=2).astype(np.int64)


def last_control_map_change(steps: np.ndarray, maps: np.ndarray) -> int:
    """The first step from which the control map stays as it ends (steps[0] if it never changes)."""
    maps = np.asarray(maps)
    changed = np.flatnonzero(np.any(maps[1:] != maps[:-1], axis=1))
    return int(steps[0] if changed.size == 0 else steps[changed[-1] + 1])


def steady_state_mean(arrival_time: np.ndarray, T: np.ndarray, t_start: float) -> float:
    """Window mean, censored trips excluded: the mean T of arrivals at or after ``t_start`` (NaN if none).

    The paper's ⟨T|t→∞,Δ⟩ read over the arrivals of a window; trips still in
    flight at the end are left out, so it is biased low for slow strategies
    (use :func:`.survival.km_mean` or :func:`.survival.rate_based_mean`).
    """
    arrival_time, T = _sorted_by_arrival(arrival_time, T)
    late = T[arrival_time >= t_start]
    return float(np.mean(late)) if late.size else float("nan")
