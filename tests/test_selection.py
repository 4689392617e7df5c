"""Rank-based Poisson selection: ranks, offspring means, population-size statistics, elitism."""

from __future__ import annotations

import numpy as np
import pytest

from ens3_mj.ens3.selection import expected_offspring, ranks, select


def test_ranks_best_first_ties_to_lower_index():
    assert ranks([1.0, 3.0, 3.0, -2.0]).tolist() == [2, 0, 1, 3]
    assert ranks([5.0]).tolist() == [0]


def test_expected_offspring_rule():
    f = np.array([0.3, 2.0, -1.0, 0.9, 2.0])
    lam = expected_offspring(f, target=10, pressure=4.0)
    assert lam.sum() == pytest.approx(9.0)
    r = ranks(f)
    w = np.exp(-4.0 * r / 4)
    assert np.allclose(lam, 9.0 * w / w.sum())
    assert lam[1] > lam[4] > lam[3] > lam[0] > lam[2]
    flat = expected_offspring(f, target=10, pressure=0.0)
    assert np.allclose(flat, 9.0 / 5)


def test_select_structure():
    rng = np.random.default_rng(0)
    f = rng.normal(size=30)
    for _ in range(50):
        nxt = select(f, target=30, rng=rng)
        best = int(np.argmax(f))
        assert nxt[0] == (best, True)
        assert sum(p for _, p in nxt) == 1
        parents = [i for i, _ in nxt[1:]]
        assert all(0 <= i < 30 for i in parents)
        rank = ranks(f)
        assert [rank[i] for i in parents] == sorted(rank[i] for i in parents)  # grouped by rank
        assert len(nxt) >= 2


def test_offspring_counts_follow_the_poisson_means():
    rng = np.random.default_rng(1)
    f = np.linspace(0, 1, 20)
    lam = expected_offspring(f, 20, 4.0)
    counts = np.zeros(20)
    trials = 3000
    for _ in range(trials):
        for i, protected in select(f, 20, rng):
            if not protected:
                counts[i] += 1
    assert np.allclose(counts / trials, lam, atol=0.1)


def test_population_size_fluctuates_around_the_target():
    """200 generations of a toy fitness with the population carried over."""
    rng = np.random.default_rng(2)
    target = 50
    values = rng.normal(size=target)  # each individual's "genome" is a number
    sizes = []
    best_before = []
    for _ in range(200):
        fitness = -np.abs(values - 3.0)  # toy: get close to 3
        best = int(np.argmax(fitness))
        nxt = select(fitness, target, rng)
        best_before.append(values[best])
        new = []
        for i, protected in nxt:
            new.append(values[i] if protected else values[i] + rng.normal(scale=0.1))
        assert new[0] == values[best]  # the best survives unchanged
        values = np.array(new)
        sizes.append(len(values))
    sizes = np.array(sizes)
    assert abs(sizes.mean() - target) < 0.1 * target
    assert sizes.std() > 1.0  # n(t) really varies
    assert abs(best_before[-1] - 3.0) < abs(best_before[0] - 3.0)


def test_minimum_size_and_determinism():
    f = [0.0, 1.0]
    rng = np.random.default_rng(3)
    sizes = [len(select(f, 2, rng)) for _ in range(500)]
    assert min(sizes) >= 2
    a = select(np.arange(10.0), 10, np.random.default_rng(7))
    b = select(np.arange(10.0), 10, np.random.default_rng(7))
    assert a == b


def test_rejects_nan_and_bad_target():
    with pytest.raises(ValueError, match="individual 1 is NaN"):
        select([0.0, float("nan")], 5, np.random.default_rng(0))
    with pytest.raises(ValueError):
        select([0.0, 1.0], 1, np.random.default_rng(0))


def test_nerd_poisson_ranking_keeps_the_elite_fills_the_population_and_favours_the_best():
    from ens3_mj.ens3.selection import select_nerd

    rng = np.random.default_rng(0)
    f = np.array([5.0, 10.0, 1.0, 9.0, -2.0, 0.0])
    sizes, counts = [], np.zeros(6)
    for _ in range(200):
        out = select_nerd(f, 20, rng)
        assert out[0] == (1, True) and sum(p for _, p in out) == 1
        sizes.append(len(out))
        for i, _ in out:
            counts[i] += 1
    assert min(sizes) >= 20  # sweeps repeat until the population holds D
    assert counts[1] > counts[3] > counts[0] > counts[2]  # the soft-max favours the fitter
    # no spread of fitness: copies of the best fill the population
    assert select_nerd([3.0, 3.0, 3.0], 5, rng) == [(0, True)] + [(0, False)] * 4
    a = select_nerd(f, 20, np.random.default_rng(7))
    assert a == select_nerd(f, 20, np.random.default_rng(7))


def test_selection_method_is_a_checked_config_option():
    import pytest

    from ens3_mj.ens3.algorithm import ENS3Config
    from ens3_mj.errors import UserError

    assert ENS3Config.from_mapping({"selection": "nerd_poisson"}).to_dict()["selection"] == \
        "nerd_poisson"
    with pytest.raises(UserError, match="selection method 'tournament' unknown"):
        ENS3Config.from_mapping({"selection": "tournament"})
