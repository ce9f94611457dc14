"""Neural fitted value iteration: a small MLP V(s) with a model look-ahead (PyTorch, CPU).

Needs the ``deep`` extra (``pip install 'errp-irl[deep]'``, PyTorch pinned to a CPU build);
importing this module without it raises one line saying so.

The network maps a cell's normalised coordinates and their Fourier features
(sin/cos of π · 2^j · x for j < ``fourier``) to V(s); each sweep sets the targets
max_a [R(s, a) + γ V(s′(s, a))] (``final``: R alone) from the current network and fits it
to them with a few full-batch Adam steps (neural fitted value iteration, the state-value
form of Riedmiller's neural fitted Q). As in :mod:`agent.approx_solvers`, the exact reward
is used in the look-ahead and only the continuation value is approximated. The network and
its optimiser persist between solves (warm start), and torch's RNG is seeded from the
``numpy.random.Generator`` passed to the first solve.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from agent.approx_solvers import continuation
from agent.errors import AgentInputError
from agent.gridworld import GridWorld
from agent.planning import PlanningProblem, SolverResult, greedy

try:
    import torch
except ImportError:  # pragma: no cover - exercised only without the extra
    raise AgentInputError(
        "the mlp-q solver needs PyTorch: pip install 'errp-irl[deep]'"
    ) from None


def coordinate_inputs(world: GridWorld, fourier: int) -> np.ndarray:
    """Network input per state: (x, y) scaled to [−1, 1] and their Fourier features."""
    xy = world.all_coords().astype(float)
    span = np.maximum(np.array([world.width - 1, world.height - 1], dtype=float), 1.0)
    z = 2.0 * (xy - [world.x_min, world.y_min]) / span - 1.0
    feats = [z]
    for j in range(fourier):
        feats += [np.sin(np.pi * 2**j * z), np.cos(np.pi * 2**j * z)]
    return np.concatenate(feats, axis=1)


@dataclass
class MLPQSolver:
    """Neural fitted value iteration (see the module docstring).

    Parameters
    ----------
    hidden : int
        Units of each of the two hidden layers.
    fourier : int
        Octaves of Fourier input features.
    sweeps : int
        Fitted-value sweeps per solve at most.
    steps_per_sweep : int
        Adam steps per sweep.
    lr : float
    tol : float
        Stop when the targets change by less than ``tol`` times max |R| in a sweep.
    threads : int
        torch intra-op threads.
    """

    hidden: int = 64
    fourier: int = 4
    sweeps: int = 300
    steps_per_sweep: int = 5
    lr: float = 3e-3
    tol: float = 1e-3
    threads: int = 1
    #: Plans on the known model, never executes a move (:attr:`agent.planning.Solver.model_free`).
    model_free: ClassVar[bool] = False
    total_sweeps: int = field(default=0, init=False, repr=False)
    _world: GridWorld | None = field(default=None, init=False, repr=False)
    _net: object = field(default=None, init=False, repr=False)

    def _prepare(self, world: GridWorld, rng: np.random.Generator) -> None:
        if self._world is world and self._net is not None:
            return
        torch.set_num_threads(self.threads)
        self._gen = torch.Generator().manual_seed(int(rng.integers(2**31)))
        x = coordinate_inputs(world, self.fourier)
        self._x = torch.as_tensor(x, dtype=torch.float32)
        layers = [
            torch.nn.Linear(x.shape[1], self.hidden),
            torch.nn.ReLU(),
            torch.nn.Linear(self.hidden, self.hidden),
            torch.nn.ReLU(),
            torch.nn.Linear(self.hidden, 1),
        ]
        with torch.no_grad():
            for layer in layers:
                if isinstance(layer, torch.nn.Linear):
                    bound = 1.0 / np.sqrt(layer.in_features)
                    layer.weight.uniform_(-bound, bound, generator=self._gen)
                    layer.bias.zero_()
        self._net = torch.nn.Sequential(*layers)
        self._opt = torch.optim.Adam(self._net.parameters(), lr=self.lr)
        self._world = world

    def _values(self) -> np.ndarray:
        with torch.no_grad():
            return self._net(self._x).numpy()[:, 0].astype(float)

    def solve(self, problem: PlanningProblem, rng: np.random.Generator) -> SolverResult:
        """Fit V to ``problem.reward_table()``; executes no environment step."""
        world = problem.world
        self._prepare(world, rng)
        r = problem.reward_table()
        scale = max(float(np.abs(r).max()), 1e-12)
        cont = continuation(r.shape, problem.gamma)
        nxt = world.next_state
        v = self._values() * scale
        prev = None
        for _ in range(self.sweeps):
            target = (r + cont * v[nxt]).max(axis=1) / scale
            y = torch.as_tensor(target, dtype=torch.float32)[:, None]
            for _ in range(self.steps_per_sweep):
                self._opt.zero_grad()
                loss = torch.mean((self._net(self._x) - y) ** 2)
                loss.backward()
                self._opt.step()
            v = self._values() * scale
            self.total_sweeps += 1
            if prev is not None and float(np.abs(target - prev).max()) <= self.tol:
                break
            prev = target
        q = r + cont * v[nxt]
        return SolverResult(policy=greedy(q, rng), q=q, env_steps=0)
