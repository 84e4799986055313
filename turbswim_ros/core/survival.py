"""Censoring-aware mean arrival time ⟨T⟩: Kaplan–Meier, restricted mean, rate-based, block bootstrap.

Why. A run releases every swimmer at its start and re-releases it at each
arrival, so at the end of the run each swimmer is still on one trip. The mean
over the arrivals of a window counts only the trips that ended before the run
did and is biased low whenever trips are not short compared with the run
(:func:`~turbswim_ros.core.statistics.steady_state_mean`, labelled "window mean,
censored trips excluded"). Here the trips in flight at the end enter as
right-censored observations.

Trips of a fleet (:func:`fleet_trips`). A swimmer's k-th trip starts at its
release (the run's start, or one step δ after its previous arrival: see
``core/shard.py``, ``release_time = t_n + dt_n``) and ends at its arrival
(an *event*) or is still running at the end t_N of the run (*censored*,
duration t_N − start). Trips are selected by their start time, so the trips
of a window [t_0, t_N] are a fresh sample of the law of T whatever happened
before t_0 (renewal property). Censoring is independent of the trip it cuts:
its time t_N − start depends only on earlier trips. Assumptions: the law of T
is the same for every trip started in the window (stationary window), and
trips are independent (Greenwood and swimmer-count intervals); the block
bootstrap drops the second assumption for correlations shorter than a block.

Estimators (each returns an :class:`Estimate` with its interval):

- :func:`kaplan_meier`: Ŝ(T) = Π_{t_i ≤ T} (1 − d_i/n_i), d_i events at t_i,
  n_i trips at risk (duration ≥ t_i); P^>(T) = Ŝ(T). Greenwood variance
  Var Ŝ = Ŝ² Σ d_i/(n_i(n_i − d_i)); pointwise bands plain or log–log.
- :func:`restricted_mean`: RMST(h) = ∫_0^h Ŝ dt, the mean of min(T, h), with
  Var = Σ_{t_i ≤ h} (∫_{t_i}^h Ŝ)² d_i/(n_i(n_i − d_i)) (Klein & Moeschberger
  §4.5). Needs h ≤ the longest observed duration.
- :func:`km_mean`: ⟨T⟩ = RMST(T_0) + Ŝ(T_0) τ̂ — the Kaplan–Meier body up to a
  tail start T_0 completed by an exponential tail P^> ∝ e^{−T/τ} (the paper's
  trapping law), τ̂ = Σ (T_i − T_0)_+ / #events beyond T_0, the censored
  exponential maximum likelihood (:func:`censored_exponential_tail`). Without
  censoring τ̂ is the mean residual life at T_0 and ⟨T⟩ is exact for any law;
  with censoring the tail must be close to exponential beyond T_0, so T_0 is
  late (:func:`tail_start`: where Ŝ = 0.1, or earlier to leave 20 arrivals
  beyond). Measured on two-rate fleets whose window is only 1–1.25 slow decay
  times long (½ Exp(1) + ½ Exp(4); 0.7 Exp(1) + 0.3 Exp(8)), it is 3–4 % low
  with 89 % coverage: a slow component the window barely sees is extrapolated.
- :func:`rate_based_mean`: Little's law over a window of length Δ: N swimmers
  are always in flight (but for one step δ per arrival), so
  ⟨T⟩ = N Δ / A − δ with A the arrivals in Δ. Interval from the spread of the
  per-swimmer counts. Needs a window in which the arrival rate has settled
  (the fleet starts synchronised at the run's start).
- :func:`block_counts` and the ``*_replicates`` functions: a bootstrap that
  resamples time blocks of the window (length ≥ 10 τ_Ω and ≥ 5 arrival
  correlation times, :func:`block_length`), each observation weighted by how
  often its block was drawn; percentile intervals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Estimate:
    """A value of ⟨T⟩ (or a ratio) with its interval, how many data it rests on and how it was made."""

    value: float
    low: float
    high: float
    count: int
    method: str

    def scaled(self, factor: float) -> "Estimate":
        """The same estimate in other units (divided by ``factor``, e.g. τ_Ω)."""
        return Estimate(self.value / factor, self.low / factor, self.high / factor, self.count, self.method)

    def as_dict(self) -> dict[str, Any]:
        return {"value": self.value, "interval": [self.low, self.high], "count": self.count,
                "interval_method": self.method}


def normal_quantile(confidence: float) -> float:
    """z of a two-sided normal interval at ``confidence``."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence!r} must lie in (0, 1)")
    from scipy import stats as scipy_stats  # here, not at the top: ≈ 1 s of import a node need not pay
    return float(scipy_stats.norm.ppf(0.5 + confidence / 2))


# ---------------------------------------------------------------------------- trips of a fleet
@dataclass(frozen=True)
class Trips:
    """Trip durations, whether each ended in an arrival (``observed``) or was cut at t_N, and its start."""

    duration: np.ndarray
    observed: np.ndarray
    start: np.ndarray

    def __len__(self) -> int:
        return int(self.duration.size)

    def started_in(self, t0: float, t1: float = math.inf) -> "Trips":
        """The trips released in [t0, t1]."""
        keep = (self.start >= t0) & (self.start <= t1)
        return Trips(self.duration[keep], self.observed[keep], self.start[keep])

    @property
    def censored_fraction(self) -> float:
        return float(np.mean(~self.observed)) if self.duration.size else math.nan


def restart_delay(swimmer_id: np.ndarray, release_time: np.ndarray, arrival_time: np.ndarray) -> float:
    """δ, the median gap between an arrival and the release of the same swimmer's next trip (0 if none).

    The shard re-releases an arrived swimmer at t_{n+1} = t_n + dt_n, so δ is
    the time step; it is taken from the log because the censored trip of a
    swimmer starts at its last arrival + δ.
    """
    ids = np.asarray(swimmer_id).astype(np.int64).ravel()
    release = np.asarray(release_time, np.float64).ravel()
    arrival = np.asarray(arrival_time, np.float64).ravel()
    order = np.lexsort((arrival, ids))
    ids, release, arrival = ids[order], release[order], arrival[order]
    same = ids[1:] == ids[:-1]
    gaps = release[1:][same] - arrival[:-1][same]
    return float(np.median(gaps)) if gaps.size else 0.0


def fleet_trips(swimmer_id: np.ndarray, release_time: np.ndarray, arrival_time: np.ndarray,
                num_swimmers: int, start_time: float, end_time: float,
                delay: float | None = None) -> Trips:
    """Completed trips (events) and the one trip in flight per swimmer at ``end_time`` (censored).

    ``swimmer_id`` ∈ [0, ``num_swimmers``) are one population's arrivals. A
    swimmer that never arrived has been in flight since ``start_time``; one
    that did since its last arrival + ``delay`` (default :func:`restart_delay`).
    """
    ids = np.asarray(swimmer_id).astype(np.int64).ravel()
    release = np.asarray(release_time, np.float64).ravel()
    arrival = np.asarray(arrival_time, np.float64).ravel()
    if ids.size and (ids.min() < 0 or ids.max() >= num_swimmers):
        raise ValueError(f"swimmer ids must lie in [0, {num_swimmers}) (swimmers.num_swimmers)")
    if ids.size and arrival.max() > end_time:
        if arrival.max() > end_time + 1e-6 * max(1.0, abs(end_time)):   # log times are integer ns
            raise ValueError(f"an arrival at t = {arrival.max()!r} follows the end of the run {end_time!r}")
        end_time = float(arrival.max())
    if delay is None:
        delay = restart_delay(ids, release, arrival)
    last = np.full(int(num_swimmers), -np.inf)
    np.maximum.at(last, ids, arrival)
    in_flight_since = np.where(np.isfinite(last), np.minimum(last + delay, end_time), start_time)
    return Trips(np.concatenate([arrival - release, end_time - in_flight_since]),
                 np.concatenate([np.ones(ids.size, bool), np.zeros(int(num_swimmers), bool)]),
                 np.concatenate([release, in_flight_since]))


# ---------------------------------------------------------------------------- Kaplan–Meier
def _grouped(trips: Trips) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(order, distinct durations u_j, first index of each group, event flags) of the sorted trips."""
    order = np.argsort(trips.duration, kind="stable")
    duration = trips.duration[order]
    first = np.flatnonzero(np.concatenate([[True], duration[1:] != duration[:-1]]))
    return order, duration[first], first, trips.observed[order]


def _km_arrays(d: np.ndarray, c: np.ndarray, greenwood: bool = True) -> tuple[np.ndarray, np.ndarray | None]:
    """(S, g) at each distinct duration u_j from d_j events and c_j trips ending there (..., m).

    S just after u_j = Π (1 − d_i/n_i), n_j = Σ_{i ≥ j} c_i at risk;
    g_j = d_j/(n_j(n_j − d_j)), set to 0 where n_j = d_j (Ŝ drops to 0 and
    later areas vanish); ``greenwood=False`` skips g (bootstrap replicates).
    """
    n = np.sum(c, axis=-1, keepdims=True) - np.cumsum(c, axis=-1) + c
    hazard = np.divide(d, n, out=np.zeros_like(n), where=n > 0)
    g = None
    if greenwood:
        g = np.divide(d, n * (n - d), out=np.zeros_like(n), where=n > d)
    return np.cumprod(1.0 - hazard, axis=-1), g


@dataclass(frozen=True)
class SurvivalCurve:
    """Ŝ(T) = P^>(T) of the Kaplan–Meier estimator: a step function, right-continuous."""

    time: np.ndarray          # distinct durations u_j (events and censorings)
    survival: np.ndarray      # Ŝ just after u_j
    events: np.ndarray        # d_j
    at_risk: np.ndarray       # n_j
    greenwood: np.ndarray     # Σ_{u_i ≤ u_j} d_i/(n_i(n_i − d_i))
    count: int
    count_events: int

    @property
    def last_time(self) -> float:
        """The longest observed duration: Ŝ is not known beyond it."""
        return float(self.time[-1]) if self.time.size else 0.0

    def __call__(self, T: Any) -> np.ndarray:
        """Ŝ(T) (1 before the first duration)."""
        k = np.searchsorted(self.time, np.asarray(T, np.float64), side="right")
        return np.concatenate([[1.0], self.survival])[k]

    def band(self, confidence: float = 0.95, transform: str = "loglog") -> tuple[np.ndarray, np.ndarray]:
        """Pointwise Greenwood interval of Ŝ at :attr:`time`: ``plain`` Ŝ ± z Ŝ √G (clipped to [0, 1])
        or ``loglog`` Ŝ^{exp(± z √G / log Ŝ)} (Kalbfleisch–Prentice; stays inside (0, 1))."""
        z, S, G = normal_quantile(confidence), self.survival, self.greenwood
        if transform == "plain":
            half = z * S * np.sqrt(G)
            return np.clip(S - half, 0.0, 1.0), np.clip(S + half, 0.0, 1.0)
        if transform != "loglog":
            raise ValueError(f"unknown transform {transform!r}: 'plain' or 'loglog'")
        inside = (S > 0) & (S < 1)
        with np.errstate(divide="ignore", invalid="ignore"):
            spread = np.where(inside, z * np.sqrt(G) / np.abs(np.log(np.where(inside, S, 0.5))), 0.0)
        return S ** np.exp(spread), S ** np.exp(-spread)

    def quantile_time(self, survival: float) -> float:
        """The first duration at which Ŝ ≤ ``survival`` (inf if it never gets there)."""
        k = np.flatnonzero(self.survival <= survival)
        return float(self.time[k[0]]) if k.size else math.inf


def kaplan_meier(trips: Trips) -> SurvivalCurve:
    """The Kaplan–Meier survival function of ``trips`` (module docstring), ties grouped."""
    if not len(trips):
        raise ValueError("Kaplan–Meier needs at least one trip")
    order, u, first, observed = _grouped(trips)
    d = np.add.reduceat(observed.astype(np.float64), first)
    c = np.diff(np.append(first, len(trips))).astype(np.float64)
    S, g = _km_arrays(d, c)
    n = np.flip(np.cumsum(np.flip(c)))
    return SurvivalCurve(u, S, d, n, np.cumsum(g), len(trips), int(np.sum(trips.observed)))


def _areas(u: np.ndarray, S: np.ndarray, horizon: float) -> tuple[np.ndarray, np.ndarray]:
    """(∫_0^h Ŝ, ∫_{u_j}^h Ŝ for each j; 0 beyond h) for step functions S (..., m) on durations u."""
    right = np.minimum(np.append(u[1:], horizon), horizon)
    widths = np.clip(right - np.minimum(u, horizon), 0.0, None)
    pieces = S * widths
    after = np.flip(np.cumsum(np.flip(pieces, -1), -1), -1)
    head = min(float(u[0]), horizon) if u.size else horizon
    return after[..., 0] + head if u.size else np.asarray(head), after


def restricted_mean(trips: Trips, horizon: float, confidence: float = 0.95) -> Estimate:
    """RMST(h) = ∫_0^h Ŝ(T) dT = E[min(T, h)] with its Greenwood-type normal interval."""
    curve = kaplan_meier(trips)
    if not 0.0 < horizon <= curve.last_time:
        raise ValueError(f"the restricted-mean horizon {horizon!r} must lie in (0, {curve.last_time!r}], "
                         "the longest observed duration")
    g = np.diff(np.concatenate([[0.0], curve.greenwood]))
    area, after = _areas(curve.time, curve.survival, horizon)
    se = math.sqrt(float(np.sum(g * after ** 2 * (curve.time <= horizon))))
    half = normal_quantile(confidence) * se
    return Estimate(float(area), float(area) - half, float(area) + half, curve.count,
                    f"Greenwood (normal, {len(trips)} trips)")


def censored_exponential_tail(trips: Trips, tail_start: float, confidence: float = 0.95) -> dict[str, float]:
    """P^>(T) ≈ Ŝ(T_0) e^{−(T − T_0)/τ} for T ≥ T_0: τ̂ = exposure beyond T_0 / events beyond T_0.

    The maximum likelihood of an exponential tail under right censoring; the
    interval uses 2 m τ̂/τ ~ χ²(2m) (exact for exponential data without
    censoring, m the events beyond T_0).
    """
    beyond = trips.duration > tail_start
    m = int(np.sum(trips.observed & beyond))
    if m < 2:
        raise ValueError(f"an exponential tail beyond T0 = {tail_start!r} needs ≥ 2 arrivals there, got {m}")
    tau = float(np.sum(trips.duration[beyond] - tail_start)) / m
    alpha = 1.0 - confidence
    from scipy import stats as scipy_stats  # here, not at the top: ≈ 1 s of import a node need not pay
    chi_low, chi_high = scipy_stats.chi2.ppf([alpha / 2, 1 - alpha / 2], 2 * m)
    return {"tau": tau, "tau_low": 2 * m * tau / chi_high, "tau_high": 2 * m * tau / chi_low,
            "fit_start": float(tail_start), "amplitude": float(kaplan_meier(trips)(tail_start)),
            "n_tail": m}


def tail_start(curve: SurvivalCurve, quantile: float = 0.9, min_tail_events: int = 20) -> float:
    """T_0 of the tail completion: where Ŝ falls to 1 − ``quantile``, but early enough to leave
    ``min_tail_events`` arrivals beyond it."""
    events_beyond = curve.count_events - np.cumsum(curve.events)
    enough = curve.time[events_beyond >= min(min_tail_events, max(curve.count_events - 1, 0))]
    latest = float(enough[-1]) if enough.size else 0.0
    return min(curve.quantile_time(1.0 - quantile), latest)


def km_mean(trips: Trips, confidence: float = 0.95, *, tail_from: float | None = None,
            quantile: float = 0.9) -> tuple[Estimate, dict[str, float]]:
    """(⟨T⟩ = RMST(T_0) + Ŝ(T_0) τ̂, tail fit): Kaplan–Meier with an exponential tail (module docstring).

    Variance: Σ_j g_j (∫_{u_j}^∞ Ŝ)² over the completed curve (the Greenwood
    form of the KM mean's variance) plus (Ŝ(T_0) τ̂)²/m for the tail rate.
    ``tail_from`` fixes T_0 (default :func:`tail_start` at ``quantile``).
    """
    curve = kaplan_meier(trips)
    T0 = tail_start(curve, quantile) if tail_from is None else float(tail_from)
    fit = censored_exponential_tail(trips, T0, confidence)
    S0 = float(curve(T0))
    area, after = _areas(curve.time, curve.survival, T0)
    value = float(area) + S0 * fit["tau"]
    g = np.diff(np.concatenate([[0.0], curve.greenwood]))
    residual = (after + S0 * fit["tau"]) * (curve.time <= T0)
    se = math.sqrt(float(np.sum(g * residual ** 2)) + (S0 * fit["tau"]) ** 2 / fit["n_tail"])
    half = normal_quantile(confidence) * se
    return (Estimate(value, value - half, value + half, len(trips),
                     f"Greenwood + tail (normal, {len(trips)} trips)"), fit)


# ---------------------------------------------------------------------------- Little's law
def rate_based_mean(arrival_time: np.ndarray, swimmer_id: np.ndarray, num_swimmers: int, t0: float, t1: float,
                    delay: float = 0.0, confidence: float = 0.95) -> Estimate:
    """⟨T⟩ = N Δ / A − δ over arrivals in [t0, t1) (module docstring), t-interval from per-swimmer counts.

    The counts c_j of the N swimmers are treated as independent: ⟨T⟩ = Δ/c̄ − δ,
    the interval maps c̄ ± t s_c/√N through it (the upper end is inf when the
    lower count bound reaches 0).
    """
    if not t1 > t0:
        raise ValueError(f"the rate window [{t0!r}, {t1!r}) is empty")
    arrival_time = np.asarray(arrival_time, np.float64).ravel()
    inside = (arrival_time >= t0) & (arrival_time < t1)
    counts = np.bincount(np.asarray(swimmer_id).astype(np.int64).ravel()[inside], minlength=int(num_swimmers))
    if counts.size != num_swimmers:
        raise ValueError(f"swimmer ids must lie in [0, {num_swimmers}) (swimmers.num_swimmers)")
    mean = float(np.mean(counts))
    delta = t1 - t0
    if mean == 0:
        return Estimate(math.inf, math.nan, math.inf, 0, "no arrivals in the window")
    from scipy import stats as scipy_stats  # here, not at the top: ≈ 1 s of import a node need not pay
    half = (float(scipy_stats.t.ppf(0.5 + confidence / 2, num_swimmers - 1) * np.std(counts, ddof=1)
                  / math.sqrt(num_swimmers)) if num_swimmers > 1 else math.inf)
    value = delta / mean - delay
    high = delta / (mean - half) - delay if mean > half else math.inf
    return Estimate(value, delta / (mean + half) - delay, high, int(counts.sum()),
                    f"per-swimmer counts (t, {num_swimmers} swimmers)")


# ---------------------------------------------------------------------------- block bootstrap
def arrival_correlation_time(arrival_time: np.ndarray, t0: float, t1: float, bin_width: float) -> float:
    """Integrated correlation time of the arrival counts in bins of ``bin_width`` over [t0, t1).

    τ_int = δt (1/2 + Σ_{k≥1} ρ_k), summed while ρ_k > 0 (initial positive
    sequence); 0 for fewer than 4 bins or constant counts.
    """
    n_bins = int((t1 - t0) // bin_width)
    if n_bins < 4:
        return 0.0
    counts, _ = np.histogram(arrival_time, bins=t0 + bin_width * np.arange(n_bins + 1))
    x = counts - counts.mean()
    if not np.any(x):
        return 0.0
    spectrum = np.fft.rfft(x, 2 * n_bins)
    acf = np.fft.irfft(spectrum * np.conj(spectrum))[:n_bins]
    rho = acf[1:n_bins // 2] / acf[0]
    stop = np.flatnonzero(rho <= 0)
    return float(bin_width * (0.5 + np.sum(rho[:stop[0] if stop.size else rho.size])))


def block_length(arrival_times: list[np.ndarray], t0: float, t1: float, tau_omega: float,
                 minimum_tau: float = 10.0, correlation_times: float = 5.0) -> float:
    """Block length: ≥ ``minimum_tau`` τ_Ω and ≥ ``correlation_times`` × the longest correlation
    time of the arrival counts (:func:`arrival_correlation_time`, bins of τ_Ω)."""
    tau_int = max((arrival_correlation_time(a, t0, t1, tau_omega) for a in arrival_times), default=0.0)
    return max(minimum_tau * tau_omega, correlation_times * tau_int)


def block_counts(n_blocks: int, n_bootstrap: int, rng: np.random.Generator) -> np.ndarray:
    """(n_bootstrap, n_blocks): how often each block is drawn when ``n_blocks`` blocks are drawn with replacement."""
    return rng.multinomial(n_blocks, np.full(n_blocks, 1.0 / n_blocks), size=n_bootstrap).astype(np.float64)


def block_index(times: np.ndarray, t0: float, t1: float, n_blocks: int) -> np.ndarray:
    """The block of [t0, t1] (``n_blocks`` equal ones) holding each time (the end in the last block)."""
    k = np.floor((np.asarray(times, np.float64) - t0) / ((t1 - t0) / n_blocks)).astype(np.int64)
    return np.clip(k, 0, n_blocks - 1)


def _chunks(counts: np.ndarray, width: int) -> list[np.ndarray]:
    size = max(1, 2_000_000 // max(width, 1))
    return [counts[i:i + size] for i in range(0, counts.shape[0], size)]


def window_mean_replicates(counts: np.ndarray, blocks: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Σ w T / Σ w for each row of block ``counts``; ``blocks`` the block of each arrival."""
    per_block_sum = np.bincount(blocks, weights=T, minlength=counts.shape[1])
    per_block_n = np.bincount(blocks, minlength=counts.shape[1])
    with np.errstate(invalid="ignore", divide="ignore"):
        return (counts @ per_block_sum) / (counts @ per_block_n)


def rate_replicates(counts: np.ndarray, blocks: np.ndarray, num_swimmers: int, delta: float,
                    delay: float = 0.0) -> np.ndarray:
    """N Δ / A* − δ with A* the arrivals of the drawn blocks (Δ is unchanged: as many blocks are drawn)."""
    per_block = np.bincount(blocks, minlength=counts.shape[1])
    with np.errstate(divide="ignore"):
        return num_swimmers * delta / (counts @ per_block) - delay


def km_replicates(counts: np.ndarray, blocks: np.ndarray, trips: Trips, horizon: float, *,
                  tail: bool = True, max_times: int = 2000) -> np.ndarray:
    """:func:`km_mean` with T_0 = ``horizon`` (``tail``) or :func:`restricted_mean` to ``horizon``
    (not ``tail``) for each row of block ``counts``; ``blocks`` holds the block of each trip's start.

    Weights are constant within a block, so the events and trips per (block,
    distinct duration) are summed once and each replicate is a matrix product.
    Ŝ up to the horizon needs no duration beyond it (those trips are lumped
    just after it); with more than ``max_times`` distinct durations below it
    they are rounded to a grid of horizon/``max_times`` (a shift far below the
    interval's width).
    """
    exposure_each = np.clip(trips.duration - horizon, 0.0, None)
    tail_each = trips.observed & (trips.duration > horizon)
    step = horizon / max_times
    duration = np.where(trips.duration <= horizon, trips.duration, horizon + step)
    if np.unique(duration).size > max_times + 1:
        duration = np.minimum(np.round(duration / step) * step, horizon + step)
    trips = Trips(duration, trips.observed, trips.start)
    order, u, first, observed = _grouped(trips)
    K, m = counts.shape[1], u.size
    group = np.repeat(np.arange(m), np.diff(np.append(first, len(trips))))
    cell = blocks[order] * m + group
    D = np.bincount(cell, weights=observed, minlength=K * m).reshape(K, m)
    C = np.bincount(cell, minlength=K * m).reshape(K, m).astype(np.float64)
    exposure = np.bincount(blocks, weights=exposure_each, minlength=K)
    tail_events = np.bincount(blocks, weights=tail_each, minlength=K)
    k0 = int(np.searchsorted(u, horizon, side="right"))
    widths = np.minimum(np.append(u[1:], horizon), horizon)[:k0] - u[:k0]   # of ∫_0^h Ŝ's steps
    head = min(float(u[0]), horizon)
    out = []
    for chunk in _chunks(counts, m):
        S, _ = _km_arrays(chunk @ D, chunk @ C, greenwood=False)
        area = S[:, :k0] @ widths + head
        if tail:
            S0 = S[:, k0 - 1] if k0 > 0 else np.ones(chunk.shape[0])
            with np.errstate(divide="ignore", invalid="ignore"):
                area = area + S0 * (chunk @ exposure) / (chunk @ tail_events)
        out.append(area)
    return np.concatenate(out)


def percentile_interval(replicates: np.ndarray, value: float, confidence: float, n_blocks: int) -> Estimate:
    """The percentile interval of bootstrap replicates (non-finite ones, from empty draws, are dropped)."""
    finite = replicates[np.isfinite(replicates)]
    alpha = 1.0 - confidence
    if finite.size < 0.9 * replicates.size:
        low = high = math.nan
    else:
        low, high = (float(q) for q in np.quantile(finite, [alpha / 2, 1 - alpha / 2]))
    return Estimate(float(value), low, high, int(n_blocks), f"block bootstrap ({n_blocks} blocks)")


__all__ = ["Estimate", "SurvivalCurve", "Trips", "arrival_correlation_time", "block_counts", "block_index",
           "block_length", "censored_exponential_tail", "fleet_trips", "kaplan_meier", "km_mean", "normal_quantile",
           "km_replicates", "percentile_interval", "rate_based_mean", "rate_replicates",
           "restart_delay", "restricted_mean", "tail_start", "window_mean_replicates"]
