"""The QBot-limits study from the corners of the initial-error box, with and without the
tuned presets' input filter."""
import numpy as np
import pytest

from baselines.experiments import QBOT_LIMITS
from baselines.params import WMRParams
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


# every WMR mode with its default gains (params=None); the input peaks come in the first
# steps and the speed peak by 3 s (measured: the same peaks over 3 s as over 30 s)
_MODES = [("broadcast", None), ("distributed", None), ("distributed", dict(leader_access="pinned")),
          ("observer", None), ("observer", dict(leader_access="pinned")), ("jacobi", None), ("centralized", None)]


@pytest.mark.parametrize("law", ["fixed-time", "linear"])
@pytest.mark.parametrize("mode, extra", _MODES, ids=lambda v: v if isinstance(v, str) else ("pinned" if v else "broadcast"))
def test_the_default_gains_stay_inside_the_qbot_limits_from_the_box_corners_in_every_mode(law, mode, extra):
    from baselines.policies import LinearConsensusWMRPolicy

    factory = None if law == "fixed-time" else (lambda e: LinearConsensusWMRPolicy(e, mode=mode))
    m = wmr_limits_study(mode=mode, env_options=extra, duration=3.0, policy_factory=factory)
    assert m["teams"] == 512 and m["mode"] == mode
    assert m["within_qbot_limits"], m
    assert m["peak_angular_accel_rad_s2"] <= QBOT_LIMITS["angular_accel"]
    assert m["peak_linear_accel_m_s2"] <= QBOT_LIMITS["linear_accel"]
    assert m["peak_speed_m_s"] <= QBOT_LIMITS["speed"] and m["clipped_teams"] == 0


def test_the_coupled_closures_get_their_own_defaults_and_the_others_keep_wmr_default():
    env_modes = {"broadcast": WMRParams.default(), "jacobi": WMRParams.coupled(), "centralized": WMRParams.coupled()}
    for mode, want in env_modes.items():
        assert WMRParams.for_mode(mode) == want
    assert WMRParams.for_mode("distributed") == WMRParams.for_mode("observer") == WMRParams.default()
    assert WMRParams.coupled() != WMRParams.default()
    with pytest.raises(ValueError, match="mode must be one of .* got 'relay'"):
        WMRParams.for_mode("relay")
    # why: WMRParams.default() on the coupled closures leaves the limits (measured: jacobi
    # 4.42 rad/s², 2.72 m/s², 0.613 m/s; centralized 3.91, 2.24, 0.602)
    for mode in ("jacobi", "centralized"):
        m = wmr_limits_study(params=WMRParams.default(), mode=mode, duration=0.1)
        assert not m["within_qbot_limits"] and m["peak_linear_accel_m_s2"] > QBOT_LIMITS["linear_accel"], m


def test_the_coupled_defaults_settle_from_every_box_corner():
    # measured slowest settling: jacobi 22.02 s (WMRParams.default(): 17.36 s)
    m = wmr_limits_study(mode="jacobi", duration=24.0)
    assert m["settled_teams"] == 512 and m["settling_time_max_s"] < 23.0, m
