"""Toppra retiming of executor legs: within the limits, rest to rest, on the waypoints' path."""

from pathlib import Path

import numpy as np

from drake_pickplace.execution.retiming import LIMIT_MARGIN, retime_leg, retime_leg_report

DATA = Path(__file__).parent / "data"


def _check_samples(robot, t, q, waypoints):
    dt = np.diff(t)
    v = np.diff(q, axis=0) / dt[:, None]
    assert np.all(np.abs(v) <= robot.velocity_limit / LIMIT_MARGIN + 1e-6)
    assert np.all(q >= robot.position_lower - 1e-9) and np.all(q <= robot.position_upper + 1e-9)
    np.testing.assert_allclose(q[0], waypoints[0], atol=1e-9)
    np.testing.assert_array_equal(q[-1], waypoints[-1])


def test_straight_leg_is_retimed_within_the_limits(panda):
    waypoints = np.linspace(panda.nominal_q, panda.nominal_q + 0.4, 30)
    t, q = retime_leg(panda, waypoints)
    _check_samples(panda, t, q, waypoints)
    # rest to rest at the joints' limits: no faster than the slowest joint allows
    assert t[-1] >= 0.4 / np.min(panda.velocity_limit)


def test_leg_along_a_joint_limit_is_retimed(panda):
    """A metric-IK leg (the benchmark's 50-object Panda seed-box layout 0, DeLaN order, leg 25)
    that runs along a joint's position limit: Toppra failed on its 0.01 / 0.05 / 0.15 rad knot
    spacings and succeeds on 0.1."""
    waypoints = np.load(DATA / "panda_leg_along_joint_limit.npy")
    assert np.min(np.minimum(waypoints - panda.position_lower,
                             panda.position_upper - waypoints)) == 0.0
    t, q = retime_leg(panda, waypoints)
    _check_samples(panda, t, q, waypoints)


def test_retiming_report_says_which_knots_retimed_a_leg(panda, caplog):
    """The leg along a joint limit: three failed tries reported, Drake's messages held back."""
    from drake_pickplace.execution.retiming import retime_leg_report

    waypoints = np.load(DATA / "panda_leg_along_joint_limit.npy")
    with caplog.at_level("WARNING", logger="drake"):
        t, q, report = retime_leg_report(panda, waypoints)
    assert report == {"knot_spacing": 0.1, "failed_tries": 3}
    assert not [r for r in caplog.records if r.getMessage().startswith("Toppra")]
    _, _, straight = retime_leg_report(panda, np.linspace(panda.nominal_q,
                                                          panda.nominal_q + 0.4, 30))
    assert straight["failed_tries"] == 0


def test_a_leg_too_short_for_toppra_takes_one_sample_period(panda):
    q = panda.nominal_q
    t, samples, report = retime_leg_report(panda, np.array([q, q + 1e-8, q + 3e-8]))
    np.testing.assert_array_equal(t, [0.0, 0.02])
    np.testing.assert_array_equal(samples[-1], q + 3e-8)
    assert report["failed_tries"] == 0
