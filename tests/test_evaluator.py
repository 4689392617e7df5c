"""The fast evaluator against the dm_control task, bit for bit, and its parallel forms.

Exactness is asserted with array_equal / ==, never approx: the evaluator must reproduce the
composer task's trajectory, readings and fitness exactly, whatever the batch size, the worker
count or the evaluator kind.
"""

from __future__ import annotations

import dataclasses
import logging
import os

import mujoco
import numpy as np
import oracle_sensors as oracle
import pytest

import ens3_mj
from ens3_mj import sensors
from ens3_mj.config import load_spec
from ens3_mj.ens3.genome import Genome
from ens3_mj.ens3.network import Network
from ens3_mj.ens3.variation import VariationParams, mutate
from ens3_mj.episode import Episode
from ens3_mj.evaluation import (
    DIE_ENV,
    LocalEvaluator,
    Lockstep,
    PoolEvaluator,
    Rollout,
    compile_model,
    make_evaluator,
    network_inputs,
    worst_fitness,
)
from ens3_mj.sensors import NoiseLevels

OUTPUTS = ["motor_left", "motor_right"]


def hand_genome(spec) -> Genome:
    """Drives forward, turns away from the front and side sensors through a recurrent hidden
    neuron (self-weight 1.5: bistable), plus light synapses in the light tasks."""
    g = Genome.initial(spec.input_labels, OUTPUTS)
    n = len(spec.input_labels)
    left, right, h = n, n + 1, n + 2
    g.hidden, g.next_id = [h], h + 1
    g.bias = {left: 0.9, right: 0.8, h: 0.1}
    g.synapses = {(2, h): 3.0, (h, h): 1.5, (h, left): -2.5, (0, right): -2.0, (5, left): -2.0,
                  (3, right): -1.5, (left, right): 0.3}
    if n == 16:
        g.synapses.update({(10, left): 1.5, (13, right): 1.2})
    return g


def evolved_genome(spec, passes: int = 40, seed: int = 3) -> Genome:
    """An evolved-looking random network: many variation passes from the start network."""
    rng = np.random.default_rng(seed)
    p = VariationParams(p_insert_neuron=0.2, p_insert_synapse=0.5, p_change_bias=0.5,
                        evolve_bias=True)
    g = Genome.initial(spec.input_labels, OUTPUTS)
    for _ in range(passes):
        g = mutate(g, p, rng)
    return g


def population(spec, n: int) -> list[Genome]:
    return [evolved_genome(spec, 5 + 3 * k, k) for k in range(n)]


def composer_episode(task: str, overrides: list[str], genome: Genome, seed: int) -> dict:
    """Step the dm_control task itself with the genome's network, recording every step."""
    env = ens3_mj.load(task, seed=seed, overrides=overrides)
    spec = env.task.spec
    ts = env.reset()  # (the first reset compiles the physics: take its data afterwards)
    ep, data = env.task.episode, env.physics.data.ptr
    net = Network(genome)
    net.reset()
    # the readings of each step (the network acts on the observation: latency_steps old)
    rec = {"pose": [ep.pose(data)], "proximity": [ep.proximity.copy()],
           "light": [ep.light.copy()], "reward": [], "wheel_ctrl": []}
    total = 0.0
    while not ts.last():
        action = net.step(network_inputs(spec, ts.observation["proximity"],
                                         ts.observation["light"]))
        ts = env.step(action)
        total += ts.reward
        rec["pose"].append(ep.pose(data))
        rec["proximity"].append(ep.proximity.copy())
        rec["light"].append(ep.light.copy())
        rec["reward"].append(ts.reward)
        rec["wheel_ctrl"].append(data.ctrl[:2].copy())
    out = {k: np.asarray(v, dtype=float) for k, v in rec.items()}
    out["fitness"] = total
    out["collided"] = ep.collided
    out["ir_gain"], out["ir_floor"] = ep.ir_draws.gain, ep.ir_draws.floor
    return out


# -- exactness against the composer task ------------------------------------------------------

# the defaults have motion noise and a latency of 1 on; the last two cases turn them off and
# use a longer latency
CASES = [("obstacle", ["steps=400"], 0), ("light", ["steps=250"], 3),
         ("light_moving", ["steps=250"], 5),
         ("obstacle", ["steps=300", "robot.noise.motor=0", "robot.latency_steps=0"], 1),
         ("light", ["steps=200", "robot.latency_steps=3", "robot.noise.motor=0.2"], 4),
         # the measured IR model (the default above) with strong heterogeneity and noise
         ("obstacle", ["steps=300", "robot.ir_model=measured", "robot.ir.noise_sd=30",
                       "robot.ir.noise_rel=0.2", "robot.ir.gain_sd_day=0.5"], 4),
         ("obstacle", ["steps=300", "robot.ir_model=ksim"], 1),
         ("light", ["steps=200", "robot.ir_model=ksim"], 2),
         ("obstacle", ["steps=300", "robot.ir_model=roadnarrows"], 6)]
CASE_IDS = ["obstacle", "light", "light_moving", "obstacle_plain", "light_lag3",
            "obstacle-measured-noisy", "obstacle-ksim", "light-ksim", "obstacle-roadnarrows"]


@pytest.mark.parametrize(("task", "overrides", "seed"), CASES, ids=CASE_IDS)
@pytest.mark.parametrize("kind", ["hand", "evolved"])
def test_rollout_equals_composer_step_by_step(task, overrides, seed, kind):
    spec = load_spec(task, overrides)
    genome = hand_genome(spec) if kind == "hand" else evolved_genome(spec)
    ref = composer_episode(task, overrides, genome, seed)
    res = Rollout(spec).run(genome, seed, trace=True)
    tr = res.trace
    assert res.steps == len(ref["reward"]) and not res.failed
    for t in range(res.steps + 1):  # step by step, so a failure names the first bad step
        assert np.array_equal(tr["pose"][t], ref["pose"][t]), f"pose differs at step {t}"
        assert np.array_equal(tr["proximity"][t], ref["proximity"][t]), f"proximity, step {t}"
        if spec.uses_light:  # (the obstacle evaluator does not sense light: no lamps)
            assert np.array_equal(tr["light"][t], ref["light"][t]), f"light, step {t}"
    assert np.array_equal(tr["reward"], ref["reward"])
    assert np.array_equal(tr["wheel_ctrl"], ref["wheel_ctrl"])  # motion noise included
    assert res.fitness == ref["fitness"]
    assert res.collided == ref["collided"]
    assert np.array_equal(tr["ir_gain"][0], ref["ir_gain"])  # the same drawn IR sensors
    assert np.array_equal(tr["ir_floor"][0], ref["ir_floor"])
    # the same genome inside a full batch of others scores the same, too
    pop = population(spec, 9)
    pop.insert(4, genome)
    batch = LocalEvaluator(spec, slots=6).evaluate(pop, seed)
    assert batch[4].fitness == ref["fitness"] and batch[4].collided == ref["collided"]


def test_obstacle_collision_ends_episode_like_composer():
    overrides = ["steps=600"]
    spec = load_spec("obstacle", overrides)
    genome = Genome.initial(spec.input_labels, OUTPUTS)
    genome.bias = {8: 0.7, 9: 0.75}  # nearly straight ahead into something
    ref = composer_episode("obstacle", overrides, genome, 3)
    res = Rollout(spec).run(genome, 3, trace=True)
    assert ref["collided"] and res.collided and res.steps == len(ref["reward"]) < 600
    assert np.array_equal(res.trace["pose"], ref["pose"])
    assert res.fitness == ref["fitness"]


# -- the batch changes nothing ----------------------------------------------------------------

@pytest.mark.parametrize("task", ["obstacle", "light_moving"])
def test_results_do_not_depend_on_batch_size_or_order(task):
    spec = load_spec(task, ["steps=150"])
    pop = population(spec, 12)
    pop.append(pop[3].copy())  # a duplicate scores the same
    model = compile_model(spec)
    one = [Rollout(spec, model=model).run(g, 11) for g in pop]
    ref = [(r.fitness, r.steps, r.collided) for r in one]
    for slots in (1, 5, 64):
        got = Lockstep(spec, model=model, slots=slots).run(pop, 11)
        assert [(r.fitness, r.steps, r.collided) for r in got] == ref
    rev = Lockstep(spec, model=model, slots=4).run(pop[::-1], 11)
    assert [(r.fitness, r.steps, r.collided) for r in rev][::-1] == ref
    assert ref[3] == ref[-1]


@pytest.mark.parametrize("ir_model", ["measured", "ksim"])
def test_mixed_seeds_in_one_batch(ir_model):
    spec = load_spec("light", ["steps=100", f"robot.ir_model={ir_model}"])
    pop = population(spec, 6)
    ro = Rollout(spec)
    ref = {(k, s): ro.run(g, s).fitness for k, g in enumerate(pop) for s in (1, 2)}
    eng = Lockstep(spec, slots=5)
    for k, g in enumerate(pop):
        for s in (1, 2):
            eng.submit((k, s), g, s)
    got = {}
    while eng.busy:
        got.update((key, r.fitness) for key, r in eng.step())
    assert got == ref


@pytest.mark.parametrize("task", ["obstacle", "light_two"])
def test_run_starts_equals_one_rollout_per_start(task):
    spec = load_spec(task, ["steps=120"])
    genome = evolved_genome(spec)
    ro = Rollout(spec)
    seeds = [7, 3, 12, 7]
    ref = [ro.run(genome, s, trace=True) for s in seeds]
    got = ro.run_starts(genome, seeds, trace=True)
    assert len(got) == len(seeds)
    for a, b in zip(ref, got, strict=True):
        assert (a.fitness, a.steps, a.collided) == (b.fitness, b.steps, b.collided)
        assert np.array_equal(a.trace["pose"], b.trace["pose"])
        assert np.array_equal(a.trace["light"], b.trace["light"])
    assert not np.array_equal(got[0].trace["pose"], got[1].trace["pose"])  # starts differ


def test_evaluate_keeps_genome_order():
    spec = load_spec("obstacle", ["steps=200"])
    pop = population(spec, 8)
    ev = make_evaluator(spec, workers=1)
    fwd = ev.evaluate(pop, 5)
    assert ev.evaluate(pop[::-1], 5) == fwd[::-1]
    assert len(set(fwd)) > 4  # distinct genomes, distinct scores: the order is visible


def test_trace_matches_episode_helpers():
    spec = load_spec("light_moving", ["steps=60"])
    res = Rollout(spec).run(hand_genome(spec), 2, trace=True)
    tr = res.trace
    assert tr["pose"].shape == (61, 3) and tr["motors"].shape == (60, 2)
    assert tr["lamps"].shape == (61, 1, 3) and tr["odometry"].shape == (61, 2)
    assert tr["ir_gain"].shape == tr["ir_floor"].shape == (1, 8)
    assert tuple(tr["pose"][0][:2]) == res.start_pose[:2]
    total = 0.0
    for r in tr["reward"]:  # the fitness is the running sum, in step order
        total += r
    assert res.fitness == total


# -- the numerics the batch relies on ---------------------------------------------------------

def test_batch_sensing_equals_reference_implementation():
    """Episode/Lockstep readings (batch code) equal tests/oracle_sensors.py (the plain
    reference) at random poses near walls, obstacles and lamps, with and without noise."""
    spec = load_spec("light_two", ["robot.ir_model=roadnarrows"])  # the reference's model
    arena = dict(spec.arena, obstacles=[
        {"shape": "box", "pos": [0.2, 0.1], "size": [0.05, 0.1], "yaw": 20},
        {"shape": "cylinder", "pos": [-0.2, -0.1], "radius": 0.05}])
    spec = dataclasses.replace(spec, arena=arena)
    model = compile_model(spec)
    ep = Episode(spec, model, noise=False, light=True)
    d = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    levels = NoiseLevels()
    for _ in range(300):
        x, y = rng.uniform(-0.48, 0.48, 2)
        ep.place(d, x, y, rng.uniform(-np.pi, np.pi))
        assert np.array_equal(ep.proximity, oracle.proximity(ep.sensors, d))
        assert np.array_equal(ep.light, oracle.light(ep.sensors, d))
    noisy = Episode(spec, model, noise=True, light=True)
    mujoco.mj_resetData(model, d)
    noisy.reset(d, 9)
    for t in range(1, 200):
        noisy.step(d, rng.uniform(-1, 1, 2))
        assert np.array_equal(noisy.proximity,
                              oracle.proximity(noisy.sensors, d, noisy._prox_noise[t], levels))
        assert np.array_equal(noisy.light,
                              oracle.light(noisy.sensors, d, noisy._light_noise[t], levels))
    # the acceptance law the batch computes with cheaper calls, against the reference
    c = np.concatenate([np.linspace(-1.2, 1.2, 2001), [-0.0, 0.0, 0.5, -1.0, 1.0]])
    assert np.array_equal(sensors._angular_sensitivity(c), oracle.angular_sensitivity(c))


def test_elementwise_numpy_does_not_depend_on_array_shape():
    """The batch applies tanh / arccos / cos to padded 2-D slices and BLAS gemv to row views;
    each element must come out as it does in Network.step's own 1-D arrays."""
    rng = np.random.default_rng(1)
    a = rng.uniform(-6, 6, (37, 23))
    for f in (np.tanh, np.arccos, np.cos):
        x = np.clip(a, -1, 1) if f is np.arccos else a
        full = f(x[:, :17])
        for i in range(len(x)):
            assert np.array_equal(full[i], f(np.array(x[i, :17])))
    for n_non in (2, 3, 7, 20):
        wb = rng.uniform(-10, 10, (n_non, 9 + n_non))
        buf = np.concatenate(([1.0], rng.uniform(-1, 1, 8 + n_non)))
        rows = np.zeros((5, 40))
        rows[3, :len(buf)] = buf
        assert np.array_equal(np.dot(wb, buf), np.dot(wb, rows[3, :len(buf)]))


def test_safe_grid_never_hides_a_contact():
    """Where SafeGrid skips the contact search, no robot geom may touch a wall or obstacle:
    random poses (tilted too) all over the arena, many of them in contact."""
    spec = load_spec("obstacle_test")
    eng = Lockstep(spec, slots=1)
    ep, grid, model = eng.episode, eng._grid, eng.model
    d = mujoco.MjData(model)
    rng = np.random.default_rng(2)
    a = ep.qpos_adr
    touching = hidden = 0
    for _ in range(4000):
        x, y = rng.uniform(-0.52, 0.52, 2)
        quat = np.concatenate(([1.0], rng.normal(0, 0.15, 3) * [1, 1, 0] + [0, 0, rng.normal()]))
        mujoco.mj_resetData(model, d)
        d.qpos[a:a + 3] = (x, y, rng.uniform(-0.002, 0.01))
        d.qpos[a + 3:a + 7] = quat / np.linalg.norm(quat)
        mujoco.mj_forward(model, d)
        if ep._collision(d):
            touching += 1
            hidden += grid.safe(x, y)
    assert touching > 300 and hidden == 0
    assert 0.04 < grid.reach < 0.07


# -- failures ---------------------------------------------------------------------------------

def unstable_spec():
    """A real trigger: a 400 ms physics step (a config a user may write) makes the spinning
    robot's contacts blow up; MuJoCo reports mjWARN_BADQACC and resets the data."""
    return load_spec("obstacle", ["steps=300", "robot.physics_timestep=0.4",
                                  "robot.control_period=0.4"])


def spinner(spec) -> Genome:
    g = Genome.initial(spec.input_labels, OUTPUTS)
    g.bias = {8: 3.0, 9: -3.0}
    return g


def test_unstable_rollout_scores_worst_fitness_and_run_goes_on(caplog):
    spec = unstable_spec()
    still = Genome.initial(spec.input_labels, OUTPUTS)  # stands still: stays stable
    pop = [still, spinner(spec), still]
    with caplog.at_level(logging.WARNING, logger="ens3_mj.evaluation"):
        fit = LocalEvaluator(spec).evaluate(pop, 0)
    assert fit[1].failed and fit[1].steps < spec.steps and not fit[0].failed
    assert fit[1].fitness == worst_fitness(spec) and fit[0].fitness == fit[2].fitness == 0.0
    assert "numerically unstable" in caplog.text
    res = Rollout(spec).run(spinner(spec), 0)
    assert res.failed and res.steps < spec.steps


# -- parallel evaluators ----------------------------------------------------------------------

def test_pool_equals_local_and_replaces_a_dead_worker(tmp_path, monkeypatch, caplog):
    spec = load_spec("obstacle", ["steps=300"])
    pop = population(spec, 14)
    unstable = unstable_spec()
    local = LocalEvaluator(spec).evaluate(pop, 7)
    token = tmp_path / "die"
    monkeypatch.setenv(DIE_ENV, str(token))  # read when the workers start
    pool = make_evaluator(spec, workers=2)
    assert isinstance(pool, PoolEvaluator)
    try:
        assert pool.evaluate(pop, 7) == local
        token.touch()  # the next worker to get jobs dies holding them
        with caplog.at_level(logging.WARNING, logger="ens3_mj.evaluation"):
            assert pool.evaluate(pop, 7) == local
        assert not token.exists() and "died" in caplog.text
        assert pool.evaluate(pop[::-1], 7) == local[::-1]
        assert all(s["maxrss_kb"] > 0 for s in pool.stats())
    finally:
        pool.close()
    upool = PoolEvaluator(unstable, workers=2)
    try:
        fit = upool.evaluate([Genome.initial(unstable.input_labels, OUTPUTS), spinner(unstable)],
                             0)
    finally:
        upool.close()
    assert [r.fitness for r in fit] == [0.0, worst_fitness(unstable)]


class _RecordingPool(PoolEvaluator):
    """The pool, with the genome keys of every "jobs" message each worker is sent recorded."""

    def _spawn(self):
        w = super()._spawn()
        real, sent = w.conn, []

        class Conn:  # passes everything through to the real connection
            def send(self, msg):
                if msg[0] == "jobs":
                    sent.append([k for k, _, _ in msg[1]])
                real.send(msg)

            def __getattr__(self, name):
                return getattr(real, name)

        w.conn, w.sent = Conn(), sent
        return w


def test_pool_deals_each_worker_a_sample_of_the_call():
    # a population listed by lineage puts long and short episodes in stretches: consecutive
    # shares gave one of 2 workers 0.67-0.68 of the bench's work, dealt shares 0.52-0.54
    spec = load_spec("obstacle", ["steps=40"])
    pop = population(spec, 10)
    local = LocalEvaluator(spec).evaluate(pop, 3)
    pool = _RecordingPool(spec, workers=2)
    try:
        assert pool.evaluate(pop, 3) == local
        firsts = sorted(w.sent[0] for w in pool._pool)  # what each worker was sent first
    finally:
        pool.close()
    assert firsts == [[0, 2, 4, 6, 8], [1, 3, 5, 7, 9]]
    for workers, n, shares in ((3, 7, 1), (4, 3, 1), (2, 1, 1), (3, 50, 2)):
        pool = PoolEvaluator(spec, workers=workers)  # no worker starts before run()
        pool.shares = shares
        order = pool._dealt(n)
        assert sorted(order) == list(range(n))  # every genome once
        first = order[:pool._in_flight(n)]  # what worker 0 is sent first: strided
        assert first == list(range(0, n, workers))[:len(first)]


def test_pool_gives_up_when_workers_keep_dying(tmp_path, monkeypatch):
    spec = load_spec("obstacle", ["steps=50"])
    token = tmp_path / "die"
    token.write_text("always")  # every worker that gets work dies
    monkeypatch.setenv(DIE_ENV, str(token))
    pool = PoolEvaluator(spec, workers=2, slots=1)
    try:
        with pytest.raises(RuntimeError, match="killed 3 evaluation workers"):
            pool.evaluate(population(spec, 2), 0)
    finally:
        pool.close()


def _non_loopback_sockets() -> list:
    """The listening (and UDP) sockets of this process and its descendants (the Ray
    instance it started) that are reachable from another machine."""
    import ipaddress

    import psutil

    mine = {p.pid for p in psutil.Process().children(recursive=True)} | {os.getpid()}
    bad = []
    for c in psutil.net_connections(kind="inet"):
        if c.pid not in mine or not (c.status == psutil.CONN_LISTEN or not c.raddr):
            continue
        ip = ipaddress.ip_address(c.laddr.ip.split("%")[0])
        ip = getattr(ip, "ipv4_mapped", None) or ip
        if not ip.is_loopback:
            bad.append((c.laddr.ip, c.laddr.port, psutil.Process(c.pid).name()))
    return bad


def test_ray_equals_local(tmp_path, monkeypatch):
    ray = pytest.importorskip("ray")
    spec = load_spec("light", ["steps=120"])
    pop = population(spec, 8)
    local = LocalEvaluator(spec).evaluate(pop, 4)
    token = tmp_path / "die"
    monkeypatch.setenv(DIE_ENV, str(token))
    try:
        ev = make_evaluator(spec, workers=2, kind="ray")  # starts its own local Ray instance
        try:
            assert ev.evaluate(pop, 4) == local
            assert _non_loopback_sockets() == []  # GCS, raylet, workers, agents: 127.0.0.1
            token.touch()  # one actor dies in its next call; its chunk is redone
            assert ev.evaluate(pop, 4) == local
            assert not token.exists()
        finally:
            ev.close()
    finally:
        if ray.is_initialized():
            ray.shutdown()
