"""The ENS3 selection operator S: differential survival with a variable population size.

Rule (docs/algorithm.md, "Selection"): rank the n individuals (best rank 0, ties to the lower
index), weight w_i = exp(-s * rank_i / max(n - 1, 1)), expected offspring
lambda_i = (D - 1) * w_i / sum(w), draw k_i ~ Poisson(lambda_i), and add one protected
(unmutated) copy of the best. If the total is below ``min_size`` all k_i are redrawn. So
E[n(t+1)] = D (up to the rare redraw) while n(t) fluctuates, as in ENS3.

This is a rank-based variant of NERD's PoissonDistributionRanking: ranks instead of the
variance-normalised soft-max keep the pressure independent of the fitness scale and of how
converged the population is (NERD's 1/sigma^2 term makes a converged population's pressure
explode), and only the elite survives unmutated (as in NERD, where other parents are mutated).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

#: Redraws before giving up and topping up with copies of the best (practically unreachable).
MAX_REDRAWS = 1000


def ranks(fitness: Sequence[float] | np.ndarray) -> np.ndarray:
    """Rank of each individual: 0 = best (highest fitness); ties go to the lower index."""
    f = _as_fitness(fitness)
    order = np.argsort(-f, kind="stable")
    r = np.empty(f.size, dtype=np.int64)
    r[order] = np.arange(f.size)
    return r


def expected_offspring(
    fitness: Sequence[float] | np.ndarray, target: int, pressure: float = 4.0
) -> np.ndarray:
    """lambda_i = (D - 1) * w_i / sum(w): the Poisson means of the mutated offspring."""
    r = ranks(fitness)
    w = np.exp(-float(pressure) * r / max(r.size - 1, 1))
    return (target - 1) * w / w.sum()


def select(
    fitness: Sequence[float] | np.ndarray,
    target: int,
    rng: np.random.Generator,
    pressure: float = 4.0,
    min_size: int = 2,
) -> list[tuple[int, bool]]:
    """Next population as (parent_index, protected) pairs.

    Order: the protected copy of the best first, then the offspring grouped by parent in rank
    order (best parent first). Protected entries are carried over unmutated; the others are
    mutated copies of their parent.
    """
    if target < 2:
        raise ValueError(f"target population size must be >= 2, got {target}")
    lam = expected_offspring(fitness, target, pressure)
    r = ranks(fitness)
    by_rank = np.argsort(r)
    best = int(by_rank[0])
    k = np.zeros(lam.size, dtype=np.int64)
    for _ in range(MAX_REDRAWS):
        k = rng.poisson(lam)
        if 1 + int(k.sum()) >= min_size:
            break
    else:  # pragma: no cover - probability ~ exp(-1000 * (D - 1))
        k[best] += max(0, min_size - 1 - int(k.sum()))
    out: list[tuple[int, bool]] = [(best, True)]
    for i in by_rank.tolist():
        out.extend([(i, False)] * int(k[i]))
    return out


def _as_fitness(fitness: Sequence[float] | np.ndarray) -> np.ndarray:
    f = np.asarray(fitness, dtype=np.float64)
    if f.ndim != 1 or f.size == 0:
        raise ValueError("fitness must be a non-empty 1-D sequence")
    bad = np.flatnonzero(np.isnan(f))
    if bad.size:
        raise ValueError(
            f"fitness of individual {int(bad[0])} is NaN; the evaluator must return numbers"
        )
    return f


def select_nerd(
    fitness: Sequence[float] | np.ndarray,
    target: int,
    rng: np.random.Generator,
    pressure: float = 1.0,
    preserved: int = 1,
) -> list[tuple[int, bool]]:
    """NERD's PoissonDistributionRanking (docs/reference/ens3.md section 1.4),
    for comparison with `select`: the best `preserved` parents carried over unmutated;
    fitness shifted to >= 0 and divided by the best, f_i in [0, 1]; soft-max shares
    o_i = exp(-pressure (1 - f_i) / var(f)) / sum; k_i ~ Poisson(z o_i), z = max(1, D - P);
    every other parent with k_i >= 1 stays too, mutated (NERD mutates unprotected survivors
    in place); sweeps repeat, each with the Poisson limit e^-b scaled by a further 0.9 (the
    mean grows by 0.105 per sweep), until the population holds >= D. Degenerate fitness (best
    0, no variance) fills the population with copies of the best. Same output format as
    `select`: (parent_index, protected), protected ones first."""
    if target < 2:
        raise ValueError(f"target population size must be >= 2, got {target}")
    f = _as_fitness(fitness)
    by_rank = np.argsort(ranks(f)).tolist()
    elite = by_rank[: max(1, min(preserved, f.size))]
    out: list[tuple[int, bool]] = [(i, True) for i in elite]
    shift = -min(0.0, float(f.min()))
    top = float(f.max()) + shift
    norm = (f + shift) / top if top > 0 else np.zeros_like(f)
    var = float(np.var(norm, ddof=1)) if f.size > 1 else 0.0
    if top <= 0 or var <= 0:
        return out + [(elite[0], False)] * max(0, target - len(out))
    share = np.exp(-float(pressure) * (1.0 - norm) / var)
    share /= share.sum()
    births = max(1, target - len(elite)) * share
    kept: set[int] = set(elite)
    children = np.zeros(f.size, dtype=np.int64)
    boost = 1.0
    for _ in range(MAX_REDRAWS):
        children += rng.poisson(births - math.log(boost))
        survivors = [i for i in by_rank if children[i] > 0 and i not in kept]
        if len(out) + len(survivors) + int(children.sum()) >= target:
            break
        boost *= 0.9
    for i in by_rank:
        if i not in kept and children[i] > 0:
            out.append((i, False))  # the surviving parent, mutated in place as in NERD
        out.extend([(i, False)] * int(children[i]))
    return out
