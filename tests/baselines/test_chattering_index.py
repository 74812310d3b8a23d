"""baselines.experiments.chattering_index: a record shorter than its window is refused
by name; from one window on it is the RMS of u minus its centred moving average."""
import numpy as np
import pytest

from baselines.experiments import chattering_index


@pytest.mark.parametrize("T", [0, 1, 5, 19])
def test_shorter_than_one_window_is_refused(T):
    u = np.ones((T, 3, 2))
    with pytest.raises(ValueError, match=rf"at least one window of samples \(20 = 0.2 s at dt = 0.01 s\), got {T}$"):
        chattering_index(u, 0.01)


def test_one_window_and_longer():
    rng = np.random.default_rng(0)
    for T in (20, 21, 64):
        u = rng.normal(size=(T, 3, 2))
        c = chattering_index(u, 0.01)
        assert c.shape == (3, 2) and np.all(np.isfinite(c)) and np.all(c > 0)
    # a constant input has no chattering away from the ends; an alternating one has
    const = chattering_index(np.full((100, 1), 2.0), 0.01)
    alt = chattering_index(np.where(np.arange(100) % 2 == 0, 1.0, -1.0)[:, None], 0.01)
    assert const[0] == pytest.approx(0.0, abs=1e-12) and alt[0] == pytest.approx(1.0, abs=1e-12)
