"""The env's step written directly on tensors, without TorchRL: what `make bench-env`
measures the TorchRL env against, so the table shows what TorchRL's machinery costs on
top of the same arithmetic (as `update_reference.py` does for the learners' updates)."""

from __future__ import annotations

import torch

from envs import EnvConfig, dynamics


class RawStepMath:
    """The env's step and partial reset written directly on tensors, without TorchRL.

    Mirrors `UAVSearchEnv._step` + `_reset`: move, (target walk), score, statistics,
    done flags, observation; rows that finished get a fresh world and a new observation.
    """

    def __init__(self, config: EnvConfig, num_envs: int, seed: int, device="cpu"):
        self.config, self.num_envs, self.device = config, num_envs, torch.device(device)
        listed, determinate = config.load_targets()
        self.listed, self.determinate = listed.to(self.device), determinate.to(self.device)
        self.order = dynamics.teammate_order(config.n_uavs, self.device)
        self.constants = dynamics.step_constants(config.n_uavs, self.device)
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.world = self._fresh_world(num_envs)

    def _fresh_world(self, batch: int) -> dict[str, torch.Tensor]:
        positions, yaw = dynamics.spawn(self.config, batch, self.generator, self.device)
        targets = dynamics.place_targets(
            self.listed, self.determinate, self.config, batch, self.generator
        )
        count = {"dtype": torch.int64, "device": self.device}
        return {
            "positions": positions,
            "yaw": yaw,
            "targets": targets,
            "found": torch.zeros(batch, self.listed.shape[0], dtype=torch.bool, device=self.device),
            "t": torch.zeros(batch, **count),
            "out_of_bounds_steps": torch.zeros(batch, **count),
            "collisions": torch.zeros(batch, **count),
            "episode_reward": torch.zeros(batch, device=self.device),
        }

    def step(self, action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """One step of every env; returns (observation, state, per-UAV reward)."""
        cfg, world = self.config, self.world
        positions, yaw = dynamics.move(
            world["positions"], world["yaw"], action, cfg, self.constants
        )
        targets = world["targets"]
        if cfg.target_speed > 0:
            targets = dynamics.random_walk(targets, cfg, self.generator)
        outcome = dynamics.score_step(positions, targets, world["found"], cfg, self.constants)
        world.update(positions=positions, yaw=yaw, targets=targets, found=outcome.found)
        world["t"].add_(1)
        world["out_of_bounds_steps"].add_(outcome.outside.sum(-1))
        world["collisions"].add_(outcome.colliding.sum(-1))
        world["episode_reward"].add_(outcome.agent_reward.sum(-1))
        terminated = outcome.found.all(dim=-1)
        done = terminated | (world["t"] >= cfg.t_limit)
        obs, state = dynamics.observe(positions, yaw, targets, outcome.found, cfg, self.order)
        rows = done.nonzero().squeeze(-1)
        if rows.numel():
            if rows.numel() == self.num_envs:
                self.world = self._fresh_world(self.num_envs)
            else:
                for key, value in self._fresh_world(rows.numel()).items():
                    self.world[key].index_copy_(0, rows, value)
            world = self.world
            obs, state = dynamics.observe(
                world["positions"], world["yaw"], world["targets"], world["found"], cfg, self.order
            )
        return obs, state, outcome.agent_reward
