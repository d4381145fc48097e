"""Model error, measurement noise and actuator disturbance (predrl.experiment.uncertainty): zero
settings
reproduce today's runs and hashes, a parameter mismatch gives the hand-computed one-step
prediction error, the noise and disturbance are the seeded draws, bad values one-line errors."""

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import predrl
from predrl.agents import Agent
from predrl.engine import model
from predrl.episode import start_angle
from predrl.experiment.config import ConfigError, config_hash, to_plain
from predrl.systems import from_config
from tests import reference_loops
from tests.conftest import make_cfg

ROOT = Path(__file__).resolve().parent.parent
ZERO = ["agent.model.error=0", "agent.model.params={}", "noise.std=0",
        "disturbance.std=[0,0]", "disturbance.bias=0"]


def _old_hash(cfg) -> str:
    """The config hash as computed before these keys existed: the same blob without them."""
    d = to_plain(cfg)
    for k in ("runner", "study", "results_dir", "noise", "disturbance", "sampling_time",
              "step_multiplier", "horizon"):
        d.pop(k, None)
    # agent.module (null for a built-in agent), slsqp_impl, hessian, calf, critic.eigen and
    # critic.td_n at their defaults did not exist then either
    d["agent"] = {k: v for k, v in d["agent"].items()
                  if k not in ("name", "model", "module", "slsqp_impl", "hessian", "calf")}
    d["agent"]["critic"] = {k: v for k, v in d["agent"]["critic"].items()
                            if k not in ("eigen", "td_n")}
    d["experiment"] = {k: v for k, v in d["experiment"].items() if k != "runs"}
    blob = json.dumps(d, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:10]


def test_zero_error_and_noise_reproduce_the_runs_and_hash():
    name = "rql_N5_run1"
    overrides, run = reference_loops.CASES[name]
    plain = make_cfg(*overrides, "log.interval=0")
    cfg = make_cfg(*overrides, *ZERO, "log.interval=0")
    ref = reference_loops._digest(predrl.run_episode(plain, run))
    assert reference_loops._digest(predrl.run_episode(cfg, run)) == ref
    # the engine's noise and disturbance path, fed all-zero draws and the model parameters as
    # another array of the same numbers, gives the same run bit for bit
    agent = Agent(plain)
    x0 = from_config(plain).start_state(start_angle(0, run))
    settings = agent.settings(plain, run)
    n = settings[3].n_steps
    zero = settings[4]._replace(model_params=agent.params.copy(), noise=np.zeros((n, 5)),
                                disturbance=np.zeros((n, 2)))
    a = agent.system.engine.loop.episode(x0, *settings)
    b = agent.system.engine.loop.episode(x0, *settings[:4], zero)
    assert np.array_equal(a.log, b.log) and a.total_cost == b.total_cost
    assert np.array_equal(a.weights, b.weights) and a.stats == b.stats
    assert config_hash(cfg) == config_hash(plain) == _old_hash(plain)
    noisy = make_cfg(*overrides, "noise.std=0.01", "log.interval=0")
    assert config_hash(noisy) != config_hash(plain)
    assert to_plain(noisy)["noise"] == {"std": 0.01}  # stored in the run's config


def test_parameter_mismatch_gives_the_hand_computed_one_step_error():
    # s = 1: the predictor steps by δ; from rest (v = ω = 0) Euler predicts v̂ = F δ / m̂,
    # ω̂ = M δ / Î, α̂ = α0, while the exact plant reaches v = F δ / m, ω = M δ / I and
    # α = α0 + M δ² / (2 I)
    dt, e_m, e_i = 0.01, -0.2, 0.25
    cfg = make_cfg("agent=mpc", f"sampling_time={dt}", "step_multiplier=1",
                   f"experiment.t_final={3 * dt}", "log.interval=0",
                   f"agent.model.error={{mass:{e_m},inertia:{e_i}}}")
    m, inertia = 10.0, 1.0
    agent = Agent(cfg)
    assert list(agent.model_params) == [m * (1 + e_m), inertia * (1 + e_i)]
    assert list(agent.params) == [m, inertia]
    x0 = from_config(cfg).start_state(start_angle(0, 0))
    df, _ = predrl.run_episode(cfg, 0)
    F, M = df.F.iloc[0], df.M.iloc[0]
    x1 = df[["x", "y", "alpha", "v", "omega"]].iloc[1].to_numpy()
    # the plant ran with the true parameters
    assert x1[3] == pytest.approx(F * dt / m, rel=1e-12)
    assert x1[4] == pytest.approx(M * dt / inertia, rel=1e-12)
    # the actor planned with the model's: every action of the loop is the mismatched agent's
    # plan at the logged state (MPC: the plans warm-start alike), not the exact model's
    long = make_cfg("agent=mpc", f"sampling_time={dt}", "step_multiplier=1",
                    "experiment.t_final=3", "log.interval=0",
                    f"agent.model.error={{mass:{e_m},inertia:{e_i}}}")
    traj, _ = predrl.run_episode(long, 0)
    states = traj[["x", "y", "alpha", "v", "omega"]].to_numpy()
    mismatched, exact = Agent(long), Agent(make_cfg("agent=mpc", f"sampling_time={dt}",
                                                    "step_multiplier=1"))
    differs = 0
    for k in range(len(traj)):
        u = mismatched.plan(states[k])[0]
        assert np.array_equal(u, traj[["F", "M"]].to_numpy()[k])
        differs += not np.array_equal(exact.plan(states[k])[0], u)
    assert differs > 0
    pred = np.empty(5)
    model.predict_step(x0, np.array([F, M]), dt, agent.model_params, model.EULER, pred,
                       np.empty((0, 7)), np.empty((12, 7)))
    err = pred - x1
    assert err[3] == pytest.approx(F * dt * (1 / (m * (1 + e_m)) - 1 / m), rel=1e-9)
    assert err[4] == pytest.approx(M * dt * (1 / (inertia * (1 + e_i)) - 1 / inertia),
                                   rel=1e-9)
    assert err[2] == pytest.approx(-M * dt ** 2 / (2 * inertia), rel=1e-9)


def test_absolute_model_params_and_one_error_for_all():
    cfg = make_cfg("agent.model.params={mass:8.5}", "agent.model.error={inertia:0.5}")
    assert list(Agent(cfg).model_params) == [8.5, 1.5]
    assert list(Agent(make_cfg("agent.model.error=0.1")).model_params) == [10.0 * 1.1, 1.1]


def test_noise_and_disturbance_are_the_seeded_draws():
    dt, std, dstd, bias = 0.01, 0.05, [3.0, 1.0], [2.0, -1.0]
    over = ["agent=mpc", f"sampling_time={dt}", "experiment.t_final=3", "log.interval=0",
            f"noise.std={std}", f"disturbance.std=[{dstd[0]},{dstd[1]}]",
            f"disturbance.bias=[{bias[0]},{bias[1]}]"]
    cfg = make_cfg(*over)
    run = 2
    df, s = predrl.run_episode(cfg, run)
    # the draws, built here from numpy's generator seeded by (seed, run, stream)
    n = len(df)
    noise = np.random.default_rng([0, run, 1]).standard_normal((n, 5)) * std
    dist0 = np.array(bias) + np.random.default_rng([0, run, 2]).standard_normal(2) * dstd
    x0 = from_config(cfg).start_state(start_angle(0, run))
    # every action is the plan at the state the agent saw, x_k + noise_k (MPC: the plans
    # warm-start alike), and at some samples not the plan at the plant's x_k
    states = df[["x", "y", "alpha", "v", "omega"]].to_numpy()
    seen, blind = Agent(cfg), Agent(cfg)
    differs = 0
    for k in range(n):
        u = seen.plan(states[k] + noise[k])[0]
        assert np.array_equal(u, df[["F", "M"]].to_numpy()[k])
        differs += not np.array_equal(blind.plan(states[k])[0], u)
    assert differs > 0
    F, M = df.F.iloc[0], df.M.iloc[0]
    # the plant received the action plus the disturbance (from rest: v = (F + d) δ / m)
    assert df.v.iloc[1] == pytest.approx((F + dist0[0]) * dt / 10.0, rel=1e-12)
    assert df.omega.iloc[1] == pytest.approx((M + dist0[1]) * dt / 1.0, rel=1e-12)
    # the logged state is the plant's (noise-free start)
    assert np.array_equal(df[["x", "y", "alpha", "v", "omega"]].iloc[0].to_numpy(), x0)
    # the same seed: bit for bit the same run; another seed of the draws: another run
    df2, s2 = predrl.run_episode(make_cfg(*over), run)
    assert df2.equals(df) and s2 == s
    other = Agent(cfg).settings(make_cfg(*over, "experiment.seed=1"), run)[4]
    same = Agent(cfg).settings(cfg, run)[4]
    assert not np.array_equal(other.noise, same.noise)
    assert not np.array_equal(other.disturbance, same.disturbance)
    clean, _ = predrl.run_episode(make_cfg(*over[:4]), run)
    assert not np.array_equal(clean.to_numpy(), df.to_numpy())


def test_noise_under_rcognitas_clock_is_reproducible():
    over = ["profile=rcognita", "agent=rql", "experiment.t_final=0.3", "noise.std=0.02",
            "disturbance.std=1", "log.interval=0"]
    a, sa = predrl.run_episode(make_cfg(*over), 0)
    b, sb = predrl.run_episode(make_cfg(*over), 0)
    assert a.equals(b) and sa == sb
    c, _ = predrl.run_episode(make_cfg(*over[:3], "log.interval=0"), 0)
    assert len(c) == len(a) and not np.array_equal(c.to_numpy(), a.to_numpy())


@pytest.mark.parametrize("override, message", [
    ("agent.model.error={foo:0.1}", "agent.model.error={'foo': 0.1}: unknown foo"),
    ("agent.model.error=-1", "agent.model.error.mass=-1: must be a finite number > -1"),
    ("agent.model.error=[0.1,0.2]", "must be one number (every parameter) or {name: number"),
    ("agent.model.params={mass:0}", "agent.model.params.mass=0: must be > 0"),
    ("agent.model.params=3", "agent.model.params=3: must be null or {name: number"),
    ("noise.std=-0.1", "noise.std=-0.1: must be one number or 5 numbers (x, y, alpha, v, "
                       "omega), finite and >= 0"),
    ("noise.std=[0.1,0.1]", "noise.std=[0.1, 0.1]: must be one number or 5 numbers"),
    ("disturbance.std=abc", "disturbance.std='abc': must be one number or 2 numbers (F, M)"),
    ("disturbance.bias=[1,2,3]", "disturbance.bias=[1, 2, 3]: must be one number or 2 "
                                 "numbers (F, M), finite"),
])
def test_bad_values_one_line_error(override, message):
    with pytest.raises(ConfigError) as e:
        make_cfg(override)
    assert message in str(e.value) and "\n" not in str(e.value)


def test_both_relative_and_absolute_for_one_parameter_is_refused():
    with pytest.raises(ConfigError, match="mass also has a non-zero agent.model.error"):
        make_cfg("agent.model.params={mass:8}", "agent.model.error={mass:0.1}")


def test_cli_bad_noise_exits_2_with_one_line(tmp_path):
    p = subprocess.run([sys.executable, "-m", "predrl", "noise.std=-1",
                        f"results_dir={tmp_path}"], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)
    assert p.returncode == 2
    lines = [line for line in p.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "noise.std=-1" in lines[0]
    assert not any(tmp_path.iterdir())
