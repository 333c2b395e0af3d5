"""A Gymnasium environment on the twin: ``beamtwin.gym.BeamEnv``, registered as
``beamtwin/Beam-v0`` when this module is imported (``gymnasium.make("beamtwin/Beam-v0")``).

- observation: the A/D channels ``[accel_v, pzt_sensor_v]`` (V) of the last ``history`` ticks,
  newest first (float32, within the A/D's range);
- action: the D/A command (V), one number within ±``dac_limit_v``;
- reward: ``-(tip_accel_mps2**2 + rho * dac_v**2) * tick_s`` per tick (the truth channel, not the
  noisy sensor);
- an episode starts from a seeded random tap (an impulse at the tip, 0.5-1.5 times the rig's
  default, either sign) or release (a held tip deflection let go, 0.5-1.5 times the default),
  and is ``truncated`` after ``episode_s``; nothing terminates it early;
- ``BeamVectorEnv(num_envs)``: as many, stepped together in parallel threads in Rust;
- rendering: the renderer has no Python adapter, so ``render_modes`` is empty and ``render()``
  returns ``None``.
"""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

try:
    import gymnasium as gym
except ImportError as e:  # the package itself needs only NumPy
    raise ImportError("beamtwin.gym needs Gymnasium: pip install gymnasium (or pip install './python[gym]')") from e
from gymnasium import spaces
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ._beamtwin import Twin, TwinBatch

ENV_ID = "beamtwin/Beam-v0"


def draw_episode(rng: np.random.Generator, kind: str) -> tuple[str, int]:
    """An episode's excitation spec and noise seed, drawn from `rng`: a tap of 0.5-1.5 times
    0.01 N*s of either sign, or a release of 0.5-1.5 times 0.01 m (`kind` random, tap, release)."""
    if kind == "random":
        kind = "tap" if rng.random() < 0.5 else "release"
    scale = rng.uniform(0.5, 1.5)
    if kind == "tap":
        spec = f"tap:{float(0.01 * scale * rng.choice([-1.0, 1.0]))!r}"
    else:
        spec = f"release:{float(0.01 * scale)!r}"
    return spec, int(rng.integers(0, 2**63 - 1))


def _check(episode_s: float, rho: float, history: int, excite: str) -> None:
    if history < 1:
        raise ValueError(f"history must be >= 1, got {history}")
    if not (np.isfinite(episode_s) and episode_s > 0):
        raise ValueError(f"episode_s must be > 0, got {episode_s}")
    if not (np.isfinite(rho) and rho >= 0):
        raise ValueError(f"rho must be >= 0, got {rho}")
    if excite not in ("random", "tap", "release"):
        raise ValueError(f"excite must be random, tap or release, got {excite!r}")


class BeamEnv(gym.Env):
    """The twin under a learned or hand-written D/A law (see the module docstring)."""

    metadata: dict[str, Any] = {"render_modes": []}

    def __init__(
        self,
        model: str = "linear",
        rig: Optional[str] = None,
        episode_s: float = 2.0,
        rho: float = 1e-2,
        history: int = 1,
        dac_limit_v: Optional[float] = None,
        excite: str = "random",
        noise: bool = True,
        render_mode: Optional[str] = None,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode {render_mode!r}: BeamEnv renders nothing (no Python adapter for the renderer)")
        _check(episode_s, rho, history, excite)
        self.render_mode = None
        self.twin = Twin(rig=rig, model=model, noise=noise)
        self.tick_s = self.twin.tick_s
        self.rho = float(rho)
        self.history = int(history)
        self.excite_kind = excite
        self.max_ticks = int(round(episode_s / self.tick_s))
        limit = self.twin.dac_limit_v if dac_limit_v is None else float(dac_limit_v)
        if not (np.isfinite(limit) and 0 < limit <= self.twin.dac_limit_v):
            raise ValueError(f"dac_limit_v must be in (0, {self.twin.dac_limit_v}], got {dac_limit_v}")
        self.dac_limit_v = limit
        adc = self.twin.adc_range_v
        self.observation_space = spaces.Box(-adc, adc, shape=(2 * self.history,), dtype=np.float32)
        self.action_space = spaces.Box(-limit, limit, shape=(1,), dtype=np.float32)
        self._hist = np.zeros(2 * self.history, dtype=np.float32)
        self._excite = "none"

    def _push(self, o: dict[str, float]) -> np.ndarray:
        self._hist = np.roll(self._hist, 2)
        self._hist[0] = o["accel_v"]
        self._hist[1] = o["pzt_sensor_v"]
        return self._hist.copy()

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict[str, Any]] = None):
        super().reset(seed=seed)
        spec, noise_seed = draw_episode(self.np_random, self.excite_kind)
        if options and "excite" in options:
            spec = str(options["excite"])
        o = self.twin.reset(seed=noise_seed, excite=spec)
        self._excite = spec
        self._hist[:] = 0.0
        return self._push(o), {"excite": spec, "time_s": o["time_s"]}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (1,):
            raise ValueError(f"action must hold one number (the D/A volts), got shape {np.shape(action)}")
        u = float(np.clip(a[0], -self.dac_limit_v, self.dac_limit_v)) if np.isfinite(a[0]) else float(a[0])
        o = self.twin.step(u)  # a non-finite command raises BeamtwinError naming dac_v
        reward = -(o["tip_accel_mps2"] ** 2 + self.rho * o["dac_v"] ** 2) * self.tick_s
        truncated = self.twin.ticks >= self.max_ticks
        info = {"time_s": o["time_s"], "tip_accel_mps2": o["tip_accel_mps2"], "dac_v": o["dac_v"]}
        return self._push(o), float(reward), False, truncated, info

    def render(self) -> None:
        return None


class BeamVectorEnv(VectorEnv):
    """`num_envs` BeamEnvs stepped together: one `TwinBatch`, each tick of all twins in parallel
    threads in Rust (the GIL released). The same episodes as `BeamEnv`: sub-env i reset with seed
    s + i plays what `BeamEnv().reset(seed=s + i)` plays. Autoreset: next step (Gymnasium's
    default) — the step after a truncation resets that sub-env and returns its first observation
    with reward 0."""

    metadata: dict[str, Any] = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 2,
        model: str = "linear",
        rig: Optional[str] = None,
        episode_s: float = 2.0,
        rho: float = 1e-2,
        history: int = 1,
        dac_limit_v: Optional[float] = None,
        excite: str = "random",
        noise: bool = True,
    ) -> None:
        _check(episode_s, rho, history, excite)
        self.batch = TwinBatch(num_envs, rig=rig, model=model, noise=noise)
        self.num_envs = int(num_envs)
        self.tick_s = self.batch.tick_s
        self.rho, self.history, self.excite_kind = float(rho), int(history), excite
        self.max_ticks = int(round(episode_s / self.tick_s))
        limit = self.batch.dac_limit_v if dac_limit_v is None else float(dac_limit_v)
        if not (np.isfinite(limit) and 0 < limit <= self.batch.dac_limit_v):
            raise ValueError(f"dac_limit_v must be in (0, {self.batch.dac_limit_v}], got {dac_limit_v}")
        self.dac_limit_v = limit
        adc = self.batch.adc_range_v
        self.single_observation_space = spaces.Box(-adc, adc, shape=(2 * self.history,), dtype=np.float32)
        self.single_action_space = spaces.Box(-limit, limit, shape=(1,), dtype=np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._hist = np.zeros((self.num_envs, 2 * self.history), dtype=np.float32)
        self._rngs = [np.random.default_rng() for _ in range(self.num_envs)]
        self._done = np.zeros(self.num_envs, dtype=bool)
        self.render_mode = None

    def _reset_one(self, i: int) -> str:
        spec, noise_seed = draw_episode(self._rngs[i], self.excite_kind)
        o = self.batch.reset(i, seed=noise_seed, excite=spec)
        self._hist[i] = 0.0
        self._hist[i, 0], self._hist[i, 1] = o["accel_v"], o["pzt_sensor_v"]
        return spec

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            seeds = [seed + i for i in range(self.num_envs)] if isinstance(seed, int) else list(seed)
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        specs = [self._reset_one(i) for i in range(self.num_envs)]
        self._done[:] = False
        return self._hist.copy(), {"excite": np.array(specs)}

    def step(self, actions):
        a = np.asarray(actions, dtype=np.float64).reshape(self.num_envs, -1)
        if a.shape[1] != 1:
            raise ValueError(f"actions must hold one number per sub-env, got shape {np.shape(actions)}")
        u = np.where(np.isfinite(a[:, 0]), np.clip(a[:, 0], -self.dac_limit_v, self.dac_limit_v), a[:, 0])
        o = self.batch.step(u)  # a non-finite command raises BeamtwinError naming dac_v[i]
        rewards = -(o["tip_accel_mps2"] ** 2 + self.rho * o["dac_v"] ** 2) * self.tick_s
        self._hist = np.roll(self._hist, 2, axis=1)
        self._hist[:, 0], self._hist[:, 1] = o["accel_v"], o["pzt_sensor_v"]
        for i in np.flatnonzero(self._done):
            self._reset_one(int(i))
            rewards[i] = 0.0
        truncated = (o["ticks"] >= self.max_ticks) & ~self._done
        self._done = truncated.copy()
        return self._hist.copy(), rewards, np.zeros(self.num_envs, dtype=bool), truncated, {}


def register_envs() -> None:
    """Register ``beamtwin/Beam-v0`` (done on import; safe to call again)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="beamtwin.gym:BeamEnv", vector_entry_point="beamtwin.gym:BeamVectorEnv")


register_envs()
