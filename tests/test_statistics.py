"""Arrival statistics: ⟨T(t)⟩, ⟨T|t,Δ⟩, P^>(T), exponential tails, confidence intervals, control maps."""

import numpy as np
import pytest

from turbswim_ros.core.statistics import (MASTER, NAIVE, SLAVE, ArrivalLog, ccdf, collapse,
                                          control_map_history, fit_exponential_tail,
                                          last_control_map_change, mean_arrival_time,
                                          mean_with_confidence, steady_state_mean,
                                          windowed_mean_arrival_time)

# hand-made arrivals: (arrival time, travel time T)
ARRIVAL = np.array([1.0, 1.0, 1.5, 3.0, 3.0, 3.0, 4.5])
TRAVEL = np.array([1.0, 0.5, 1.5, 2.0, 3.0, 1.0, 4.0])


def test_arrival_log_columns_travel_time_and_round_trip(tmp_path):
    log = ArrivalLog(capacity=2)
    log.append([0, 1, 2], MASTER, [0.0, 0.5, 1.0], [2.0, 3.0, 1.5])
    log.append(np.array([10, 11], np.uint64), [NAIVE, NAIVE], [0.25, 1.0 / 3.0], [4.0, 5.0])
    assert len(log) == 5
    np.testing.assert_array_equal(log.travel_time, [2.0, 2.5, 0.5, 3.75, 5.0 - 1.0 / 3.0],
                                  err_msg="T = arrival time − release time")
    np.testing.assert_array_equal(log.of_population(NAIVE)[0], [4.0, 5.0])
    for name in ("arrivals.npz", "arrivals.csv"):
        log.save(tmp_path / name)
        back = ArrivalLog.load(tmp_path / name)
        for column, value in log.to_arrays().items():
            np.testing.assert_array_equal(getattr(back, column), value,
                                          err_msg=f"{name}: column {column} must round-trip exactly")
            assert getattr(back, column).dtype == value.dtype
    with pytest.raises(ValueError, match="slaves"):
        log.append([3], SLAVE, [0.0], [1.0])
    with pytest.raises(ValueError, match="negative"):
        log.append([3], MASTER, [2.0], [1.0])


def test_mean_arrival_time_per_bin():
    means = mean_arrival_time(ARRIVAL, TRAVEL, [0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    np.testing.assert_allclose(means, [np.nan, 1.0, np.nan, 2.0, 4.0], equal_nan=True,
                               err_msg="⟨T(t)⟩ = (1/N(t)) Σ T_i per bin, NaN without arrivals")


def test_windowed_mean_arrival_weighted_and_time_averaged():
    times = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 6.0])
    weighted = windowed_mean_arrival_time(ARRIVAL, TRAVEL, times, delta=2.0)
    # windows [0,2): T = 1, .5, 1.5 | [1,3): same | [2,4): 2, 3, 1 | [3,5): 2,3,1,4 | [4,6): 4 | [6,8): none
    np.testing.assert_allclose(weighted, [1.0, 1.0, 2.0, 2.5, 4.0, np.nan], equal_nan=True,
                               err_msg="⟨T|t,Δ⟩ must be the arrival-weighted mean over [t, t+Δ)")
    averaged = windowed_mean_arrival_time(ARRIVAL, TRAVEL, times, delta=2.0, time_average=True)
    # instants in [0,2): t=1 → 0.75, t=1.5 → 1.5 ⇒ 1.125;  [3,5): t=3 → 2, t=4.5 → 4 ⇒ 3
    np.testing.assert_allclose(averaged, [1.125, 1.125, 2.0, 3.0, 4.0, np.nan], equal_nan=True,
                               err_msg="paper's variant: time average of instantaneous means ⟨T(τ)⟩")
    binned = windowed_mean_arrival_time(ARRIVAL, TRAVEL, [0.0], delta=2.0, time_average=True, bin_width=1.0)
    # bins [0,1): none, [1,2): arrivals at 1, 1, 1.5 → 1.0
    np.testing.assert_allclose(binned, [1.0], err_msg="with bin_width, each non-empty bin counts once")


def test_windowed_mean_is_bounded_by_elapsed_time():
    """Swimmers released at t ≥ 0 cannot have travelled longer than they existed: ⟨T|t,Δ⟩ ≤ t + Δ."""
    rng = np.random.default_rng(0)
    release = rng.uniform(0.0, 50.0, 5000)
    arrival = release + rng.exponential(20.0, 5000)
    times = np.linspace(0.0, 80.0, 81)
    values = windowed_mean_arrival_time(arrival, arrival - release, times, delta=5.0)
    ok = ~np.isnan(values)
    assert np.all(values[ok] <= times[ok] + 5.0), "⟨T|t,Δ⟩ ≤ t + Δ for swimmers released at t ≥ 0"


def test_ccdf_hand_made():
    T_sorted, P = ccdf([3.0, 1.0, 2.0, 2.0])
    np.testing.assert_array_equal(T_sorted, [1.0, 2.0, 2.0, 3.0])
    np.testing.assert_array_equal(P, [1.0, 0.75, 0.75, 0.25],
                                  err_msg="P^>(T) = fraction of arrival times ≥ T; ties share a value")


def test_exponential_tail_fit_recovers_rate():
    rng = np.random.default_rng(42)
    rate = 0.2
    # a non-exponential head (quick arrivals) and an exponential tail beyond T = 8
    head = rng.uniform(2.0, 8.0, 60_000)
    tail = 8.0 + rng.exponential(1.0 / rate, 140_000)
    fit = fit_exponential_tail(np.concatenate([head, tail]), tail_start_quantile=0.5)
    assert fit["rate"] == pytest.approx(rate, rel=0.02), f"ML tail rate {fit['rate']} vs true {rate}"
    assert fit["rate_low"] < rate < fit["rate_high"], "the χ² interval must cover the true rate"
    assert fit["rate_lsq"] == pytest.approx(rate, rel=0.05), f"log-linear check {fit['rate_lsq']} vs {rate}"
    assert fit["tau"] == pytest.approx(1.0 / fit["rate"])
    assert fit["fit_start"] > 8.0 and fit["n_tail"] < 100_000
    # amplitude: P^>(T) = 0.7 exp(−rate (T − 8)) for T > 8
    assert fit["amplitude"] == pytest.approx(0.7 * np.exp(8.0 * rate), rel=0.05)


def test_collapse_of_pure_exponential_has_unit_tail_time():
    rng = np.random.default_rng(7)
    for scale in (3.0, 40.0):
        x = collapse(rng.exponential(scale, 100_000))
        assert np.mean(x) == pytest.approx(1.0, abs=1e-12), "T/⟨T⟩ has unit mean"
        fit = fit_exponential_tail(x, tail_start_quantile=0.5)
        assert fit["tau"] == pytest.approx(1.0, rel=0.03), \
            "collapse: P^>(T/⟨T⟩) ~ exp(−T/⟨T⟩) for exponential arrival times"
    not_exponential = collapse(rng.uniform(0.0, 1.0, 100_000))
    assert fit_exponential_tail(not_exponential)["tau"] < 0.6, \
        "a uniform T has no exponential tail with decay time ⟨T⟩"


def test_t_interval_coverage():
    rng = np.random.default_rng(11)
    trials, n, mu = 2000, 25, 3.0
    data = rng.normal(mu, 2.0, size=(trials, n))
    hits = 0
    for row in data:
        _, low, high = mean_with_confidence(row, 0.95)
        hits += low <= mu <= high
    assert 0.93 <= hits / trials <= 0.97, f"95% t-interval covered the mean in {hits / trials:.3f} of trials"


def test_bootstrap_interval_coverage_and_reproducibility():
    rng = np.random.default_rng(12)
    trials, n, scale = 300, 60, 5.0
    hits = 0
    for _ in range(trials):
        sample = rng.exponential(scale, n)
        _, low, high = mean_with_confidence(sample, 0.9, method="bootstrap", rng=rng, n_bootstrap=400)
        hits += low <= scale <= high
    assert 0.82 <= hits / trials <= 0.96, f"90% bootstrap interval covered ⟨T⟩ in {hits / trials:.3f} of trials"
    sample = rng.exponential(scale, n)
    a = mean_with_confidence(sample, method="bootstrap", rng=np.random.default_rng(1), n_bootstrap=200)
    b = mean_with_confidence(sample, method="bootstrap", rng=np.random.default_rng(1), n_bootstrap=200)
    assert a == b, "the bootstrap must depend only on the generator passed in"
    with pytest.raises(ValueError, match="Generator"):
        mean_with_confidence(sample, method="bootstrap")


def test_control_map_history_and_settling():
    q = np.zeros((4, 3, 2))
    q[1, 0, 1] = 1.0
    q[2, 0, 1] = 1.0
    q[2, 2, 1] = 0.5
    q[3] = q[2]
    q[3, 1] = [2.0, 2.0]          # tie: lowest index
    steps, maps = control_map_history([0, 100, 200, 300], q)
    np.testing.assert_array_equal(maps, [[0, 0, 0], [1, 0, 0], [1, 0, 1], [1, 0, 1]],
                                  err_msg="control map = greedy action per state, ties to action 0")
    assert last_control_map_change(steps, maps) == 200, "the map settled at the last change"
    assert last_control_map_change(steps, maps[:1]) == 0


def test_steady_state_mean_excludes_transient():
    assert steady_state_mean(ARRIVAL, TRAVEL, 3.0) == pytest.approx(2.5), \
        "⟨T⟩ = mean over arrivals after the learning transient"
    assert np.isnan(steady_state_mean(ARRIVAL, TRAVEL, 10.0))


def test_tail_decay_time_is_unbiased_for_small_samples():
    """Rényi: excesses over an order statistic of exponential data are iid exponential, so τ̂ is unbiased."""
    rng = np.random.default_rng(3)
    scale = 2.0
    taus = [fit_exponential_tail(rng.exponential(scale, 21), 0.5)["tau"] for _ in range(3000)]
    assert np.mean(taus) == pytest.approx(scale, rel=0.03), \
        f"mean ML decay time {np.mean(taus):.4f} of 10-point tails is biased against {scale}"
