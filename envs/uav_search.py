"""`UAVSearchEnv`: the natively batched TorchRL environment (SPEC §2).

One TensorDict of batch size `[num_envs]` steps that many independent episodes at once,
on any device. The rules live in `envs.dynamics` (the SPEC §8 axes in `envs.realism`,
called through `envs.realism_hooks`); this class owns the world state, the specs,
seeding and partial resets.

Keys (B = num_envs, n = n_uavs, m = targets):
- ("agents", "observation") [B, n, obs_dim], ("agents", "action") [B, n] in {0, 1, 2}
- ("agents", "reward") [B, n, 1] per-UAV reward; "reward" [B, 1] team reward (sum).
  `rewards="agents"` or `rewards="team"` keeps only one of the two (see `UAVSearchEnv`).
- "state" [B, 4n + 3m] global state (Eq. 4), for mixers only
- "done" / "terminated" / "truncated" [B, 1], at the root only, for both rewards: all
  UAVs of an episode end together. Partial resets read the root "_reset" [B, 1].
- ("stats", ...) [B, 1] running episode statistics, `EPISODE_METRICS`. At a done step
  they are the episode's.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl._utils import _make_ordinal_device
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from envs import dynamics, realism
from envs.config import ConfigError, EnvConfig
from envs.realism_hooks import RealismHooks

REWARD_MODES = ("both", "agents", "team")
EPISODE_METRICS = (
    "targets_found",
    "episode_reward",
    "success_rate",
    "episode_length",
    "out_of_bounds_steps",
    "collisions",
)
"""The statistics the env writes at ("stats", name) `[B, 1]`, declared once: targets found,
the team reward summed over the episode, 1.0 once every target is found (its mean over
episodes is the success rate), steps taken, UAV-steps spent outside the map, UAV-steps in
collision. Evaluation columns, results.csv, the tables and the curves all follow this list."""
COUNT_METRICS = ("targets_found", "episode_length", "out_of_bounds_steps", "collisions")
"""The integer-valued ones (int64); the rest are float32."""
REALISM_STATS = ("obstacle_steps",)
"""SPEC §8.4: UAV-steps spent inside a no-fly disc (always 0 without an obstacles file).
Reported at ("stats", ...) and in the PettingZoo infos; not (yet) an eval.csv column."""
STAT_KEYS = (*EPISODE_METRICS, *REALISM_STATS)
WORLD_KEYS = ("positions", "yaw", "targets", "found", "t", *COUNT_METRICS[2:], "episode_reward")
INDUCTOR_OPTIONS = {"cpp.simdlen": 1}
"""Inductor options of a compiled env (`UAVSearchEnv.compile`): scalar C++ on CPU (a SIMD
width of one lane). The step's tensors have tiny inner dims (3 UAVs, 5 readings, 15
targets), which inductor's 8-wide AVX2 loops cover with masked tails and gathers; its
scalar loops run the same step in half the time (B = 4096, n = 3, 2 threads: 2.8 vs 5.8
ms per step; README, "Compiled env"). Not `cpp.vec_isa_ok=False`: inductor caches the
CPU's vector ISAs per process on first use, so a compile under that flag would leave
every later vectorised compile in the process without its headers. Triton (GPU) kernels
ignore it."""


class UAVSearchEnv(RealismHooks, EnvBase):
    """Cooperative multi-UAV target search, `num_envs` episodes stepped as one batch.

    Args:
        num_envs: number of independent episodes in the batch (B).
        device: torch device for all state and outputs (one with a `torch.Generator`:
            cpu, cuda; `meta` is refused, see `to`).
        seed: seed of the env's own generator (spawn, targets, target walk); None derives
            one from torch's global RNG. Construction draws nothing from that generator,
            so `UAVSearchEnv(seed=s).reset()` equals `env.set_seed(s); env.reset()`.
        config: an `EnvConfig`; alternatively pass its fields as keyword arguments,
            e.g. `UAVSearchEnv(num_envs=64, n_uavs=5, obs="team")`.
        rewards: which reward keys the env reports (the dynamics are the same):
            - "both" (default): ("agents", "reward") [B, n, 1] and "reward" [B, 1];
            - "agents": only ("agents", "reward"), for per-group consumers (BenchMARL
              style) that expect one reward per group;
            - "team": only the team reward "reward" [B, 1] (sum over UAVs).

    Done keys are "done" / "terminated" / "truncated" [B, 1] at the root in every mode, so
    `env.reset_keys == ["_reset"]`; a consumer that wants them per agent expands them to
    [B, n, 1] itself. `env.reward_keys` lists the reward keys of the chosen mode.
    """

    def __init__(
        self,
        num_envs: int = 1,
        device: str | torch.device = "cpu",
        seed: int | None = None,
        config: EnvConfig | None = None,
        rewards: str = "both",
        **kwargs,
    ):
        if config is None:
            config = EnvConfig.from_kwargs(**kwargs)
        elif kwargs:
            raise TypeError(f"pass either config or keyword arguments, not both: {sorted(kwargs)}")
        else:
            config.validate()
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if rewards not in REWARD_MODES:
            raise ConfigError(f"rewards must be one of {REWARD_MODES}, got {rewards!r}")
        device = _make_ordinal_device(torch.device(device))
        generator = _generator_on(device)  # refuses a device without one, before any work
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.config = config
        self.rewards = rewards
        listed, determinate = config.load_targets()
        self.listed_targets = listed.to(self.device)
        self.determinate = determinate.to(self.device)
        self.n_uavs, self.n_targets = config.n_uavs, listed.shape[0]
        self.obs_dim = dynamics.observation_dim(config, self.n_targets)
        self._order = dynamics.teammate_order(self.n_uavs, self.device)
        self._constants = dynamics.step_constants(self.n_uavs, self.device)
        self._init_realism()
        self._make_specs()
        self._generator = generator
        self.set_seed(seed)
        # A world must exist before the first reset (set_world, tests). It is drawn from a
        # throwaway generator seeded like the env's, so the episode stream stays untouched,
        # this world equals the one the first reset() draws, and an impossible spawn still
        # fails here, at construction.
        preview = _generator_on(self.device).manual_seed(self._seed)
        self.world = self._fresh_world(generator=preview)

    # -- specs -------------------------------------------------------------------------
    def _make_specs(self) -> None:
        B, n, m = self.batch_size[0], self.n_uavs, self.n_targets
        dev = self.device
        count = {"dtype": torch.int64, "device": dev}
        self.observation_spec = Composite(
            agents=Composite(
                observation=Unbounded((B, n, self.obs_dim), device=dev), shape=(B, n), device=dev
            ),
            state=Unbounded((B, 4 * n + 3 * m), device=dev),
            stats=Composite(
                **{
                    key: Unbounded((B, 1), **count)
                    if key in (*COUNT_METRICS, *REALISM_STATS)
                    else Unbounded((B, 1), device=dev)
                    for key in STAT_KEYS
                },
                shape=(B,),
                device=dev,
            ),
            shape=(B,),
            device=dev,
        )
        self.action_spec = Composite(
            agents=Composite(
                action=Categorical(len(dynamics.YAW_DELTAS), shape=(B, n), device=dev),
                shape=(B, n),
                device=dev,
            ),
            shape=(B,),
            device=dev,
        )
        rewards = {}
        if self.rewards in ("both", "agents"):
            rewards["agents"] = Composite(
                reward=Unbounded((B, n, 1), device=dev), shape=(B, n), device=dev
            )
        if self.rewards in ("both", "team"):
            rewards["reward"] = Unbounded((B, 1), device=dev)
        self.reward_spec = Composite(rewards, shape=(B,), device=dev)
        flag = {"n": 2, "shape": (B, 1), "dtype": torch.bool, "device": dev}
        self.done_spec = Composite(
            done=Categorical(**flag),
            terminated=Categorical(**flag),
            truncated=Categorical(**flag),
            shape=(B,),
            device=dev,
        )

    # -- seeding and devices -----------------------------------------------------------
    def _set_seed(self, seed: int | None) -> None:
        if seed is None:  # a fresh seed, as torch.Generator.seed() would pick
            seed = int(torch.empty((), dtype=torch.int64).random_().item())
        self._seed = int(seed)  # kept so that `to` can reseed a generator on a new device
        self._generator.manual_seed(self._seed)

    def get_rng_state(self) -> torch.Tensor:
        """The state of the env's own generator (spawns, targets, walks, realism draws), as
        `torch.Generator.get_state` gives it: what a checkpoint saves for an exact resume."""
        return self._generator.get_state()

    def set_rng_state(self, state: torch.Tensor) -> None:
        """Restore a state from `get_rng_state`: the env draws on exactly as it would have."""
        self._generator.set_state(state)

    def to(self, device: str | torch.device) -> UAVSearchEnv:
        """Move everything (specs, world, listed targets, masks, generator) to `device`.

        The world is moved as it is: running episodes go on where they are. A generator
        cannot change device, so a new one is made on `device` and seeded with the env's
        last seed (the constructor's or the last `set_seed`'s). Hence
        `UAVSearchEnv(seed=s).to(d)` then `reset()` draws exactly what
        `UAVSearchEnv(seed=s, device=d)` then `reset()` draws; draws made before the move
        are not carried over (each device type has its own random stream anyway). Call
        `set_seed` after moving to pick another stream. A device without a
        `torch.Generator` (e.g. `meta`) raises ValueError and leaves the env unchanged.
        """
        device = _make_ordinal_device(torch.device(device))
        if device == self.device:
            return self
        generator = _generator_on(device).manual_seed(self._seed)
        super().to(device)
        self.world = {key: value.to(device) for key, value in self.world.items()}
        self.listed_targets = self.listed_targets.to(device)
        self.determinate = self.determinate.to(device)
        self._order = self._order.to(device)
        self._constants = dynamics.step_constants(self.n_uavs, device)
        if self.discs is not None:
            self.discs = self.discs.to(device)
        self._generator = generator
        return self

    def cpu(self) -> UAVSearchEnv:
        return self.to("cpu")

    def cuda(self, device: int | str | torch.device | None = None) -> UAVSearchEnv:
        if device is None or isinstance(device, int):
            device = torch.device("cuda", device)
        return self.to(device)

    # -- world state -------------------------------------------------------------------
    def _fresh_world(
        self, batch: int | None = None, generator: torch.Generator | None = None
    ) -> dict[str, torch.Tensor]:
        batch = self.batch_size[0] if batch is None else batch
        generator = self._generator if generator is None else generator
        positions, yaw = dynamics.spawn(self.config, batch, generator, self.device, self.discs)
        targets = dynamics.place_targets(
            self.listed_targets, self.determinate, self.config, batch, generator
        )
        zeros = torch.zeros(batch, dtype=torch.int64, device=self.device)
        world = {
            "positions": positions,
            "yaw": yaw,
            "targets": targets,
            "found": torch.zeros(batch, self.n_targets, dtype=torch.bool, device=self.device),
            "t": zeros,
            "out_of_bounds_steps": zeros.clone(),
            "collisions": zeros.clone(),
            "episode_reward": torch.zeros(batch, device=self.device),
        }
        world.update(self._fresh_realism(positions, targets, generator))
        return world

    def set_world(self, **tensors: torch.Tensor) -> TensorDictBase:
        """Overwrite parts of the world (e.g. positions=[B, n, 2]) and return the observation.

        For tests and scripted scenarios; keys are those of `WORLD_KEYS`.
        """
        for key, value in tensors.items():
            if key not in self.world:
                raise KeyError(f"unknown world key {key!r}; allowed: {list(self.world)}")
            current = self.world[key]
            value = torch.as_tensor(value, device=self.device).to(current.dtype)
            self.world[key] = value.expand_as(current).clone()
        return self._observation(
            done=torch.zeros(self.batch_size[0], dtype=torch.bool, device=self.device)
        )

    def compile(self, *, warmup: int | None = None, **kwargs) -> UAVSearchEnv:
        """TorchRL's `EnvBase.compile` (also what `compile=True | {...}` calls), with
        `INDUCTOR_OPTIONS` under the caller's own `options`. torch.compile takes either a
        `mode` or `options`, so a given `mode` is passed on alone."""
        if "mode" not in kwargs:
            kwargs["options"] = {**INDUCTOR_OPTIONS, **kwargs.get("options", {})}
        return super().compile(warmup=warmup, **kwargs)

    # -- EnvBase hooks -----------------------------------------------------------------
    def _reset(self, tensordict: TensorDictBase | None, **kwargs) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        self._redraw(mask)
        not_done = torch.zeros(self.batch_size[0], dtype=torch.bool, device=self.device)
        return self._observation(done=not_done)

    @torch.compiler.disable
    def _redraw(self, mask: torch.Tensor | None) -> None:
        """Fresh worlds for the rows of `mask` `[B, 1]` (all rows if None), drawn eagerly.

        Kept out of a compiled step (`compile_env`): the draws use the env's
        `torch.Generator`, which dynamo cannot trace, and how many rows reset varies,
        so tracing it would break the graph and recompile for each count. Run eagerly,
        a compiled env draws exactly the numbers the eager one draws.
        """
        if mask is None or bool(mask.all()):
            self.world = self._fresh_world()
            return
        rows = mask.reshape(-1).nonzero().squeeze(-1)
        # Draw fresh state only for the rows being reset: cheap, and independent of B.
        fresh = self._fresh_world(batch=rows.numel())
        for key, value in fresh.items():
            self.world[key] = self.world[key].index_copy(0, rows, value)

    def maybe_reset(self, tensordict: TensorDictBase) -> TensorDictBase:
        """`EnvBase.maybe_reset` for the env's one done key: reset the rows that are done.

        The same as TorchRL's (`any_done` writes "_reset" = done, then a partial reset),
        with one data-dependent branch instead of two, so a compiled step breaks its
        graph once, at the decision to reset.
        """
        done = tensordict.get("done")
        if done.any():
            tensordict.set("_reset", done.clone())
            tensordict = self.reset(tensordict, select_reset_only=True)
        return tensordict

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        cfg, world = self.config, self.world
        action = tensordict.get(("agents", "action"))
        positions, yaw = dynamics.move(
            world["positions"], world["yaw"], action, cfg, self._constants
        )
        positions = self._realism_move(positions)
        targets = world["targets"]
        if cfg.target_speed > 0:
            targets = dynamics.random_walk(targets, cfg, self._generator)
        detect = self._detect if realism.noisy_detection(cfg) else None
        outcome = dynamics.score_step(
            positions, targets, world["found"], cfg, self._constants, detect
        )
        agent_reward = self._realism_score(positions, outcome)
        team_reward = agent_reward.sum(dim=-1)
        world.update(
            positions=positions,
            yaw=yaw,
            targets=targets,
            found=outcome.found,
            t=world["t"] + 1,
            out_of_bounds_steps=world["out_of_bounds_steps"] + outcome.outside.sum(-1),
            collisions=world["collisions"] + outcome.colliding.sum(-1),
            episode_reward=world["episode_reward"] + team_reward,
        )
        terminated = outcome.found.all(dim=-1)
        truncated = (world["t"] >= cfg.t_limit) & ~terminated
        out = self._observation(
            done=terminated | truncated, terminated=terminated, in_range=outcome.in_range
        )
        if self.rewards != "team":
            out.set(("agents", "reward"), agent_reward.unsqueeze(-1))
        if self.rewards != "agents":
            out.set("reward", team_reward.unsqueeze(-1))
        return out

    def _observation(
        self,
        done: torch.Tensor,
        terminated: torch.Tensor | None = None,
        in_range: torch.Tensor | None = None,
    ) -> TensorDictBase:
        world, B, n = self.world, self.batch_size[0], self.n_uavs
        obs, state = dynamics.observe(
            world["positions"],
            world["yaw"],
            world["targets"],
            world["found"],
            self.config,
            self._order,
            count=world.get("count"),
        )
        if realism.teammate_blocks(self.config):
            obs = self._communicated(obs)
        terminated = done if terminated is None else terminated
        stats = {
            "targets_found": world["found"].sum(-1, keepdim=True),
            "out_of_bounds_steps": world["out_of_bounds_steps"].unsqueeze(-1),
            "collisions": world["collisions"].unsqueeze(-1),
            "episode_length": world["t"].unsqueeze(-1),
            "episode_reward": world["episode_reward"].unsqueeze(-1),
            "success_rate": world["found"].all(-1, keepdim=True).to(torch.float32),
            "obstacle_steps": world["obstacle_steps"].unsqueeze(-1),
        }
        return TensorDict(
            {
                "agents": TensorDict({"observation": obs}, batch_size=(B, n)),
                "state": state,
                "stats": TensorDict(stats, batch_size=(B,)),
                "done": done.unsqueeze(-1),
                "terminated": terminated.unsqueeze(-1),
                "truncated": (done & ~terminated).unsqueeze(-1),
            },
            batch_size=(B,),
            device=self.device,
        )


def _generator_on(device: torch.device) -> torch.Generator:
    """A fresh generator on `device`, or ValueError if that device cannot have one."""
    try:
        return torch.Generator(device=device)
    except RuntimeError as error:
        raise ValueError(
            f"UAVSearchEnv cannot run on device {str(device)!r}: every episode is drawn from "
            f"a torch.Generator, which that device does not provide ({error}); use cpu or "
            "cuda"
        ) from None
