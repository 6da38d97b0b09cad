"""The one gradient update of every learner: S >= 1 seeds of one algorithm and config,
parameters stacked on a leading seed dim (SPEC §7 "seeds side by side", issue 9).

Every run trains here, one seed (S = 1) or many. Each seed keeps its own parameter
holder, optimizer and target updater (`algos.training.components.make_learner` builds them);
`StackedUpdate` copies their parameters, target parameters and Adam state into stacked
tensors, trains those, and `export`s seed s's slice back, so checkpoints, evaluation and
collection are a single run's.

The loss is `algos.losses.td_loss`, called with each seed's parameters through
`TensorDict.to_module` on one copy of the networks (`QFunction`, `Mixer`). With S > 1 it
runs under `torch.vmap`: every matmul of the S seeds becomes one batched matmul, and at
small batches, where a single update is bound by per-op overhead rather than FLOPs, S
updates cost little more than one (the GRU then runs gate by gate, `gru_sequence`:
`nn.GRU` has no vmap rule). With S = 1 it is called directly on seed 0's slice, with
the GRU as one `nn.GRU` call, which is faster for one seed.

Per seed: gradient clipping on the seed's own total norm, Adam (elementwise, so one
Adam over stacked tensors is S independent ones), the target rule, and the divergence
check.

How the S seeds' losses run is `stack` (`stack_update`): `vmap`, `loop` (each seed's loss
in turn, one backward: what S single updates cost, without the vmap machinery), or `auto`:
at the first update, both ways on the same batch, kept as `loop` only if it gives bitwise
the same losses and gradients as `vmap` (on CPU: DQN and Double DQN) and is faster there,
so the choice changes a run's speed and never its numbers (README, "Stacked or one by
one").

`compile=True` (`compile_update=true`) runs the loss, forward and backward, through
`torch.compile`: 1.4-1.8x faster for DQN and Double DQN (README, "Where else compiling
pays"); the rest of the step stays eager.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Sequence

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.objectives import HardUpdate, SoftUpdate

from algos.base import Algorithm
from algos.losses import Batch, td_loss
from conf.schema import STACK_UPDATES

CHOICE_ROUNDS = 3
"""`auto`'s timed calls of each way (after one that warms up and checks identity)."""
LOOP_MARGIN = 0.8
"""`auto` keeps `loop` only if its median time is at most this share of `vmap`'s. A few
calls at the first update, on a loaded machine, cannot tell a near tie: VDN on `unknown`
with 4 UAVs and 5 seeds timed 115.8 (loop) against 116.9 ms (vmap) there, then ran 46-58
updates/s in `loop` against 85-98 in `vmap` over whole batches."""

GROUPS = (  # (stacked group, the parameter holder's online params, its target params)
    ("value", "value_network_params", "target_value_network_params"),
    ("mixer", "mixer_network_params", "target_mixer_network_params"),
)


def stack_batches(batches: Sequence[Batch]) -> Batch:
    """The seeds' batches, one per seed, as the one `[S, ...]` batch `StackedUpdate.step`
    takes."""
    return {key: torch.stack([batch[key] for batch in batches]) for key in batches[0]}


class SeedsDiverged(RuntimeError):
    """Some seeds' update had a non-finite loss or gradient norm; nothing was applied."""

    def __init__(self, seeds: list[int], losses: list[float], norms: list[float]):
        self.seeds, self.losses, self.norms = seeds, losses, norms
        super().__init__(f"non-finite loss / gradient norm for stacked seeds {seeds}")


class StackedUpdate:
    """One gradient update of S seeds of one algorithm and config, vmapped over seeds."""

    def __init__(self, algo: Algorithm, cfg, loss_modules: Sequence, optimizers: Sequence,
                 target_updaters: Sequence, stack: str = "vmap",
                 compile: bool = False):  # fmt: skip
        self.algo, self.config = algo, cfg.algo
        self.seeds = len(loss_modules)
        template = loss_modules[0]
        self.has_mixer = template.has_mixer
        self.groups = [g for g in GROUPS if g[0] == "value" or self.has_mixer]
        self.q, self.mixer = template.loss_functions()  # one copy of the networks for all seeds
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
        self.seed_loss = self._loss
        if compile:  # `compile_update`: the loss's forward and backward through inductor
            self.vmapped_losses = torch.compile(self.vmapped_losses)
            self.seed_loss = torch.compile(self._loss)
        if stack not in STACK_UPDATES:
            raise ValueError(
                f"stack_update={stack!r}: allowed values are {', '.join(STACK_UPDATES)}"
            )
        self.vmap = stack != "loop" and self.seeds > 1
        """Whether `step` vmaps the loss over seeds; else each seed's loss is called
        directly, one after another in one graph (`mode`)."""
        self.choose = stack == "auto" and self.seeds > 1 and not compile
        """`auto` (not compiled: that would compile both ways): choose at the first step."""
        # Seeds side by side run the vmapped ops even one after another (`loop`), so both
        # ways give the same numbers: only the single seed uses the fused nn.GRU.
        self.q.vmapped = self.seeds > 1

    @classmethod
    def single(cls, algo: Algorithm, cfg, loss, optimizer, target_updater) -> StackedUpdate:
        """The update of one seed (S = 1), as `train` runs it."""
        return cls(algo, cfg, [loss], [optimizer], [target_updater])

    # -- parameters in and out ---------------------------------------------------------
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
    def _loss(self, params: TensorDictBase, targets: TensorDictBase, batch: Batch) -> torch.Tensor:
        q, mixer, mixers = self.q, self.mixer, {}
        if mixer is not None:
            mixers = {
                "mix_online": lambda values, state: mixer(params["mixer"], values, state),
                "mix_target": lambda values, state: mixer(targets["mixer"], values, state),
            }
        return td_loss(
            batch,
            self.algo,
            self.config,
            lambda obs: q(params["value"], obs),
            lambda obs: q(targets["value"], obs),
            **mixers,
        )

    @property
    def mode(self) -> str:
        """How the seeds' losses run: vmap (one vmapped call), loop (S direct calls, one
        backward) or direct (one seed); train.csv's `update_mode`."""
        return "vmap" if self.vmap else "loop" if self.seeds > 1 else "direct"

    def losses(self, batch: Batch) -> torch.Tensor:
        """Every seed's loss `[S]` on `batch` (each tensor `[S, ...]`)."""
        if self.vmap:
            return self.vmapped_losses(self.params, self.targets, batch)
        return torch.stack(
            [
                self.seed_loss(self.params[s], self.targets[s], {k: v[s] for k, v in batch.items()})
                for s in range(self.seeds)
            ]
        )

    def _choose(self, batch: Batch) -> None:
        """`auto`: run the first batch's losses and gradients both ways (nothing applied);
        keep `loop` where its numbers are bitwise vmap's and its median time clearly lower
        (`LOOP_MARGIN`)."""
        timed: dict[str, list[float]] = {"vmap": [], "loop": []}
        for round_index in range(1 + CHOICE_ROUNDS):  # round 0 warms up and checks identity
            outputs = {}
            for mode in timed:  # alternating, so a change of load hits both ways
                self.vmap = mode == "vmap"
                start = time.perf_counter()
                losses = self.losses(batch)
                grads = torch.autograd.grad(losses.sum(), self.leaves)
                if losses.is_cuda:
                    torch.cuda.synchronize(losses.device)
                outputs[mode] = [losses.detach(), *grads]
                timed[mode].append(time.perf_counter() - start)
            if round_index == 0:
                identical = all(torch.equal(a, b) for a, b in zip(*outputs.values(), strict=True))
                if not identical:
                    break
        median_ms = {mode: 1e3 * statistics.median(t[1:] or t) for mode, t in timed.items()}
        self.vmap = not (identical and median_ms["loop"] <= LOOP_MARGIN * median_ms["vmap"])
        self.choose = False
        loop = f"loop {median_ms['loop']:.1f} ms" if identical else "loop not bitwise vmap's"
        print(f"[stack_update=auto] {self.mode}: vmap {median_ms['vmap']:.1f} ms, {loop}"
              f" (one update of {self.seeds} seeds)")  # fmt: skip

    # -- the update ------------------------------------------------------------------------
    def step(self, batch: dict[str, torch.Tensor]) -> list[float]:
        """One update of every seed on `batch` (each tensor `[S, ...]`); the seeds' losses.

        Raises `SeedsDiverged` (before any parameter moves) if a seed's loss or gradient
        norm is not finite.
        """
        if self.choose:
            self._choose(batch)
        losses = self.losses(batch)  # [S]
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
