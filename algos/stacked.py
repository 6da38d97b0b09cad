"""S seeds' gradient updates as one: parameters stacked on a leading seed dim, the TD
loss vmapped over it (SPEC §7 "seeds side by side", issue 9).

Each seed keeps its own loss module, optimizer and target updater (`algos.trainer`
builds them exactly as a single run does); `StackedUpdate` copies their parameters,
target parameters and Adam state into stacked tensors, trains those, and `export`s
seed s's slice back, so checkpoints, evaluation and collection are a single run's.

Why the loss is written here rather than vmapping TorchRL's: `DQNLoss` and
`RecurrentTDLoss` swap their own `TensorDictParams` in and out around every pass, and
`nn.GRU` has no vmap batching rule (`aten::gru`), so neither runs under `torch.vmap`.
The loss is `algos.losses.plain_td_loss`, the plain-PyTorch TD loss that
`benchmarks.update_reference` uses too (tested equal to the real loss modules), called with each seed's parameters through
`TensorDict.to_module` on the seed-0 modules, with the GRU written out step by step
(`gru_sequence`; the same gate equations as `nn.GRU`). Under vmap every matmul of the S
seeds becomes one batched matmul: at small batches, where a single update is bound
by per-op overhead rather than FLOPs, S updates cost little more than one.

Per seed, exactly as a single run: gradient clipping on the seed's own total norm,
Adam (elementwise, so one Adam over stacked tensors is S independent ones), the target
rule, and the divergence check.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn
from torch.nn import functional as F
from torchrl.objectives import HardUpdate, SoftUpdate

from algos.base import Algorithm
from algos.losses import Batch, plain_td_loss
from algos.networks import Conv1dFeatures

GROUPS = (  # (stacked group, the loss module's online params, its target params)
    ("value", "value_network_params", "target_value_network_params"),
    ("mixer", "mixer_network_params", "target_mixer_network_params"),
)


class SeedsDiverged(RuntimeError):
    """Some seeds' update had a non-finite loss or gradient norm; nothing was applied."""

    def __init__(self, seeds: list[int], losses: list[float], norms: list[float]):
        self.seeds, self.losses, self.norms = seeds, losses, norms
        super().__init__(f"non-finite loss / gradient norm for stacked seeds {seeds}")


def gru_sequence(x: torch.Tensor, gru: nn.GRU) -> torch.Tensor:
    """`nn.GRU`'s output `[N, T, H]` for inputs `[N, T, E]` from h_0 = 0, one op per gate.

    Reads the GRU's parameters as attributes, so it runs with whatever `to_module` put
    there (a seed's slice under vmap). Gates in nn.GRU's order (reset, update, new).
    """
    gates_x = F.linear(x, gru.weight_ih_l0, gru.bias_ih_l0)  # every step's input part at once
    hidden = x.new_zeros(x.shape[0], gru.hidden_size)
    outputs = []
    for gate_x in gates_x.unbind(1):  # unbind: one backward for all steps, not T slices
        gate_h = F.linear(hidden, gru.weight_hh_l0, gru.bias_hh_l0)
        reset_x, update_x, new_x = gate_x.chunk(3, -1)
        reset_h, update_h, new_h = gate_h.chunk(3, -1)
        reset = torch.sigmoid(reset_x + reset_h)
        update = torch.sigmoid(update_x + update_h)
        new = torch.tanh(new_x + reset * new_h)
        hidden = new + update * (hidden - new)
        outputs.append(hidden)
    return torch.stack(outputs, 1)


def _module_path(root: nn.Module, module: nn.Module) -> tuple[str, ...]:
    """The key of `module`'s parameters inside `TensorDict.from_module(root)`."""
    name = next(name for name, sub in root.named_modules() if sub is module)
    return tuple(name.split(".")) if name else ()


class StackedUpdate:
    """One gradient update of S seeds of one algorithm and config, vmapped over seeds."""

    def __init__(self, algo: Algorithm, cfg, loss_modules: Sequence, optimizers: Sequence,
                 target_updaters: Sequence):  # fmt: skip
        self.algo, self.config = algo, cfg.algo
        self.seeds = len(loss_modules)
        template = loss_modules[0]
        self.has_mixer = getattr(template, "has_mixer", False)
        self.groups = [g for g in GROUPS if g[0] == "value" or self.has_mixer]
        self._parts(template)
        # Online params and targets as [S, ...] tensors, keyed like the loss's own params.
        self.params = TensorDict(
            {g: self._stack(loss_modules, online, True) for g, online, _ in self.groups},
            batch_size=[self.seeds],
        )
        self.targets = TensorDict(
            {g: self._stack(loss_modules, target, False) for g, _, target in self.groups},
            batch_size=[self.seeds],
        )
        self.keys = list(self.params.keys(True, True))  # (group, *key) of every leaf
        self.leaves = [self.params.get(key) for key in self.keys]
        updater = target_updaters[0]
        self.soft_weight = 1 - updater.eps if isinstance(updater, SoftUpdate) else None
        self.hard_interval = getattr(updater, "value_network_update_interval", None)
        self.counter = getattr(updater, "counter", 0)
        self.optimizer = torch.optim.Adam(self.leaves, lr=cfg.algo.lr)
        self._import_adam(loss_modules, optimizers)
        self.vmapped_losses = torch.vmap(self._loss, in_dims=(0, 0, 0))

    # -- parameters in and out ---------------------------------------------------------
    def _parts(self, loss) -> None:
        """Copies of the seed-0 modules for the vmapped loss to run (each seed's params
        swapped in by `to_module`); copies, so the seeds' own actors are never touched."""
        network = copy.deepcopy(loss.value_network)
        for module in network.modules():
            if isinstance(module, Conv1dFeatures):
                module.as_matmul = True  # a batched matmul under vmap, not a grouped conv
        if self.algo.recurrent:  # algos.networks.recurrent_qnet: pre, MultiAgentGRU, post
            pre, gru, post = network.module[0].module
            self.pre, self.gru, self.post = pre.module, gru.gru.gru, post.module
            self.paths = {m: _module_path(network, m) for m in (self.pre, self.gru, self.post)}
        else:
            self.net = network.module[0].module
            self.paths = {self.net: _module_path(network, self.net)}
        if self.has_mixer:
            mixer_network = copy.deepcopy(loss.mixer_network)
            self.mixer = mixer_network.module
            self.mixer_path = _module_path(mixer_network, self.mixer)

    @staticmethod
    def _stack(loss_modules, attribute: str, trainable: bool) -> TensorDictBase:
        stacked = torch.stack([getattr(m, attribute).data for m in loss_modules]).clone()
        return stacked.apply(lambda t: t.requires_grad_(trainable))

    def _slots(self, loss) -> list[int]:
        """For every stacked leaf, in order, the index of its tensor in loss.parameters()
        (the order of a single run's Adam state)."""
        order = {id(p): i for i, p in enumerate(loss.parameters())}
        online = {group: getattr(loss, name) for group, name, _ in self.groups}
        return [order[id(online[group].get(tuple(rest)))] for group, *rest in self.keys]

    def _import_adam(self, loss_modules, optimizers) -> None:
        """Stack the seeds' Adam moments (a resumed run has them; a fresh one has none)."""
        slots = self._slots(loss_modules[0])
        states = [opt.state_dict()["state"] for opt in optimizers]
        if not all(states):
            return
        for leaf, index in zip(self.leaves, slots, strict=True):
            per_seed = [state[index] for state in states]
            self.optimizer.state[leaf] = {
                "step": per_seed[0]["step"].clone(),
                "exp_avg": torch.stack([s["exp_avg"] for s in per_seed]),
                "exp_avg_sq": torch.stack([s["exp_avg_sq"] for s in per_seed]),
            }

    @torch.no_grad()
    def export(self, seed_index: int, loss, optimizer, target_updater) -> None:
        """Write seed `seed_index`'s params, targets, Adam state and target counter into
        its own loss module, optimizer and updater: what a single run would hold now."""
        for group, online, target in self.groups:
            getattr(loss, online).data.update_(self.params[group][seed_index])
            getattr(loss, target).data.update_(self.targets[group][seed_index])
        state = {}
        for leaf, index in zip(self.leaves, self._slots(loss), strict=True):
            moments = self.optimizer.state.get(leaf)
            if moments:
                state[index] = {
                    "step": moments["step"].clone(),
                    "exp_avg": moments["exp_avg"][seed_index].clone(),
                    "exp_avg_sq": moments["exp_avg_sq"][seed_index].clone(),
                }
        document = optimizer.state_dict()
        document["state"] = state
        optimizer.load_state_dict(document)
        if isinstance(target_updater, HardUpdate):
            target_updater.counter = self.counter

    # -- the loss of one seed (vmapped) -------------------------------------------------
    def _q(self, params: TensorDictBase, obs: torch.Tensor) -> torch.Tensor:
        # Every module sees 2-D inputs [rows, features]: under vmap a matmul of a 2-D input
        # with per-seed weights is one batched matmul, while a [B, T, n, features] input
        # broadcasts the weights over B * T (a copy each) into thousands of tiny matmuls.
        if not self.algo.recurrent:
            with params.get(self.paths[self.net]).to_module(self.net):
                values = self.net(obs.reshape(-1, obs.shape[-1]))
            return values.reshape(*obs.shape[:-1], -1)
        b, steps, n, obs_dim = obs.shape
        with params.get(self.paths[self.pre]).to_module(self.pre):
            embedding = self.pre(obs.transpose(1, 2).reshape(b * n * steps, obs_dim))
        with params.get(self.paths[self.gru]).to_module(self.gru):
            memory = gru_sequence(embedding.reshape(b * n, steps, -1), self.gru)
        with params.get(self.paths[self.post]).to_module(self.post):
            values = self.post(memory.reshape(b * n * steps, -1))
        return values.reshape(b, n, steps, -1).transpose(1, 2)

    def _mix(self, params: TensorDictBase, values, state) -> torch.Tensor:
        mixer_params = params.get(self.mixer_path, None)
        if mixer_params is None:  # VDN's sum has no parameters
            return self.mixer(values)
        with mixer_params.to_module(self.mixer):
            return self.mixer(values, state)

    def _loss(self, params: TensorDictBase, targets: TensorDictBase, batch: Batch) -> torch.Tensor:
        mixers = {}
        if self.has_mixer:
            mixers = {
                "mix_online": lambda values, state: self._mix(params["mixer"], values, state),
                "mix_target": lambda values, state: self._mix(targets["mixer"], values, state),
            }
        return plain_td_loss(
            batch,
            self.algo,
            self.config,
            lambda obs: self._q(params["value"], obs),
            lambda obs: self._q(targets["value"], obs),
            **mixers,
        )

    # -- the update ------------------------------------------------------------------------
    def step(self, batch: dict[str, torch.Tensor]) -> list[float]:
        """One update of every seed on `batch` (each tensor `[S, ...]`); the seeds' losses.

        Raises `SeedsDiverged` (before any parameter moves) if a seed's loss or gradient
        norm is not finite.
        """
        losses = self.vmapped_losses(self.params, self.targets, batch)  # [S]
        self.optimizer.zero_grad(set_to_none=True)
        losses.sum().backward()  # seed s's loss reaches only seed s's slice
        grads = [leaf.grad for leaf in self.leaves]
        # clip_grad_norm_ per seed: the norm of the per-tensor norms, then one coefficient
        per_tensor = torch.stack([g.reshape(self.seeds, -1).norm(dim=1) for g in grads], 1)
        norms = per_tensor.norm(dim=1)  # [S]
        coefficient = (self.config.grad_clip / (norms + 1e-6)).clamp(max=1.0)
        values = torch.stack([losses.detach(), norms]).tolist()  # one host transfer
        bad = [
            s
            for s in range(self.seeds)
            if not all(map(math.isfinite, (values[0][s], values[1][s])))
        ]
        if bad:
            raise SeedsDiverged(bad, values[0], values[1])
        for grad in grads:
            grad.mul_(coefficient.reshape(-1, *(1,) * (grad.ndim - 1)))
        self.optimizer.step()
        self._update_targets()
        return values[0]

    @torch.no_grad()
    def _update_targets(self) -> None:
        targets = [self.targets.get(key) for key in self.keys]
        if self.soft_weight is not None:
            torch._foreach_lerp_(targets, self.leaves, self.soft_weight)
            return
        if self.counter + 1 >= self.hard_interval:  # torchrl's HardUpdate rule
            torch._foreach_copy_(targets, self.leaves)
            self.counter = 0
        else:
            self.counter += 1
