"""The constant-velocity filter: converges under noise, ignores an outlier, restarts on a real jump."""

from __future__ import annotations

import numpy as np
import pytest

from bomp_ros.world.cv_filter import ConstantVelocityFilter, CvFilterConfig, CvOutcome

NOISE_M = 0.02


def track(filt: ConstantVelocityFilter, times: np.ndarray, positions: np.ndarray):
    estimate = filt.start(times[0], positions[0])
    outcomes = []
    for t, z in zip(times[1:], positions[1:]):
        update = filt.update(estimate, t, z)
        estimate = update.estimate
        outcomes.append(update.outcome)
    return estimate, outcomes


def walk(seed: int, velocity: tuple[float, float], n: int = 50, irregular: bool = False):
    rng = np.random.default_rng(seed)
    steps = rng.uniform(0.05, 0.5, n) if irregular else np.full(n, 0.2)
    times = np.concatenate([[0.0], np.cumsum(steps[1:])])
    truth = np.array([1.0, -2.0]) + times[:, None] * np.asarray(velocity)
    return times, truth, truth + rng.normal(0.0, NOISE_M, truth.shape)


@pytest.mark.parametrize("irregular", [False, True], ids=["5 Hz", "irregular stamps"])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_noisy_constant_velocity_is_estimated(seed: int, irregular: bool) -> None:
    velocity = (0.4, -0.25)
    times, truth, measured = walk(seed, velocity, irregular=irregular)
    estimate, outcomes = track(ConstantVelocityFilter(CvFilterConfig(position_std_m=NOISE_M)), times, measured)
    assert all(o == CvOutcome.ACCEPTED for o in outcomes)
    error = np.linalg.norm(estimate.velocity - velocity)
    assert error < 0.2 * np.linalg.norm(velocity)
    assert error < 3 * estimate.velocity_std_mps, "the filter knows how sure it is"
    assert np.linalg.norm(estimate.position - truth[-1]) < 2.5 * NOISE_M
    assert estimate.velocity_std_mps < 0.1 and estimate.updates == len(times)


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_a_still_object_under_noise_is_estimated_still(seed: int) -> None:
    times, _, measured = walk(seed, (0.0, 0.0))
    estimate, _ = track(ConstantVelocityFilter(CvFilterConfig(position_std_m=NOISE_M)), times, measured)
    assert np.hypot(*estimate.velocity) < 0.03


def test_one_outlier_is_gated_out() -> None:
    velocity = (0.3, 0.0)
    times, _, measured = walk(7, velocity)
    filt = ConstantVelocityFilter(CvFilterConfig(position_std_m=NOISE_M))
    clean, _ = track(filt, times, measured)
    spoiled = measured.copy()
    spoiled[30] += (0.0, 0.8)  # a reflection, or a neighbour's points for one scan
    estimate, outcomes = track(filt, times, spoiled)
    assert outcomes[29] == CvOutcome.REJECTED
    assert all(o == CvOutcome.ACCEPTED for i, o in enumerate(outcomes) if i != 29)
    np.testing.assert_allclose(estimate.velocity, clean.velocity, atol=0.02)
    # Ungated, the same outlier drags the estimate sideways.
    ungated, _ = track(ConstantVelocityFilter(CvFilterConfig(position_std_m=NOISE_M, gate_sigma=1e6)), times, spoiled)
    assert abs(ungated.velocity[1] - clean.velocity[1]) > 2 * abs(estimate.velocity[1] - clean.velocity[1])


def test_a_real_jump_restarts_the_filter_after_max_rejections() -> None:
    filt = ConstantVelocityFilter(CvFilterConfig(position_std_m=NOISE_M, max_rejections=3))
    estimate = filt.start(0.0, (0.0, 0.0))
    for k in range(1, 10):
        estimate = filt.update(estimate, 0.2 * k, (0.0, 0.0)).estimate
    outcomes = []
    for k in range(10, 13):  # the id now names an object 2 m away
        update = filt.update(estimate, 0.2 * k, (2.0, 0.0))
        estimate, outcomes = update.estimate, outcomes + [update.outcome]
    assert outcomes == [CvOutcome.REJECTED, CvOutcome.REJECTED, CvOutcome.RESTARTED]
    np.testing.assert_allclose(estimate.position, (2.0, 0.0))
    assert estimate.updates == 1 and estimate.velocity_std_mps == pytest.approx(1.0)


def test_old_measurements_and_bad_input() -> None:
    filt = ConstantVelocityFilter()
    estimate = filt.update(filt.start(0.0, (0.0, 0.0)), 1.0, (0.1, 0.0)).estimate
    stale = filt.update(estimate, 0.5, (5.0, 5.0))
    assert stale.outcome == CvOutcome.STALE and stale.estimate is estimate
    with pytest.raises(ValueError, match="position"):
        filt.update(estimate, 2.0, (float("nan"), 0.0))
    with pytest.raises(ValueError, match="position"):
        filt.start(0.0, (1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match="gate_sigma"):
        CvFilterConfig(gate_sigma=0.0)


def test_the_covariance_stays_symmetric_and_positive_over_many_updates() -> None:
    times, _, measured = walk(8, (0.2, 0.1), n=2000)
    estimate, _ = track(ConstantVelocityFilter(), times, measured)
    cov = estimate.covariance
    np.testing.assert_allclose(cov, cov.T, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
