"""Discrete-time additive recurrent network (the Pasemann / NERD "AdditiveTD" neuron model).

Input units are linear buffers; every non-input unit i is updated synchronously,

    a_i(t+1) = theta_i + sum_j w_ij * o_j(t),    o_i(t+1) = tanh(a_i(t+1)),

where o(t) already holds the current sensor values in its input slots. So an input reaches an
output in one step, and every extra hidden unit on a path adds one step of delay.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ens3_mj.ens3.genome import Genome
from ens3_mj.errors import UserError


class Network:
    """A genome compiled to dense arrays for fast stepping (compile once per rollout).

    Neurons are ordered inputs, outputs, hidden (``ids`` gives the genome id at each position).
    Internally the bias is stored as column 0 of one matrix that multiplies ``[1, o(t)]``, so a
    step is a copy, one matrix-vector product and one tanh into preallocated buffers. The
    product runs single-threaded in BLAS for these sizes, so results are bit-identical across
    processes on the same machine and numpy build (different CPU kernels may differ in the last
    bit).
    """

    def __init__(self, genome: Genome) -> None:
        genome.validate("network genome")
        self.n_inputs = genome.n_inputs
        self.n_outputs = genome.n_outputs
        self.n_hidden = genome.n_hidden
        self.ids: list[int] = genome.neuron_ids
        self.index: dict[int, int] = {nid: k for k, nid in enumerate(self.ids)}
        n_all = len(self.ids)
        n_non = n_all - self.n_inputs
        self.n_neurons = n_all
        # Column 0 = bias (multiplies the constant 1 in _buf[0]); columns 1.. = W.
        self._wb = np.zeros((n_non, n_all + 1), dtype=np.float64)
        for k, nid in enumerate(genome.noninput_ids):
            self._wb[k, 0] = genome.bias[nid]
        for (s, t), w in sorted(genome.synapses.items()):
            self._wb[self.index[t] - self.n_inputs, 1 + self.index[s]] = w
        self._buf = np.zeros(n_all + 1, dtype=np.float64)
        self._buf[0] = 1.0
        self._a = np.zeros(n_non, dtype=np.float64)
        n_in, n_out = self.n_inputs, self.n_outputs
        self._in = self._buf[1 : 1 + n_in]
        self._non = self._buf[1 + n_in :]
        self._out = self._buf[1 + n_in : 1 + n_in + n_out]

    @property
    def W(self) -> np.ndarray:  # noqa: N802 - the paper's symbol
        """Weights, shape (n_non_input, n_neurons): row = target, column = source (a view)."""
        return self._wb[:, 1:]

    @property
    def theta(self) -> np.ndarray:
        """Biases of the non-input units (a view)."""
        return self._wb[:, 0]

    @property
    def state(self) -> np.ndarray:
        """o(t) of all neurons in network order (a live view; copy it to keep it)."""
        return self._buf[1:]

    @property
    def outputs(self) -> np.ndarray:
        """Current output-unit values (a live view; copy it to keep it)."""
        return self._out

    @property
    def activations(self) -> np.ndarray:
        """a(t) of the non-input units from the last step (a live view)."""
        return self._a

    def reset(self) -> None:
        """Zero the state (start of a rollout)."""
        self._buf[1:] = 0.0

    def step(self, x: np.ndarray) -> np.ndarray:
        """Advance one step with sensor vector ``x`` and return the new outputs.

        The result is a view into the state buffer that the next step overwrites. No checks
        are made here (hot path): ``x`` must have ``n_inputs`` entries.
        """
        np.copyto(self._in, x)
        np.dot(self._wb, self._buf, out=self._a)
        np.tanh(self._a, out=self._non)
        return self._out

    def run(self, xs: np.ndarray) -> np.ndarray:
        """Step through an input sequence of shape (T, n_inputs); return outputs (T, n_outputs)."""
        xs = np.asarray(xs, dtype=np.float64)
        if xs.ndim != 2 or xs.shape[1] != self.n_inputs:
            raise ValueError(f"inputs must have shape (T, {self.n_inputs}), got {xs.shape}")
        out = np.empty((xs.shape[0], self.n_outputs))
        for t in range(xs.shape[0]):
            out[t] = self.step(xs[t])
        return out


# ------------------------------------------------------------------------ analysis helpers


def self_loop(genome: Genome, neuron: int) -> tuple[float, float]:
    """(self-weight, bias) of one non-input neuron, for :func:`hysteresis` on evolved networks."""
    if neuron not in genome.bias:
        raise UserError(
            f"neuron {neuron} is not an output or hidden neuron of this genome; "
            f"pick one of {genome.noninput_ids}"
        )
    return genome.synapses.get((neuron, neuron), 0.0), genome.bias[neuron]


def bistable_interval(self_weight: float, bias: float = 0.0) -> tuple[float, float] | None:
    """Analytic input interval with two stable fixed points of o = tanh(bias + w*o + I).

    For w > 1 the fixed-point curve I(o) = atanh(o) - w*o - bias folds at o = +-sqrt(1 - 1/w),
    giving the interval (-c - bias, c - bias) with c = w*o* - atanh(o*). None for w <= 1.
    """
    w = float(self_weight)
    if w <= 1.0:
        return None
    o_star = math.sqrt(1.0 - 1.0 / w)
    c = w * o_star - math.atanh(o_star)
    return (-c - bias, c - bias)


def hysteresis(
    self_weight: float,
    bias: float = 0.0,
    inputs: Sequence[float] | np.ndarray | None = None,
    settle: int = 200,
    tol: float = 1e-2,
) -> tuple[np.ndarray, np.ndarray, tuple[float, float] | None]:
    """Sweep a constant external input up then down through a self-connected neuron.

    ``inputs`` should be ascending (default: 801 points over +-(|w| + |bias| + 1)). At each
    input value the neuron o <- tanh(bias + w*o + I) runs ``settle`` steps starting from
    the state left by the previous value (quasi-static sweep). Returns the settled outputs of
    the up sweep and of the down sweep (both ordered like ``inputs``) and the (min, max) inputs
    where they differ by more than ``tol`` -- the observed bistable (hysteresis) interval -- or
    None. For an evolved neuron, treat all its other synaptic input as the external input:
    ``hysteresis(*self_loop(genome, nid))``. Paper section 4.1: w > 1 gives hysteresis.
    """
    w, b = float(self_weight), float(bias)
    if inputs is None:
        span = abs(w) + abs(b) + 1.0
        grid = np.linspace(-span, span, 801)
    else:
        grid = np.asarray(inputs, dtype=np.float64)
    if grid.ndim != 1 or grid.size == 0:
        raise ValueError("inputs must be a non-empty 1-D sequence")
    up = np.empty(grid.size)
    down = np.empty(grid.size)
    o = 0.0  # the neuron at rest; the first input value settles it on the lower branch
    values = grid.tolist()
    for k, inp in enumerate(values):
        for _ in range(settle):
            o = math.tanh(b + w * o + inp)
        up[k] = o
    for k in range(grid.size - 1, -1, -1):  # continue from the top of the up sweep
        inp = values[k]
        for _ in range(settle):
            o = math.tanh(b + w * o + inp)
        down[k] = o
    differ = np.abs(up - down) > tol
    if not differ.any():
        return up, down, None
    return up, down, (float(grid[differ].min()), float(grid[differ].max()))
