"""The local process pool: persistent forkserver workers, each building the model once and
stepping its share of the genomes (sent as JSON dicts) as one batch; a worker that dies is
replaced and its genomes evaluated again. Also the helpers the Ray actors share with it."""

from __future__ import annotations

import math
import multiprocessing as mp
import os
import resource
from collections import deque
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection, wait

from ..config import TaskSpec
from ..ens3.genome import Genome
from ..errors import UserError
from .engine import DEFAULT_SLOTS, Lockstep, per_genome
from .results import (
    EvalResult,
    RolloutResult,
    WorkersDied,
    _finished,
    evaluations,
    log,
    worst_fitness,
)

#: Test hook (environment variable naming a file): a worker that finds the file when jobs
#: arrive deletes it and dies (os._exit), once; see `_die_if_asked`.
DIE_ENV = "ENS3_MJ_TEST_WORKER_DIE_FILE"


def _maxrss_kb() -> int:
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)


def _pack(r: RolloutResult) -> tuple:
    return (r.fitness, r.steps, r.collided, r.failed, r.start_pose)


def _unpack(t: Sequence) -> RolloutResult:
    return RolloutResult(float(t[0]), int(t[1]), bool(t[2]), bool(t[3]), tuple(t[4]))


def _die_if_asked(path: str | None) -> None:
    """Test hook: a worker that claims the file (deletes it) dies at once without a word, as
    a crash would; a file that reads "always" kills every worker that sees it."""
    if not path:
        return
    try:
        with open(path) as f:
            always = f.read().strip() == "always"
        if not always:
            os.unlink(path)
    except FileNotFoundError:
        return
    os._exit(70)


def _pool_worker(conn: Connection, spec_dict: dict, noise: bool, slots: int,
                 die: str | None = None) -> None:
    """Worker process: build the model once, then run jobs as they come, batch kept full."""
    try:
        _serve(conn, spec_dict, noise, slots, die)
    except (EOFError, OSError, KeyboardInterrupt):
        pass  # the parent is gone or stopping (Ctrl-C, kill -9): leave without a traceback


def _serve(conn: Connection, spec_dict: dict, noise: bool, slots: int, die: str | None) -> None:
    engine = Lockstep(TaskSpec.from_config(spec_dict), noise=noise, slots=slots)
    conn.send(("ready", os.getpid()))
    while True:
        while not engine.busy or conn.poll():
            msg = conn.recv()
            if msg[0] == "jobs":
                _die_if_asked(die)
                _, jobs = msg
                refused = []
                for key, gd, seed in jobs:
                    try:
                        engine.submit(key, Genome.from_dict(gd), seed)
                    except UserError:  # beyond the genome limits (built in memory): it fails
                        refused.append((key, _pack(RolloutResult(worst_fitness(engine.spec), 0,
                                                                 False, True))))
                if refused:
                    conn.send(("done", refused))
            elif msg[0] == "stats":
                conn.send(("stats", {"pid": os.getpid(), "maxrss_kb": _maxrss_kb()}))
            else:  # "stop"
                conn.close()
                return
        done = engine.step()
        if done:
            conn.send(("done", [(k, _pack(r)) for k, r in done]))


def spec_to_config(spec: TaskSpec) -> dict:
    """A TaskSpec back to the plain config dict it was read from (for other processes); kept
    for older imports: `TaskSpec.to_config` is the one definition."""
    return spec.to_config()


class _Worker:
    def __init__(self, ctx, spec_dict: dict, noise: bool, slots: int) -> None:
        parent, child = ctx.Pipe()
        # the test hook is read here: forkserver children inherit the server's environment
        args = (child, spec_dict, noise, slots, os.environ.get(DIE_ENV))
        self.proc = ctx.Process(target=_pool_worker, args=args, daemon=True)
        self.proc.start()
        child.close()
        self.conn = parent
        self.inflight: set[int] = set()
        self.ready = False

    def stop(self) -> None:
        try:
            self.conn.send(("stop",))
        except (OSError, ValueError):
            pass
        self.proc.join(timeout=5)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        self.conn.close()


class PoolEvaluator:
    """Persistent worker processes (forkserver), each building the model once.

    Each worker gets its share of the genomes and steps them as one batch (`shares` > 1
    keeps part of the work back for whichever worker frees a slot first). A worker that dies
    is replaced and the genomes it held are evaluated again (same results: a result depends
    only on genome and seed); a genome that was held by three dying workers raises
    RuntimeError.
    """

    MAX_DEATHS = 3
    #: 1: each worker gets its whole share at once (largest batches); 2: half of it, the rest
    #: on demand (balances episodes that end early at the cost of smaller batches).
    shares = 1

    def __init__(self, spec: TaskSpec, workers: int, noise: bool = True,
                 slots: int | None = None) -> None:
        self.spec_dict = spec.to_config()
        self.workers = workers
        self.noise = noise
        self.slots = slots
        self._ctx = mp.get_context("forkserver")
        self._pool: list[_Worker] = []
        self.progress: Callable[[int], None] | None = None  # called with rollouts finished

    def _spawn(self) -> _Worker:
        return _Worker(self._ctx, self.spec_dict, self.noise, self.slots or DEFAULT_SLOTS)

    def _start(self) -> None:
        while len(self._pool) < self.workers:
            self._pool.append(self._spawn())

    def _in_flight(self, n_jobs: int) -> int:
        """Genomes a worker holds at once: its batch, 1/shares of its share of the call (the
        rest goes to whichever worker frees a slot first), plus a few so that a freed slot is
        refilled without waiting for the parent."""
        share = math.ceil(n_jobs / (self.shares * self.workers))
        batch = max(1, min(self.slots or DEFAULT_SLOTS, share))
        return batch + (max(1, batch // 4) if self.shares > 1 else 0)

    def _dealt(self, n: int) -> list[int]:
        """The order genomes leave the queue: with stride W (0, W, 2W, ..., then 1, 1 + W, ...),
        so that each worker's share is spread over the whole call and is not one stretch of
        it (with 2 workers and shares = 1, worker j gets exactly the genomes k = j mod 2). A
        population is listed in an order that follows its lineage (the bench's: generation
        bests, then the final population), and episodes that end at a collision cost a
        fraction of full-length ones, so consecutive stretches can hold very unequal work.
        Results do not depend on the order (a result depends only on genome and seed)."""
        w = self.workers
        return [k for j in range(w) for k in range(j, n, w)]

    def run(self, genomes: Sequence[Genome], seed: int | Sequence[int]) -> list[RolloutResult]:
        payload = [g.to_dict() for g in genomes]
        n = len(payload)
        seeds = per_genome(seed, n)
        results: list[RolloutResult | None] = [None] * n
        if not n:
            return []
        self._start()
        queue = deque(self._dealt(n))
        deaths: dict[int, int] = {}
        limit = self._in_flight(n)

        def feed(w: _Worker) -> None:
            jobs = []
            while queue and len(w.inflight) + len(jobs) < limit:
                jobs.append(queue.popleft())
            if jobs:
                w.inflight.update(jobs)
                try:
                    w.conn.send(("jobs", [(k, payload[k], seeds[k]) for k in jobs]))
                except (OSError, ValueError):
                    pass  # it died: its sentinel fires and the jobs are requeued

        for w in self._pool:
            feed(w)
        remaining = n
        while remaining:
            by_conn = {w.conn: w for w in self._pool}
            by_sentinel = {w.proc.sentinel: w for w in self._pool}
            for obj in wait(list(by_conn) + list(by_sentinel)):
                w = by_conn.get(obj) or by_sentinel.get(obj)
                if w is None or w not in self._pool:
                    continue
                try:
                    while w.conn.poll():
                        msg = w.conn.recv()
                        if msg[0] == "done":
                            for k, packed in msg[1]:
                                if results[k] is None:
                                    results[k] = _unpack(packed)
                                    remaining -= 1
                                    if self.progress is not None:
                                        self.progress(1)
                                w.inflight.discard(k)
                        elif msg[0] == "ready":
                            w.ready = True
                    if not w.proc.is_alive():
                        raise EOFError
                except (EOFError, OSError):
                    self._replace(w, queue, deaths)
                    continue
                feed(w)
            for w in self._pool:
                feed(w)
        return _finished(results, seed)

    def _replace(self, w: _Worker, queue: deque, deaths: dict[int, int]) -> None:
        lost = sorted(w.inflight)
        log.warning("an evaluation worker (pid %s) died; starting a new one and redoing %d "
                    "evaluations", w.proc.pid, len(lost))
        for k in lost:
            deaths[k] = deaths.get(k, 0) + 1
            if deaths[k] >= self.MAX_DEATHS:
                self.close()
                raise WorkersDied(f"genome {k} of this generation killed {deaths[k]} "
                                  "evaluation workers (out of memory? see dmesg); fix the "
                                  "cause, then continue the run with resume=RUN_DIR")
        queue.extendleft(reversed(lost))
        w.proc.join(timeout=1)
        w.conn.close()
        self._pool[self._pool.index(w)] = self._spawn()

    def evaluate(self, genomes: Sequence[Genome], seed: int | Sequence[int]
                 ) -> list[EvalResult]:
        return evaluations(self.run(genomes, seed))

    def stats(self) -> list[dict]:
        """Peak resident memory of each worker (getrusage in the worker)."""
        out = []
        for w in self._pool:
            w.conn.send(("stats",))
            while True:
                msg = w.conn.recv()
                if msg[0] == "stats":
                    out.append(msg[1])
                    break
        return out

    def close(self) -> None:
        pool, self._pool = self._pool, []
        for w in pool:
            w.stop()
