"""A minimal plain-PyTorch gradient update to measure each learner's real update against.

`ReferenceUpdate` copies the learner's own nn.Modules and current weights (online and
target, and the mixer for VDN / QMIX) out of its TorchRL loss module and trains them
with plain tensors: no TensorDict, no functional parameter swapping, no QValueModule.
It makes only the passes a correct update needs:

- feed-forward (DQN family), on `[batch_episodes * t_limit, n, obs]` transitions: one
  online pass over o_t with gradient, one target pass over o_{t+1} without; Double DQN
  adds the online pass over o_{t+1} (no gradient) that its argmax needs;
- recurrent (VDN, QMIX, PODQN), on `[batch_episodes, t_limit]` whole episodes: one
  nn.GRU pass of the online net over o_0..o_T with gradient (Q at o_t and, for PODQN's
  double-DQN target, the argmax at o_{t+1}), one of the target net without; the
  mixer on the chosen values (online) and on the greedy next values (target);

then the TD target, the loss, backward, gradient clipping, the Adam step and the same
target-network update rule (hard copy every interval, or soft lerp). `TensorReplay`
holds the filled buffer's data as pre-built tensors, so reference sampling is one
`randint` and one index per tensor. `loss()` on a batch converted from a real sample
equals the real loss module's value (tests/test_train_throughput.py checks it), so
the reference computes the same update, only without the framework around it.
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDictBase
from torch import nn

from algos.base import Algorithm
from algos.losses import Batch, batch_tensors, q_network, td_loss


class TensorReplay:
    """The buffer's filled part as plain tensors: transitions `[N, ...]`, or for recurrent
    learners whole episodes padded to `[E, t_limit, ...]` with a validity mask."""

    def __init__(self, buffer, algo: Algorithm, batch_episodes: int, t_limit: int, seed: int = 0):
        flat = buffer.storage[: len(buffer)]
        self.data = batch_tensors(flat, algo)
        self.size = batch_episodes * t_limit
        if algo.recurrent:
            self.size = batch_episodes
            traj = flat.get(("collector", "traj_ids"))  # episodes are contiguous runs
            starts = torch.cat(
                [torch.zeros(1, dtype=torch.long), (traj[1:] != traj[:-1]).nonzero()[:, 0] + 1]
            )
            lengths = torch.diff(torch.cat([starts, torch.tensor([len(traj)])]))
            steps = torch.arange(t_limit)
            index = starts[:, None] + steps.clamp_max(lengths[:, None] - 1)  # [E, T]
            self.data = {k: v[index] for k, v in self.data.items() if k != "mask"}
            self.data["mask"] = steps < lengths[:, None]
        self.count = len(next(iter(self.data.values())))
        self.generator = torch.Generator().manual_seed(seed)  # never the trainer's stream

    def sample(self) -> Batch:
        index = torch.randint(self.count, (self.size,), generator=self.generator)
        return {k: v[index] for k, v in self.data.items()}


def plain_copy(network: nn.Module, params: TensorDictBase, trainable: bool) -> nn.Module:
    """A deep copy of `network` holding `params`' current values as its own tensors."""
    net = copy.deepcopy(network)
    net.load_state_dict({k: v.detach().clone() for k, v in params.flatten_keys(".").items()})
    net.requires_grad_(trainable)
    return net


def recurrent_parts(actor: nn.Module) -> tuple[nn.Module, nn.GRU, nn.Module]:
    """(pre, GRU, post) of an `algos.networks.recurrent_qnet` actor (network, QValueModule)."""
    network = q_network(actor)
    return network.pre, network.gru, network.post


def recurrent_q(parts: tuple[nn.Module, nn.GRU, nn.Module], seq: torch.Tensor) -> torch.Tensor:
    """Q `[B, T+1, n, A]` from o_0..o_T `[B, T+1, n, obs]`; every UAV its own sequence."""
    pre, gru, post = parts
    embedding = pre(seq)
    b, steps, n, width = embedding.shape
    memory, _ = gru(embedding.transpose(1, 2).reshape(b * n, steps, width))  # h_0 = 0
    return post(memory.reshape(b, n, steps, -1).transpose(1, 2))


class ReferenceUpdate:
    """The learner's update in plain PyTorch, on copies of its modules and weights."""

    def __init__(self, algo: Algorithm, loss_module, cfg):
        self.algo, self.config = algo, cfg.algo
        online = plain_copy(loss_module.value_network, loss_module.value_network_params, True)
        target = plain_copy(
            loss_module.value_network, loss_module.target_value_network_params, False
        )
        if algo.recurrent:
            self.online, self.target = recurrent_parts(online), recurrent_parts(target)
        else:
            self.online, self.target = q_network(online).module, q_network(target).module
        self.mixer = self.target_mixer = None
        online_modules, target_modules = [online], [target]
        if getattr(loss_module, "has_mixer", False):
            mixer, params = loss_module.mixer_network, loss_module.mixer_network_params
            self.mixer = plain_copy(mixer, params, True).module
            target_params = loss_module.target_mixer_network_params
            self.target_mixer = plain_copy(mixer, target_params, False).module
            online_modules.append(self.mixer)
            target_modules.append(self.target_mixer)
        self.params = [p for m in online_modules for p in m.parameters()]
        self.target_params = [p for m in target_modules for p in m.parameters()]
        self.optimizer = torch.optim.Adam(self.params, lr=cfg.algo.lr)
        self.updates = 0

    def _q(self, net, obs: torch.Tensor) -> torch.Tensor:
        return recurrent_q(net, obs) if self.algo.recurrent else net(obs)

    def _mix(self, mixer, values: torch.Tensor, state: torch.Tensor | None) -> torch.Tensor:
        return mixer(values) if state is None else mixer(values, state)

    def loss(self, batch: Batch) -> torch.Tensor:
        """The TD loss of one batch (the real loss module's value on the same data)."""
        mixers = {}
        if self.mixer is not None:
            mixers = {
                "mix_online": lambda values, state: self._mix(self.mixer, values, state),
                "mix_target": lambda values, state: self._mix(self.target_mixer, values, state),
            }
        return td_loss(
            batch,
            self.algo,
            self.config,
            lambda obs: self._q(self.online, obs),
            lambda obs: self._q(self.target, obs),
            **mixers,
        )

    def step(self, batch: Batch) -> torch.Tensor:
        """loss, backward, clip, Adam step, target update: what `components.update` does."""
        loss = self.loss(batch)
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(self.params, self.config.grad_clip)
        self.optimizer.step()
        self.updates += 1
        with torch.no_grad():
            if self.config.target_update == "soft":
                torch._foreach_lerp_(self.target_params, self.params, self.config.tau)
            elif self.updates % self.config.hard_update_interval == 0:
                torch._foreach_copy_(self.target_params, self.params)
        return loss.detach()
