"""Network building blocks that TorchRL does not ship, and the multi-agent GRU fold.

Every network here is shared by all UAVs (parameter sharing, §4.4): it maps
("agents", "observation") `[*, n, obs_dim]` to ("agents", "action_value") `[*, n, 3]`.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase, TensorDictSequential
from torch import nn
from torchrl.modules import MLP, GRUModule

OBS_KEY = ("agents", "observation")
EMBEDDING_KEY = ("agents", "embedding")
MEMORY_KEY = ("agents", "memory")
HIDDEN_KEY = ("agents", "rnn_hidden")
ACTION_KEY = ("agents", "action")
CHOSEN_VALUE_KEY = ("agents", "chosen_action_value")
ACTION_VALUE_KEY = ("agents", "action_value")


class Conv1dFeatures(nn.Module):
    """PODQN's feature extractor (Table 1): the observation read as a 1-channel signal.

    Conv1d(1->4, k=4, s=2) -> ReLU -> Conv1d(4->1, k=3, s=1, p=1), flattened. No
    activation after conv2 (SPEC §7): with a ReLU there its single output channel was
    dead from initialisation on some seeds (all features 0 for every observation, so a
    constant policy that never learns). Hand-written because TorchRL has no Conv1d net
    (its ConvNet is 2-D only). Inputs shorter than the first kernel are zero-padded on
    the right to the kernel size, so the `local` preset (5 inputs) still yields one
    feature, as the spec reports.
    """

    def __init__(self, obs_dim: int, channels: int = 4, kernel_1: int = 4, stride_1: int = 2):
        super().__init__()
        self.obs_dim = obs_dim
        self.padded_dim = max(obs_dim, kernel_1)
        self.conv = nn.Sequential(
            nn.Conv1d(1, channels, kernel_size=kernel_1, stride=stride_1),
            nn.ReLU(),
            nn.Conv1d(channels, 1, kernel_size=3, stride=1, padding=1),
        )
        self.out_features = self.output_width(obs_dim, kernel_1, stride_1)
        self.as_matmul = False
        """Compute both convolutions as matmuls over unfolded windows (the same values to
        float tolerance): `algos.losses.QFunction` sets it when vmapped, because under torch.vmap a convolution
        with per-seed weights becomes a slow grouped convolution, a matmul a batched one."""

    @staticmethod
    def output_width(obs_dim: int, kernel_1: int = 4, stride_1: int = 2) -> int:
        """Features out of the stack for `obs_dim` inputs (conv2 keeps conv1's width)."""
        return (max(obs_dim, kernel_1) - kernel_1) // stride_1 + 1

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        lead = obs.shape[:-1]
        signal = obs.reshape(-1, 1, self.obs_dim)
        if self.padded_dim > self.obs_dim:
            signal = nn.functional.pad(signal, (0, self.padded_dim - self.obs_dim))
        features = self._matmul_conv(signal) if self.as_matmul else self.conv(signal)
        return features.reshape(*lead, self.out_features)

    def _matmul_conv(self, signal: torch.Tensor) -> torch.Tensor:
        conv_1, _, conv_2 = self.conv
        windows = signal[:, 0].unfold(-1, conv_1.kernel_size[0], conv_1.stride[0])  # [N, L, k]
        hidden = torch.relu(windows @ conv_1.weight[:, 0].T + conv_1.bias)  # [N, L, C]
        hidden = nn.functional.pad(hidden, (0, 0, 1, 1))  # conv_2's padding=1 along L
        windows = hidden.unfold(1, conv_2.kernel_size[0], 1)  # [N, L, C, 3]
        return torch.einsum("nlck,ck->nl", windows, conv_2.weight[0]) + conv_2.bias


class DuelingHead(nn.Module):
    """Q = V + A - mean(A) (Eq. 18) from a shared feature vector.

    TorchRL's DuelingMlpDQNet builds its own feature MLP, so it cannot sit after a GRU.
    """

    def __init__(self, in_features: int, n_actions: int):
        super().__init__()
        self.value = nn.Linear(in_features, 1)
        self.advantage = nn.Linear(in_features, n_actions)

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        advantage = self.advantage(features)
        return self.value(features) + advantage - advantage.mean(dim=-1, keepdim=True)


class MultiAgentGRU(TensorDictModuleBase):
    """One `GRUModule` shared by all agents, on the nested ("agents", ...) layout.

    GRUModule wants time as the last batch dimension and reads `is_init` at the root,
    so it cannot run on `[*, T, n]` agent data directly (TORCHRL_NOTES). This module
    moves the agent dim in front of time (recurrent mode) or folds it into the batch
    (step mode), runs the GRU, and moves the results back. The hidden state lives at
    ("agents", "rnn_hidden") `[*, n, 1, hidden]` and is reset where `is_init` is True.
    """

    def __init__(self, input_size: int, hidden_size: int):
        super().__init__()
        self.hidden_size = hidden_size
        self.gru = GRUModule(
            input_size=input_size,
            hidden_size=hidden_size,
            in_keys=["x", "h"],
            out_keys=["y", ("next", "h")],
        )
        self.in_keys = [EMBEDDING_KEY, HIDDEN_KEY, "is_init"]
        self.out_keys = [MEMORY_KEY, ("next", *HIDDEN_KEY)]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        x = tensordict.get(EMBEDDING_KEY)  # [*lead, n, E]
        n = x.shape[-2]
        lead = x.shape[:-2]
        hidden = tensordict.get(HIDDEN_KEY, None)
        is_init = tensordict.get("is_init").unsqueeze(-2).expand(*lead, n, 1)
        if self.gru.recurrent_mode and len(lead) >= 1:
            return self._sequences(tensordict, x, hidden, is_init)
        if hidden is None:
            hidden = x.new_zeros(*lead, n, 1, self.hidden_size)
        inner = TensorDict({"x": x, "h": hidden, "is_init": is_init}, batch_size=x.shape[:-1])
        inner = self.gru(inner)
        tensordict.set(MEMORY_KEY, inner.get("y"))
        tensordict.set(("next", *HIDDEN_KEY), inner.get(("next", "h")))
        return tensordict

    def _sequences(self, tensordict, x, hidden, is_init) -> TensorDictBase:
        """Recurrent mode: [*outer, T, n] -> [outer * n, T], every agent its own sequence.

        Flattened here, before GRUModule, which would otherwise copy each input to
        flatten it, the hidden state included; without a stored hidden state (the
        losses' case: sequences from the episode start) the zeros are an expanded
        scalar rather than a `[*outer, T, n, 1, H]` tensor, since only step 0 is read.
        Same GRU input and h_0, so the same values as flattening inside GRUModule.
        """
        *outer, steps, n = x.shape[:-1]

        def flat(t: torch.Tensor) -> torch.Tensor:  # [*outer, T, n, ...] -> [outer*n, T, ...]
            rest = t.shape[len(outer) + 2 :]
            return t.movedim(len(outer) + 1, len(outer)).reshape(-1, steps, *rest)

        if hidden is None:
            hidden = x.new_zeros(()).expand(math.prod(outer) * n, steps, 1, self.hidden_size)
        else:
            hidden = flat(hidden)
        inner = TensorDict(
            {"x": flat(x), "h": hidden, "is_init": flat(is_init)},
            batch_size=(math.prod(outer) * n, steps),
        )
        inner = self.gru(inner)

        def unflat(t: torch.Tensor) -> torch.Tensor:  # the inverse of flat
            return t.reshape(*outer, n, steps, *t.shape[2:]).movedim(len(outer), len(outer) + 1)

        tensordict.set(MEMORY_KEY, unflat(inner.get("y")))
        tensordict.set(("next", *HIDDEN_KEY), unflat(inner.get(("next", "h"))))
        return tensordict


def mlp_qnet(obs_dim: int, n_actions: int, hidden: list[int]) -> TensorDictModule:
    """Feed-forward Q-network (DQN, Double DQN)."""
    net = MLP(in_features=obs_dim, out_features=n_actions, num_cells=hidden)
    return TensorDictModule(net, in_keys=[OBS_KEY], out_keys=[ACTION_VALUE_KEY])


def dueling_mlp_qnet(obs_dim: int, n_actions: int, hidden: list[int]) -> TensorDictModule:
    """Dueling DQN: TorchRL's DuelingMlpDQNet (mean-subtracted advantage)."""
    from torchrl.modules.models import DuelingMlpDQNet

    width = hidden[-1]
    net = DuelingMlpDQNet(
        out_features=n_actions,
        mlp_kwargs_feature={
            "in_features": obs_dim,
            "num_cells": hidden[:-1],
            "out_features": width,
            "activation_class": nn.ReLU,
        },
        mlp_kwargs_output={"in_features": width, "num_cells": [width], "activation_class": nn.ReLU},
    )
    return TensorDictModule(net, in_keys=[OBS_KEY], out_keys=[ACTION_VALUE_KEY])


class RecurrentQNet(TensorDictSequential):
    """obs -> pre -> shared GRU -> post -> action values (`recurrent_qnet` builds it).

    Names its three parts, so code that runs them on plain tensors (the TD update in
    `algos.losses`, the plain-PyTorch reference) never unpacks the sequence by position.
    """

    @property
    def pre(self) -> nn.Module:
        """Observation `[*, obs_dim]` -> GRU input `[*, embed_dim]`."""
        return self.module[0].module

    @property
    def gru(self) -> nn.GRU:
        """The `nn.GRU` inside the shared GRUModule (its weights: the recurrent update's)."""
        return self.module[1].gru.gru

    @property
    def post(self) -> nn.Module:
        """GRU output `[*, hidden]` -> action values `[*, n_actions]`."""
        return self.module[2].module


def recurrent_qnet(pre: nn.Module, embed_dim: int, hidden: int, post: nn.Module) -> RecurrentQNet:
    """obs -> pre -> shared GRU -> post -> action values, as one TensorDictSequential."""
    return RecurrentQNet(
        TensorDictModule(pre, in_keys=[OBS_KEY], out_keys=[EMBEDDING_KEY]),
        MultiAgentGRU(embed_dim, hidden),
        TensorDictModule(post, in_keys=[MEMORY_KEY], out_keys=[ACTION_VALUE_KEY]),
    )
