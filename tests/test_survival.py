"""Censoring-aware ⟨T⟩: Kaplan–Meier with Greenwood bands, restricted mean, rate-based, block bootstrap.

Synthetic fleets with a known law of T: N swimmers released at t = 0 and
re-released one delay δ after each arrival, observed until t_end, so every
swimmer ends on a censored trip. Laws: exponential (τ = 1) and a two-rate
mixture (½ Exp(1) + ½ Exp(4), ⟨T⟩ = 2.5). Coverage is counted over seeded
replicates: a 95 % interval must hold the true ⟨T⟩ in ≥ 85 % of them; the
window mean over arrivals is shown biased low.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from turbswim_ros.core.survival import (Trips, arrival_correlation_time, block_counts, block_index,
                                        censored_exponential_tail, fleet_trips, kaplan_meier, km_mean,
                                        km_replicates, percentile_interval, rate_based_mean,
                                        rate_replicates, restart_delay, restricted_mean,
                                        window_mean_replicates)

Z95 = 1.959963984540054


def exponential(tau):
    return lambda rng, shape: rng.exponential(tau, shape)


def mixture(p, tau_fast, tau_slow):
    return lambda rng, shape: np.where(rng.random(shape) < p, rng.exponential(tau_fast, shape),
                                       rng.exponential(tau_slow, shape))


def fleet(rng, num_swimmers, t_end, draw, mean, delay=0.0):
    """(swimmer id, release time, arrival time) of every arrival before t_end of a re-released fleet."""
    trips_each = int(4 * t_end / mean) + 40
    T = draw(rng, (num_swimmers, trips_each))
    arrival = np.cumsum(T + delay, axis=1) - delay
    assert np.all(arrival[:, -1] > t_end), "simulate more trips per swimmer"
    done = arrival <= t_end
    ids = np.broadcast_to(np.arange(num_swimmers)[:, None], T.shape)[done]
    return ids, (arrival - T)[done], arrival[done]


def coverage(estimates, truth):
    values = np.array([(e.value, e.low, e.high) for e in estimates])
    return float(np.mean((values[:, 1] <= truth) & (truth <= values[:, 2]))), float(np.mean(values[:, 0]))


def test_kaplan_meier_hand_made_with_ties_and_censoring():
    # durations 1, 2, 2+, 3, 4+, 5 (+ censored): S = 5/6, 2/3, 4/9, 0; at risk 6, 5, 3, 1.
    trips = Trips(np.array([1.0, 2.0, 2.0, 3.0, 4.0, 5.0]), np.array([1, 1, 0, 1, 0, 1], bool), np.zeros(6))
    curve = kaplan_meier(trips)
    np.testing.assert_allclose(curve.time, [1, 2, 3, 4, 5])
    np.testing.assert_allclose(curve.survival, [5 / 6, 2 / 3, 4 / 9, 4 / 9, 0.0], err_msg="product-limit S")
    np.testing.assert_array_equal(curve.at_risk, [6, 5, 3, 2, 1],
                                  err_msg="a trip censored at t is still at risk at t (events first)")
    assert curve.greenwood[2] == pytest.approx(1 / 30 + 1 / 20 + 1 / 6), "Greenwood Σ d/(n(n−d))"
    assert curve(0.5) == 1.0 and curve(2.5) == pytest.approx(2 / 3) and curve(10.0) == 0.0
    # restricted mean to h = 3: ∫ S = 1 + 5/6 + 2/3
    assert restricted_mean(trips, 3.0).value == pytest.approx(1 + 5 / 6 + 2 / 3)
    with pytest.raises(ValueError, match="horizon"):
        restricted_mean(trips, 6.0)


def test_greenwood_band_without_censoring_is_the_binomial_interval():
    """No censoring: Ŝ is the empirical P^> and Greenwood's variance is Ŝ(1 − Ŝ)/n exactly."""
    rng = np.random.default_rng(1)
    T = rng.exponential(1.0, 500)
    curve = kaplan_meier(Trips(T, np.ones(T.size, bool), np.zeros(T.size)))
    S_empirical = np.mean(T[None, :] > curve.time[:, None], axis=1)
    np.testing.assert_allclose(curve.survival, S_empirical, atol=1e-12, err_msg="KM = empirical P^> (no censoring)")
    low, high = curve.band(0.95, transform="plain")
    keep = curve.survival > 0
    half = Z95 * np.sqrt(curve.survival * (1 - curve.survival) / T.size)
    np.testing.assert_allclose(high[keep], np.clip(curve.survival + half, 0, 1)[keep], rtol=1e-9)
    np.testing.assert_allclose(low[keep], np.clip(curve.survival - half, 0, 1)[keep], rtol=1e-9)
    low, high = curve.band(0.95)   # log–log: inside (0, 1), around Ŝ
    inside = (curve.survival > 0) & (curve.survival < 1)
    assert np.all((low[inside] > 0) & (low[inside] < curve.survival[inside]) & (high[inside] < 1)
                  & (high[inside] > curve.survival[inside]))


def test_fleet_trips_censor_one_trip_per_swimmer_from_its_last_arrival():
    rng = np.random.default_rng(2)
    ids, release, arrival = fleet(rng, 50, 5.0, exponential(1.0), 1.0, delay=0.01)
    assert restart_delay(ids, release, arrival) == pytest.approx(0.01), "δ = release − previous arrival"
    trips = fleet_trips(ids, release, arrival, 50, 0.0, 5.0)
    censored = ~trips.observed
    assert censored.sum() == 50 and trips.observed.sum() == ids.size
    last = np.full(50, -np.inf)
    np.maximum.at(last, ids, arrival)
    expected_start = np.where(np.isfinite(last), last + 0.01, 0.0)
    np.testing.assert_allclose(trips.start[censored], expected_start, err_msg="in flight since last arrival + δ")
    np.testing.assert_allclose(trips.duration[censored], 5.0 - expected_start)
    with pytest.raises(ValueError, match="num_swimmers"):
        fleet_trips(ids, release, arrival, 10, 0.0, 5.0)


@pytest.mark.parametrize("law, mean, t_end, km_from, rate_from", [
    (exponential(1.0), 1.0, 2.0, 0.0, 0.0),            # run = 2 ⟨T⟩: ~1/3 of trips censored
    (mixture(0.5, 1.0, 4.0), 2.5, 10.0, 0.0, 5.0),     # rate from the settled half
], ids=["exponential", "two-rate mixture"])
def test_kaplan_meier_and_rate_based_cover_the_true_mean_and_the_window_mean_is_biased(
        law, mean, t_end, km_from, rate_from):
    rng = np.random.default_rng(3)
    km, rate, window, censored = [], [], [], []
    for _ in range(100):
        ids, release, arrival = fleet(rng, 400, t_end, law, mean)
        trips = fleet_trips(ids, release, arrival, 400, 0.0, t_end).started_in(km_from)
        km.append(km_mean(trips)[0])
        rate.append(rate_based_mean(arrival, ids, 400, rate_from, t_end))
        window.append(np.mean((arrival - release)[arrival >= rate_from]))
        censored.append(trips.censored_fraction)
    assert np.mean(censored) > 0.15, "the case must be heavily censored"
    for name, estimates in (("Kaplan–Meier", km), ("rate-based", rate)):
        covered, average = coverage(estimates, mean)
        assert covered >= 0.85, f"{name}: the 95 % interval holds the true ⟨T⟩ in only {covered:.0%}"
        assert average == pytest.approx(mean, rel=0.05), f"{name}: biased ({average:.3f} vs {mean})"
    assert np.mean(window) < 0.9 * mean, "the window mean excludes censored trips and is biased low"


def test_restricted_mean_of_an_exponential_is_tau_times_one_minus_exp():
    rng = np.random.default_rng(4)
    h = 1.5
    truth = 1.0 * (1 - math.exp(-h / 1.0))
    estimates = []
    for _ in range(100):
        ids, release, arrival = fleet(rng, 300, 2.0, exponential(1.0), 1.0)
        estimates.append(restricted_mean(fleet_trips(ids, release, arrival, 300, 0.0, 2.0), h))
    covered, average = coverage(estimates, truth)
    assert average == pytest.approx(truth, rel=0.01), "RMST(h) = τ(1 − e^{−h/τ})"
    assert covered >= 0.85, f"restricted-mean interval covers τ(1 − e^(−h/τ)) in only {covered:.0%}"


def test_censored_exponential_tail_recovers_the_decay_time():
    rng = np.random.default_rng(5)
    ids, release, arrival = fleet(rng, 2000, 3.0, exponential(2.0), 2.0)
    trips = fleet_trips(ids, release, arrival, 2000, 0.0, 3.0)
    fit = censored_exponential_tail(trips, 1.0)
    assert fit["tau_low"] < 2.0 < fit["tau_high"], "τ̂ = exposure beyond T0 / arrivals beyond T0"
    assert fit["amplitude"] == pytest.approx(math.exp(-0.5), abs=0.03), "P^>(T0) from Kaplan–Meier"


def test_block_bootstrap_intervals_cover_the_true_mean():
    rng = np.random.default_rng(6)
    t0, t_end, blocks = 10.0, 20.0, 10
    hits = {"kaplan_meier": 0, "rate": 0, "window": 0}
    reps = 40
    for _ in range(reps):
        ids, release, arrival = fleet(rng, 300, t_end, exponential(1.0), 1.0)
        trips = fleet_trips(ids, release, arrival, 300, 0.0, t_end).started_in(t0)
        counts = block_counts(blocks, 400, rng)
        assert np.all(counts.sum(axis=1) == blocks), "each replicate draws as many blocks as there are"
        km, fit = km_mean(trips)
        late = arrival >= t0
        arrival_blocks = block_index(arrival[late], t0, t_end, blocks)
        estimates = {
            "kaplan_meier": (km_replicates(counts, block_index(trips.start, t0, t_end, blocks), trips,
                                           fit["fit_start"]), km.value),
            "rate": (rate_replicates(counts, arrival_blocks, 300, t_end - t0), 300 * 10.0 / late.sum()),
            "window": (window_mean_replicates(counts, arrival_blocks, (arrival - release)[late]),
                       float(np.mean((arrival - release)[late]))),
        }
        for name, (replicates, value) in estimates.items():
            interval = percentile_interval(replicates, value, 0.95, blocks)
            hits[name] += interval.low <= 1.0 <= interval.high
    for name, hit in hits.items():
        assert hit / reps >= 0.8, f"block bootstrap ({name}): covers ⟨T⟩ in only {hit / reps:.0%}"


def test_km_replicates_with_equal_weights_repeat_the_point_estimates():
    rng = np.random.default_rng(7)
    ids, release, arrival = fleet(rng, 200, 3.0, mixture(0.5, 1.0, 4.0), 2.5)
    trips = fleet_trips(ids, release, arrival, 200, 0.0, 3.0)
    ones = np.ones((2, 6))
    blocks = block_index(trips.start, 0.0, 3.0, 6)
    km, fit = km_mean(trips)
    np.testing.assert_allclose(km_replicates(ones, blocks, trips, fit["fit_start"]), km.value, rtol=1e-12)
    np.testing.assert_allclose(km_replicates(ones, blocks, trips, 1.0, tail=False),
                               restricted_mean(trips, 1.0).value, rtol=1e-12)
    coarse = km_replicates(ones, blocks, trips, fit["fit_start"], max_times=200)
    np.testing.assert_allclose(coarse, km.value, rtol=2e-3, err_msg="durations on a grid of h/200")
    assert 0 < (km.high - km.low) / km.value and abs(coarse[0] - km.value) < 0.05 * (km.high - km.low)


def test_arrival_correlation_time_sees_bursts():
    rng = np.random.default_rng(8)
    poisson = np.sort(rng.uniform(0, 1000, 20000))
    assert arrival_correlation_time(poisson, 0.0, 1000.0, 1.0) < 1.0, "independent arrivals: τ_int ≈ ½ bin"
    rate = np.repeat(rng.exponential(1.0, 100), 10)          # a rate that holds for 10 bins
    bursts = np.concatenate([rng.uniform(k, k + 1, rng.poisson(20 * r)) for k, r in enumerate(rate)])
    assert arrival_correlation_time(bursts, 0.0, 1000.0, 1.0) > 3.0, "a rate held 10 bins correlates counts"


def test_a_window_without_arrivals_gives_an_unbounded_rate_estimate_not_an_error():
    e = rate_based_mean(np.array([0.5]), np.array([0]), 4, 1.0, 2.0)
    assert math.isinf(e.value) and math.isinf(e.high) and e.count == 0


def test_the_ratio_interval_drops_replicates_where_either_estimate_is_undefined():
    """A tail-less naive draw gives ∞: smart/∞ = 0 must not pull the ratio's interval down to 0."""
    from turbswim_ros.report.summary import ratio_interval

    rng = np.random.default_rng(5)
    smart, naive = rng.normal(30.0, 1.0, 1000), rng.normal(50.0, 1.5, 1000)
    clean = ratio_interval(smart, naive, 0.6, 0.95, 7)["interval"]
    assert 0.5 < clean[0] < 0.6 < clean[1] < 0.7
    naive[:50] = np.inf                                  # 6 % undefined: dropped, the interval ≈ unchanged
    smart[50:60] = np.nan
    low, high = ratio_interval(smart, naive, 0.6, 0.95, 7)["interval"]
    assert abs(low - clean[0]) < 0.01 and abs(high - clean[1]) < 0.01, (low, high, clean)
    naive[:200] = np.inf                                 # 20 % undefined: no interval at all
    assert all(math.isnan(v) for v in ratio_interval(smart, naive, 0.6, 0.95, 7)["interval"])
