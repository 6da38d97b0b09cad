"""`RealismHooks`: `UAVSearchEnv`'s side of the SPEC §8 realism axes.

The mechanics live in `envs.realism` as batched tensor functions; these hooks are where
the env calls them: at construction (obstacles, the observation width of limited links),
at reset (the realism world keys of fresh episodes) and at each step (wind and the discs'
repulsion, noisy detection, the obstacle penalty, the links' delayed readings). Each is a
no-op when its axis is off, so with every field at its default the env is v2's bit for
bit. They read and write the env's `world`, draw from its `_generator` and use its
`config`, `device`, `n_uavs` and teammate `_order`: a mixin, not a class of its own,
because all of that state is the env's.
"""

from __future__ import annotations

import torch

from envs import dynamics, realism


def checked_discs(config, device: torch.device | str = "cpu") -> torch.Tensor | None:
    """The discs of `config.obstacles_file` (None without one), checked as the env needs
    them: every row (`realism.parse_obstacles`), room outside them, a fixed spawn clear."""
    discs = realism.load_obstacles(config)
    if discs is None:
        return None
    discs = discs.to(device)
    realism.check_room_outside(discs, config)
    if config.spawn != "random":
        fixed, _ = dynamics.spawn(config, 1, None, device)
        realism.check_spawn_clear(fixed, discs, config)
    return discs


def check_input_files(config) -> None:
    """Read and check every file the env config names, as the env will at construction:
    the trainer calls this before it creates or claims a run folder, so a bad file leaves
    nothing on disk (a folder would record the bad file's hash and refuse the fix)."""
    config.load_targets()
    checked_discs(config)


class RealismHooks:
    """The realism hooks of `UAVSearchEnv` (mixed in; see the module docstring)."""

    def _init_realism(self) -> None:
        cfg = self.config
        self.discs = checked_discs(cfg, self.device)
        if realism.teammate_blocks(cfg):
            self.obs_dim = realism.observation_dim(cfg)

    def _fresh_realism(self, positions, targets, generator) -> dict[str, torch.Tensor]:
        """The realism world keys of fresh episodes, drawn after spawn and targets."""
        cfg, batch = self.config, positions.shape[0]
        world = {"obstacle_steps": torch.zeros(batch, dtype=torch.int64, device=self.device)}
        if realism.windy(cfg):
            world["wind"] = realism.episode_wind(cfg, batch, generator, self.device)
        if realism.sensor_counts(cfg):
            world["count"] = realism.first_count(positions, targets, cfg, generator)
        if realism.teammate_blocks(cfg):
            world.update(realism.empty_mailbox(cfg, batch, self.device))
        return world

    def _realism_move(self, positions: torch.Tensor) -> torch.Tensor:
        """Wind drift and the discs' repulsion (from the positions at step start)."""
        cfg, world = self.config, self.world
        if realism.windy(cfg):
            positions = positions + realism.wind_displacement(
                world["wind"], self.n_uavs, cfg, self._generator
            )
        if self.discs is not None and cfg.apf:
            positions = positions + realism.disc_repulsion(world["positions"], self.discs, cfg)
        return positions

    def _detect(self, distances: torch.Tensor, in_range: torch.Tensor) -> torch.Tensor:
        return realism.detect(distances, in_range, self.config, self._generator)

    def _realism_score(self, positions, outcome: dynamics.StepOutcome) -> torch.Tensor:
        """The agent reward with the obstacle penalty; updates count and obstacle_steps."""
        cfg, world = self.config, self.world
        if realism.sensor_counts(cfg):
            world["count"] = realism.count_with_phantoms(outcome.in_range, cfg, self._generator)
        if self.discs is None:
            return outcome.agent_reward
        inside = realism.inside_discs(positions, self.discs)
        world["obstacle_steps"] = world["obstacle_steps"] + inside.sum(-1)
        return outcome.agent_reward - realism.obstacle_penalty(inside, cfg)

    def _communicated(self, obs: torch.Tensor) -> torch.Tensor:
        """Posts this step's readings in the ring buffer and builds the delivered blocks."""
        cfg, world = self.config, self.world
        own = dynamics.readings(
            world["positions"], world["yaw"], world["targets"], cfg, count=world.get("count")
        )
        world.update(realism.post_readings(world, own, cfg))
        return realism.communicated_observation(own, world, cfg, self._order)
