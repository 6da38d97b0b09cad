"""`UAVSearchParallelEnv`: a PettingZoo `ParallelEnv` view of the search world (SPEC §2.6).

It holds a one-episode `UAVSearchEnv` (num_envs=1, cpu) and calls that env's own
`_reset` / `_step`, so both views run literally the same code: for the same seed and
the same actions they produce the same observations, rewards, terminations and
truncations. This class only translates between TensorDicts and PettingZoo's
per-agent dictionaries of numpy values, and keeps the trail history for rendering.

Seeding mirrors the batched env exactly. Construction draws nothing from the episode
stream, so the first two lines below are the same episode:
- `UAVSearchParallelEnv(seed=s).reset()` == `UAVSearchEnv(num_envs=1, seed=s).reset()`;
- `reset(seed=s)` == `env.set_seed(s); env.reset()` on the batched env;
- `reset()` without a seed continues the generator, like a second `env.reset()`.

Importing this module imports PettingZoo and gymnasium; `import envs` does not (it loads
this view only when `envs.UAVSearchParallelEnv` is first used).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv
from tensordict import TensorDict, TensorDictBase

from envs import dynamics, realism
from envs.config import EnvConfig
from envs.uav_search import STAT_KEYS, UAVSearchEnv

RENDER_MODES = ("rgb_array",)
EPISODE_STAT_KEYS = STAT_KEYS


def agent_names(n_uavs: int) -> list[str]:
    """PettingZoo agent ids, `uav_0 .. uav_{n-1}`, in UAV index order."""
    return [f"uav_{index}" for index in range(n_uavs)]


def observation_bounds(config: EnvConfig, n_targets: int) -> tuple[np.ndarray, np.ndarray]:
    """Per-feature (low, high) of one UAV's observation, in the layout of `dynamics.observe`.

    Positions are unbounded because UAVs are not clamped to the map (SPEC §2.4); cos/sin
    lie in [-1, 1]; the in-range fraction, found flags and the one-hot id in [0, 1].
    """
    if realism.teammate_blocks(config):  # SPEC §8.2: teammate blocks of 6
        return realism.observation_bounds(config, n_targets)
    reading_low = np.array([-np.inf, -np.inf, -1.0, -1.0, 0.0], dtype=np.float32)
    top = realism.max_count_fraction(config, n_targets)  # SPEC §8.1: phantoms exceed m
    reading_high = np.array([np.inf, np.inf, 1.0, 1.0, top], dtype=np.float32)
    readings = 1 if config.obs == "local" else config.n_uavs
    low, high = [np.tile(reading_low, readings)], [np.tile(reading_high, readings)]
    extra = (n_targets if config.obs == "team" else 0) + (config.n_uavs if config.agent_id else 0)
    low.append(np.zeros(extra, dtype=np.float32))
    high.append(np.ones(extra, dtype=np.float32))
    low_all, high_all = np.concatenate(low), np.concatenate(high)
    # The layout above must track dynamics.observe; fail loudly if the two ever disagree.
    assert low_all.shape[0] == dynamics.observation_dim(config, n_targets)
    return low_all, high_all


def state_bounds(n_uavs: int, n_targets: int) -> tuple[np.ndarray, np.ndarray]:
    """(low, high) of the global state: per UAV [x/w, y/h, cos, sin], per target [x/w, y/h, found]."""
    uav_low = np.tile(np.array([-np.inf, -np.inf, -1.0, -1.0], dtype=np.float32), n_uavs)
    uav_high = np.tile(np.array([np.inf, np.inf, 1.0, 1.0], dtype=np.float32), n_uavs)
    # Targets are clipped to the map, so their normalised coordinates stay in [0, 1].
    target_low = np.zeros(3 * n_targets, dtype=np.float32)
    target_high = np.ones(3 * n_targets, dtype=np.float32)
    return np.concatenate((uav_low, target_low)), np.concatenate((uav_high, target_high))


class UAVSearchParallelEnv(ParallelEnv):
    """Cooperative multi-UAV target search as a PettingZoo parallel env (one episode).

    Args:
        config: an `EnvConfig`; alternatively pass its fields as keyword arguments,
            e.g. `UAVSearchParallelEnv(n_uavs=5, obs="team", seed=0)`.
        seed: seed of the inner env's generator (spawn, target jitter, target walk).
        render_mode: None or "rgb_array" (`render()` then returns an HxWx3 uint8 array).

    Each agent acts with Discrete(3) (0 keep yaw, 1 turn +10 deg, 2 turn -10 deg) and
    observes a float32 Box of `obs_dim` features. Every agent's info carries the team's
    running episode statistics (`EPISODE_STAT_KEYS`); at the final step they are the
    episode's. The global state (for centralised critics/mixers) is `state()`.
    """

    metadata: dict[str, Any] = {  # noqa: RUF012 (PettingZoo reads it as a class attribute)
        "name": "uav_search_v0",
        "render_modes": list(RENDER_MODES),
        "render_fps": 5,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        config: EnvConfig | None = None,
        seed: int | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ):
        if render_mode is not None and render_mode not in RENDER_MODES:
            raise ValueError(
                f"render_mode must be None or one of {RENDER_MODES}, got {render_mode!r}"
            )
        if "rewards" in kwargs:
            raise TypeError(
                "UAVSearchParallelEnv always reports per-UAV rewards; `rewards` is an option "
                "of UAVSearchEnv only"
            )
        # The inner env validates the config and owns the generator and the world state. It
        # reports both rewards: this view reads the per-UAV one.
        self._batched = UAVSearchEnv(
            num_envs=1, device="cpu", seed=seed, config=config, rewards="both", **kwargs
        )
        self.config: EnvConfig = self._batched.config
        self.render_mode = render_mode
        self.n_targets: int = self._batched.n_targets
        self.possible_agents: list[str] = agent_names(self.config.n_uavs)
        self.agents: list[str] = []
        low, high = observation_bounds(self.config, self.n_targets)
        # One space object per agent, created once: the API test requires identity.
        self.observation_spaces = {
            agent: spaces.Box(low=low, high=high, dtype=np.float32)
            for agent in self.possible_agents
        }
        self.action_spaces = {
            agent: spaces.Discrete(len(dynamics.YAW_DELTAS)) for agent in self.possible_agents
        }
        state_low, state_high = state_bounds(self.config.n_uavs, self.n_targets)
        self.state_space = spaces.Box(low=state_low, high=state_high, dtype=np.float32)
        self._last: TensorDictBase | None = None
        self._trail: list[np.ndarray] = []

    # -- spaces ------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self.action_spaces[agent]

    @property
    def batched_env(self) -> UAVSearchEnv:
        """The one-episode TorchRL env this view runs (its `world` is the live state)."""
        return self._batched

    # -- API ---------------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """Start an episode; `seed` reseeds the generator, otherwise it continues."""
        if seed is not None:
            self._batched.set_seed(seed)
        self._last = self._batched._reset(None)
        self.agents = list(self.possible_agents)
        self._trail = [self._positions()]
        return self._observations(self._last), self._infos(self._last)

    def step(
        self, actions: dict[str, int | np.integer]
    ) -> tuple[
        dict[str, np.ndarray],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Advance every UAV at once; all agents must act (the step is synchronous)."""
        if not self.agents:
            raise RuntimeError("the episode is over (no live agents): call reset() first")
        chosen = self._checked_actions(actions)
        n = self.config.n_uavs
        action_td = TensorDict(
            {"agents": TensorDict({"action": torch.tensor([chosen])}, batch_size=(1, n))},
            batch_size=(1,),
        )
        out = self._batched._step(action_td)
        self._last = out
        self._trail.append(self._positions())

        rewards_list = out.get(("agents", "reward"))[0, :, 0].tolist()
        terminated = bool(out.get("terminated")[0, 0])
        truncated = bool(out.get("truncated")[0, 0])
        observations = self._observations(out)
        rewards = dict(zip(self.possible_agents, rewards_list, strict=True))
        terminations = dict.fromkeys(self.possible_agents, terminated)
        truncations = dict.fromkeys(self.possible_agents, truncated)
        infos = self._infos(out)
        if terminated or truncated:
            # All UAVs end together; PettingZoo expects the live list to empty now.
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _checked_actions(self, actions: Mapping[str, Any]) -> list[int]:
        """One action index per agent, or an error naming the agent and the allowed values.

        Exactly the live agents act (a missing one or an extra key is a caller's bug), each
        with an integer in range: `int()` alone would truncate 1.7, parse "1" and read True
        as 1, so each would run silently as another action. Numpy integers and 0-d integer
        arrays or tensors (what a policy returns) are integers too.
        """
        if not isinstance(actions, Mapping):
            raise TypeError(
                f"actions must be a dict {{agent: action}}, got {type(actions).__name__}"
            )
        missing = [agent for agent in self.agents if agent not in actions]
        if missing:
            raise KeyError(
                f"every live agent must act each step; missing actions for {missing} "
                f"(live agents: {self.agents})"
            )
        extra = [agent for agent in actions if agent not in self.agents]
        if extra:
            raise KeyError(f"actions for agents that are not live: {extra} (live: {self.agents})")
        return [_action_index(agent, actions[agent]) for agent in self.possible_agents]

    def state(self) -> np.ndarray:
        """Global state `[4n + 3m]` float32 (Eq. 4): for mixers and critics, never agents."""
        if self._last is None:
            raise RuntimeError("call reset() before state()")
        return self._last.get("state")[0].numpy().astype(np.float32, copy=True)

    def render(self) -> np.ndarray | None:
        """The current map as an HxWx3 uint8 array (render_mode="rgb_array")."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "render() called without render_mode; construct with render_mode='rgb_array'"
            )
            return None
        return self.render_frame()

    def render_frame(self, path: str | Path | None = None) -> np.ndarray:
        """Draw the map with trails (any render_mode); optionally also save it as a PNG."""
        if self._last is None:
            raise RuntimeError("call reset() before render()")
        from envs.render import render_search_map  # matplotlib only when drawing

        world = self._batched.world
        return render_search_map(
            positions=world["positions"][0].numpy(),
            yaw=world["yaw"][0].numpy(),
            targets=world["targets"][0].numpy(),
            found=world["found"][0].numpy(),
            trails=np.stack(self._trail),
            config=self.config,
            step=int(world["t"][0]),
            path=path,
            wind=world["wind"][0].numpy() if "wind" in world else None,
            out_of_touch=realism.out_of_touch(
                self._last.get(("agents", "observation"))[0], self.config
            ).numpy(),
        )

    def close(self) -> None:
        self._trail = []

    # -- conversions -------------------------------------------------------------------
    def _positions(self) -> np.ndarray:
        return self._batched.world["positions"][0].numpy().copy()

    def _observations(self, out: TensorDictBase) -> dict[str, np.ndarray]:
        obs = out.get(("agents", "observation"))[0].numpy().astype(np.float32, copy=True)
        return {agent: obs[index] for index, agent in enumerate(self.possible_agents)}

    def _infos(self, out: TensorDictBase) -> dict[str, dict[str, Any]]:
        stats = out.get("stats")
        episode = {key: stats.get(key)[0, 0].item() for key in EPISODE_STAT_KEYS}
        # A fresh dict per agent, so a caller mutating one agent's info cannot leak.
        return {agent: dict(episode) for agent in self.possible_agents}


ACTIONS = range(len(dynamics.YAW_DELTAS))


def _action_index(agent: str, value: Any) -> int:
    """`value` as an index into `ACTIONS`, refused unless it is an integer in range."""
    if isinstance(value, np.ndarray | torch.Tensor) and value.ndim == 0:
        value = value.item()  # an int stays one; a 0-d float or bool array is refused below
    allowed = f"integers in {{{', '.join(map(str, ACTIONS))}}}"
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | np.integer):
        raise TypeError(
            f"actions must be {allowed}: {agent} got {value!r} ({type(value).__name__})"
        )
    if value not in ACTIONS:
        raise ValueError(f"actions must be {allowed}: {agent} got {value}")
    return int(value)
