"""BeamEnv: Gymnasium's own checker, and a reward that means what it says."""

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import beamtwin
import beamtwin.gym
from beamtwin.gym import BeamEnv


def test_check_env_passes():
    check_env(BeamEnv())
    check_env(BeamEnv(model="rapier", history=4, episode_s=0.2))


def test_it_is_registered_and_made_by_id():
    env = gym.make("beamtwin/Beam-v0", episode_s=0.1)
    obs, info = env.reset(seed=1)
    assert obs.shape == (2,) and info["excite"].split(":")[0] in ("tap", "release")
    steps, truncated = 0, False
    while not truncated:
        obs, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        assert not terminated and reward <= 0.0
        steps += 1
    assert steps == 50


def test_the_same_seed_gives_the_same_episode():
    a, b = BeamEnv(), BeamEnv()
    oa, ia = a.reset(seed=11)
    ob, ib = b.reset(seed=11)
    assert ia == ib
    for _ in range(100):
        ra = a.step(np.array([0.3], dtype=np.float32))
        rb = b.step(np.array([0.3], dtype=np.float32))
        np.testing.assert_array_equal(ra[0], rb[0])
        assert ra[1] == rb[1]
    draws = {BeamEnv().reset(seed=s)[1]["excite"] for s in range(6)}
    assert len(draws) == 6


class NumpyApf:
    """The APF law (Eq. 15) in NumPy: u = -Ka * a(t - dt) * a/(s+a) * b/(s+b) on the
    accelerometer channel, a fractional delay line and two first-order low-passes (exact
    discretisation), clipped to the D/A."""

    def __init__(self, tick_s, gain=6.0, delay_s=0.0288, fa_hz=35.0, fb_hz=20.0, limit_v=5.0):
        d = delay_s / tick_s
        self.whole, self.frac = int(math.floor(d + 1e-9)), d - math.floor(d + 1e-9)
        self.buf = np.zeros(self.whole + 2)
        self.ca, self.cb = math.exp(-2 * math.pi * fa_hz * tick_s), math.exp(-2 * math.pi * fb_hz * tick_s)
        self.ya = self.yb = 0.0
        self.gain, self.limit_v = gain, limit_v

    def __call__(self, obs):
        self.buf = np.roll(self.buf, 1)
        self.buf[0] = obs[0]
        delayed = (1 - self.frac) * self.buf[self.whole] + self.frac * self.buf[self.whole + 1]
        self.ya = self.ca * self.ya + (1 - self.ca) * delayed
        self.yb = self.cb * self.yb + (1 - self.cb) * self.ya
        return np.array([np.clip(-self.gain * self.yb, -self.limit_v, self.limit_v)], dtype=np.float32)


def score(policy_for, episodes=20, episode_s=3.0):
    env = BeamEnv(episode_s=episode_s)
    total = []
    for seed in range(episodes):
        obs, _ = env.reset(seed=seed)
        policy = policy_for(env)
        ret, truncated = 0.0, False
        while not truncated:
            obs, r, _, truncated, _ = env.step(policy(obs))
            ret += r
        total.append(ret)
    return np.array(total)


def test_a_numpy_apf_policy_scores_better_than_no_action_over_20_seeded_episodes():
    zero = score(lambda env: (lambda obs: np.zeros(1, dtype=np.float32)))
    apf = score(lambda env: NumpyApf(env.tick_s, limit_v=env.dac_limit_v))
    print(f"mean return: zero action {zero.mean():.4g}, NumPy APF {apf.mean():.4g}")
    assert np.all(zero < 0) and np.all(apf < 0)
    # The law damps modes 1 and 2 about 4x (zeta 0.005 -> 0.02; the tap's first swing and the
    # modes above it are the law's to leave): over 10 % off the total cost, no episode worse.
    assert apf.sum() > zero.sum() * 0.9, (apf.sum(), zero.sum())
    assert np.all(apf > zero), (apf, zero)


def test_bad_actions_raise():
    env = BeamEnv()
    env.reset(seed=0)
    with pytest.raises(beamtwin.BeamtwinError, match="dac_v"):
        env.step(np.array([np.nan], dtype=np.float32))
    with pytest.raises(ValueError, match="one number"):
        env.step(np.zeros(3, dtype=np.float32))
    with pytest.raises(ValueError, match="render_mode"):
        BeamEnv(render_mode="human")


def test_the_vector_env_plays_the_same_episodes_as_single_envs_and_autoresets():
    from beamtwin.gym import BeamVectorEnv

    n, ticks = 3, 25
    venv = BeamVectorEnv(num_envs=n, episode_s=ticks * 0.002, history=2)
    singles = [BeamEnv(episode_s=ticks * 0.002, history=2) for _ in range(n)]
    obs, info = venv.reset(seed=40)
    for i, env in enumerate(singles):
        o, inf = env.reset(seed=40 + i)
        np.testing.assert_array_equal(obs[i], o)
        assert info["excite"][i] == inf["excite"]
    assert venv.observation_space.shape == (n, 4) and venv.action_space.shape == (n, 1)
    rng = np.random.default_rng(1)
    for k in range(ticks):
        act = rng.uniform(-2, 2, (n, 1)).astype(np.float32)
        obs, rew, term, trunc, _ = venv.step(act)
        for i, env in enumerate(singles):
            o, r, t, tr, _ = env.step(act[i])
            np.testing.assert_array_equal(obs[i], o)
            assert rew[i] == r and trunc[i] == tr and not term[i]
    assert trunc.all(), "every sub-env ends at the time limit"
    obs, rew, _, trunc, _ = venv.step(np.zeros((n, 1), dtype=np.float32))
    assert (rew == 0).all() and not trunc.any(), "the next step resets them"
    with pytest.raises(beamtwin.BeamtwinError, match=r"dac_v\[1\]"):
        venv.step(np.array([[0.0], [np.nan], [0.0]]))
    made = gym.make_vec("beamtwin/Beam-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert made.reset(seed=0)[0].shape == (2, 2)
