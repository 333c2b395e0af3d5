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
- rendering: the renderer has no Python adapter, so ``render_modes`` is empty and ``render()``
  returns ``None``.
"""

from __future__ import annotations

from typing import Any, Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from ._beamtwin import Twin

ENV_ID = "beamtwin/Beam-v0"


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
        if history < 1:
            raise ValueError(f"history must be >= 1, got {history}")
        if not (np.isfinite(episode_s) and episode_s > 0):
            raise ValueError(f"episode_s must be > 0, got {episode_s}")
        if not (np.isfinite(rho) and rho >= 0):
            raise ValueError(f"rho must be >= 0, got {rho}")
        if excite not in ("random", "tap", "release"):
            raise ValueError(f"excite must be random, tap or release, got {excite!r}")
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
        rng = self.np_random
        kind = self.excite_kind
        if kind == "random":
            kind = "tap" if rng.random() < 0.5 else "release"
        scale = rng.uniform(0.5, 1.5)
        if kind == "tap":
            spec = f"tap:{float(0.01 * scale * rng.choice([-1.0, 1.0]))!r}"
        else:
            spec = f"release:{float(0.01 * scale)!r}"
        if options and "excite" in options:
            spec = str(options["excite"])
        noise_seed = int(rng.integers(0, 2**63 - 1))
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


def register_envs() -> None:
    """Register ``beamtwin/Beam-v0`` (done on import; safe to call again)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="beamtwin.gym:BeamEnv")


register_envs()
