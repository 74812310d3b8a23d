"""The QBot-limits study from the corners of the initial-error box, with and without the
tuned presets' input filter."""
import numpy as np

from baselines.experiments import QBOT_LIMITS
from baselines.studies import wmr_limits_study


def test_the_filter_path_reports_the_applied_peaks_and_checks_those():
    plain = wmr_limits_study("default", duration=1.0)
    tuned = wmr_limits_study("tuned:qbot_realistic", duration=1.0)
    assert "peak_applied_linear_accel_m_s2" not in plain and plain["teams"] == 512
    assert tuned["input_filter_tau_s"] > 0.05
    # a first-order low-pass of the clipped command never exceeds the command's range,
    # and from rest it lags the law's peak
    for applied, law in (("peak_applied_angular_accel_rad_s2", "peak_angular_accel_rad_s2"),
                         ("peak_applied_linear_accel_m_s2", "peak_linear_accel_m_s2")):
        assert 0 < tuned[applied] < tuned[law]
    expect = (tuned["peak_applied_angular_accel_rad_s2"] <= QBOT_LIMITS["angular_accel"]
              and tuned["peak_applied_linear_accel_m_s2"] <= QBOT_LIMITS["linear_accel"]
              and tuned["peak_speed_m_s"] <= QBOT_LIMITS["speed"] and tuned["clipped_teams"] == 0)
    assert tuned["within_qbot_limits"] is expect
    assert np.isfinite(plain["peak_speed_m_s"])
