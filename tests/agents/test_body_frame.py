"""The body-frame features of the residual observation (``body_frame=True``)."""
import json

import numpy as np
import pytest

from agents.common import DEFAULT_ENV, core_env, make_core
from agents.residual import BODY_FRAME_FEATURES, ResidualController, body_frame_features
from ftform_env.simulation import spawn_streams


def _stepped_core(kw=None, steps=15, batch=3):
    core = make_core(dict(DEFAULT_ENV if kw is None else kw), batch)
    core.reset(None, [spawn_streams(s) for s in range(11, 11 + batch)])
    rng = np.random.default_rng(0)
    for _ in range(steps):  # random inputs, so that every error and heading is nonzero
        core.step(rng.uniform(-1, 1, (batch, core.n, core.action_dim)))
    return core


def test_they_are_the_kanayama_errors_of_the_true_state():
    core = _stepped_core()
    f = body_frame_features(core.observe(), core.layout)
    assert f.shape == (3, core.n, BODY_FRAME_FEATURES)
    te = core.model.tracking_error(core)  # [x_e, y_e, θ_e] from the true state, ideal sensing
    assert np.abs(te[..., :2]).min() > 1e-4 and np.abs(te[..., 2]).min() > 1e-4
    np.testing.assert_allclose(f[..., 0:2] * 0.25, -te[..., :2], atol=2e-6)  # the observation is float32
    np.testing.assert_allclose(f[..., 2], np.cos(te[..., 2]), atol=2e-6)  # the observation is float32
    np.testing.assert_allclose(f[..., 3], -np.sin(te[..., 2]), atol=2e-6)  # the observation is float32
    r = core.model.reference_rates(core)
    v0, v = r["v0"][:, None], core.x[..., 4]
    # the v0 / v_i terms of the corrected (18): ẋ_e = ω_i y_e − v_i + v0 cos θ_e, ẏ_e = v0 sin θ_e − ω_i x_e
    np.testing.assert_allclose(f[..., 4] * 0.5, v0 * np.cos(te[..., 2]) - v, atol=2e-6)  # the observation is float32
    np.testing.assert_allclose(f[..., 5] * 0.5, v0 * np.sin(te[..., 2]), atol=2e-6)  # the observation is float32


@pytest.mark.parametrize("mode", ["pure", "residual"])
def test_the_controller_appends_them_before_the_previous_input(mode):
    core = _stepped_core(batch=2)
    kw = dict(baseline_params="default") if mode == "residual" else {}
    plain = ResidualController(core_env(core), mode=mode, **kw)
    body = ResidualController(core_env(core), mode=mode, body_frame=True, **kw)
    obs = core.observe()
    r0, r1 = plain.observe(obs), body.observe(obs)
    I = core.input_dim
    assert body.obs_dim == plain.obs_dim + BODY_FRAME_FEATURES == r1.shape[-1]
    np.testing.assert_array_equal(r1[..., : r0.shape[-1] - I], r0[..., :-I])
    np.testing.assert_array_equal(r1[..., -I:], r0[..., -I:])
    np.testing.assert_allclose(r1[..., -I - BODY_FRAME_FEATURES: -I], body_frame_features(obs, core.layout), rtol=1e-6)


def test_clipped_far_from_the_slot():
    core = _stepped_core(batch=1, steps=0)
    obs = core.observe().copy()
    obs[..., core.layout["own"].start] = 1e3  # 1 km of slot error
    f = body_frame_features(obs, core.layout)
    assert np.all(np.isfinite(f)) and np.abs(f).max() == 10.0


def test_the_hmas_has_no_body_frame():
    from agents.common import make_env_kwargs

    core = make_core(make_env_kwargs("ideal", "hmas"), 1, "hmas")
    with pytest.raises(ValueError, match="body_frame applies to the WMR"):
        ResidualController(core_env(core), mode="pure", env_family="hmas", body_frame=True)


def test_a_checkpoint_keeps_them(tmp_path):
    pytest.importorskip("stable_baselines3")
    from agents.loading import MANIFEST, CheckpointError, load_agent
    from agents.train import train

    out = tmp_path / "body"
    train("ppo", timesteps=100, seed=0, out=out, pure_rl=True, body_frame=True, eval_seeds=1, eval_every=10_000,
          progress=False, tensorboard=False, env_overrides={"max_cycles": 30}, hyperparams={"n_steps": 4, "batch_size": 48})
    agent = load_agent(out / "last")
    assert agent.controller.body_frame is True
    man = out / "last" / MANIFEST
    meta = json.loads(man.read_text())
    assert meta["body_frame"] is True and meta["residual_obs_dim"] == agent.controller.obs_dim
    from agents.cli import main
    from agents.compare import ZERO

    cmp = tmp_path / "cmp"
    assert main(["compare", str(out / "last"), "--out", str(cmp), "--seeds", "2", "--no-plots", "--no-progress"]) == 0
    doc = json.loads((cmp / "compare.json").read_text())
    assert ZERO in doc["policies"] and doc["best_scripted"] != ZERO
    (label,) = [k for k, r in doc["policies"].items() if r.get("checkpoint")]
    z = doc["policies"][label]["paired"]["vs_zero_input"]
    assert z["against"] == ZERO and z["n"] == 2
    assert f"| {label} | {ZERO} |" in (cmp / "compare.md").read_text()
    for bad, match in ((False, "with the body-frame features|residual_obs_dim"), ("yes", "body_frame")):
        meta["body_frame"] = bad
        man.write_text(json.dumps(meta))
        with pytest.raises(CheckpointError, match=match):
            load_agent(out / "last")
