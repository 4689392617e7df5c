"""The same evaluation on a Ray cluster. Ray stays optional: it is imported only when a
RayEvaluator is built, and a missing Ray is one line naming the extra to install."""

from __future__ import annotations

import math
import os
from collections import deque
from collections.abc import Sequence

from ..config import TaskSpec
from ..ens3.genome import Genome
from ..errors import UserError, clip
from .engine import DEFAULT_SLOTS, Lockstep, per_genome
from .pool import DIE_ENV, _die_if_asked, _maxrss_kb, _pack, _unpack
from .results import EvalResult, RolloutResult, WorkersDied, _finished, evaluations, log


class RayEvaluator:
    """The same evaluation on a Ray cluster: one actor per worker, each builds the model once.

    Genomes go out in chunks, a new chunk to whichever actor finishes first; an actor that
    dies is replaced and its chunk evaluated again.
    """

    def __init__(self, spec: TaskSpec, workers: int, address: str | None = None,
                 noise: bool = True, slots: int | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise UserError("evaluator=ray needs Ray: pip install -e '.[distributed]'") from None
        self.ray = ray
        self._own = not ray.is_initialized()
        if self._own and address:
            check_ray_address(address)
        if self._own and not address:
            loopback_only()
        if self._own:
            ray.init(address=address, include_dashboard=False, log_to_driver=False,
                     ignore_reinit_error=True, **({} if address else {"num_cpus": workers}))
        self._actor_cls = ray.remote(num_cpus=1)(_RayWorker)
        self.spec_dict = spec.to_config()
        self.noise = noise
        self.slots = slots or DEFAULT_SLOTS
        self.actors = [self._new_actor() for _ in range(max(1, workers))]

    def _new_actor(self):
        return self._actor_cls.remote(self.spec_dict, self.noise, self.slots,
                                      os.environ.get(DIE_ENV))

    def run(self, genomes: Sequence[Genome], seed: int | Sequence[int]) -> list[RolloutResult]:
        ray = self.ray
        payload = [g.to_dict() for g in genomes]
        n = len(payload)
        seeds = per_genome(seed, n)
        size = max(1, min(self.slots, math.ceil(n / (2 * len(self.actors)))))
        chunks = deque(list(range(a, min(a + size, n))) for a in range(0, n, size))
        results: list[RolloutResult | None] = [None] * n
        running: dict = {}  # ref -> (actor index, chunk)
        deaths = 0

        def feed(a: int) -> None:
            if chunks:
                chunk = chunks.popleft()
                ref = self.actors[a].run.remote([payload[k] for k in chunk],
                                                [seeds[k] for k in chunk])
                running[ref] = (a, chunk)

        def top_up(a: int) -> None:  # two chunks per actor: one runs, one waits
            while chunks and sum(a2 == a for a2, _ in running.values()) < 2:
                feed(a)

        for a in range(len(self.actors)):
            top_up(a)
        while running:
            ready, _ = ray.wait(list(running), num_returns=1)
            ref = ready[0]
            a, chunk = running.pop(ref)
            try:
                for k, packed in zip(chunk, ray.get(ref), strict=True):
                    results[k] = _unpack(packed)
            except (ray.exceptions.RayActorError, ray.exceptions.WorkerCrashedError):
                deaths += 1
                if deaths > 3 * len(self.actors):
                    raise WorkersDied("Ray evaluation actors keep dying; see the Ray logs, "
                                      "then continue the run with resume=RUN_DIR") from None
                log.warning("a Ray evaluation actor died; starting a new one and redoing %d "
                            "evaluations", len(chunk))
                chunks.appendleft(chunk)
                for r2, (a2, c2) in list(running.items()):  # its other chunk is lost too
                    if a2 == a:
                        del running[r2]
                        chunks.appendleft(c2)
                self.actors[a] = self._new_actor()
            top_up(a)
        return _finished(results, seed)

    def evaluate(self, genomes: Sequence[Genome], seed: int | Sequence[int]
                 ) -> list[EvalResult]:
        return evaluations(self.run(genomes, seed))

    def stats(self) -> list[dict]:
        return self.ray.get([a.stats.remote() for a in self.actors])

    def close(self) -> None:
        for a in self.actors:
            self.ray.kill(a)
        self.actors = []
        if self._own:
            self.ray.shutdown()


def loopback_only() -> None:
    """Make the local Ray instance that ray.init is about to start listen on 127.0.0.1 only.

    Ray 2.58-2.61 on Linux binds its GCS, raylets, workers and agents to every interface
    ("::" / 0.0.0.0 / the node's address; 12 non-loopback sockets measured with psutil during
    an evaluation), and `_node_ip_address="127.0.0.1"` is turned back into the node's
    address. The switch Ray keeps for single-machine use on macOS / Windows (its local node IP
    is then the loopback one) gives every socket 127.0.0.1: set for the processes ray.init
    starts (environment) and for this one (the constant is read at import)."""
    os.environ["RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER"] = "0"
    from ray._private import ray_constants

    ray_constants.ENABLE_RAY_CLUSTER = False


class _RayWorker:
    def __init__(self, spec_dict: dict, noise: bool, slots: int = DEFAULT_SLOTS,
                 die: str | None = None) -> None:
        self.engine = Lockstep(TaskSpec.from_config(spec_dict), noise=noise, slots=slots)
        self.die = die

    def run(self, genome_dicts: list[dict], seeds: list[int]) -> list[tuple]:
        _die_if_asked(self.die)
        return [_pack(r) for r in self.engine.run([Genome.from_dict(g) for g in genome_dicts],
                                                  seeds)]

    def stats(self) -> dict:
        return {"pid": os.getpid(), "maxrss_kb": _maxrss_kb()}


#: Seconds to wait for a Ray cluster's address to accept a connection, then for a Ray driver
#: to connect to it, before giving up (Ray itself retries for many minutes).
RAY_CONNECT_TIMEOUT = 5.0
RAY_INIT_TIMEOUT = 20.0
_RAY_PROBE = ("import sys, ray; ray.init(address=sys.argv[1], include_dashboard=False, "
              "log_to_driver=False); ray.shutdown()")


def check_ray_address(address: str, timeout: float = RAY_CONNECT_TIMEOUT,
                      init_timeout: float = RAY_INIT_TIMEOUT) -> None:
    """A `host:port` (or `ray://host:port`) Ray address must accept a TCP connection within
    `timeout` s and a Ray driver (a probe process, killed when late) within `init_timeout`
    s; UserError otherwise. `auto` and `local` are left to Ray."""
    import socket
    import subprocess
    import sys

    a = address.strip()
    for prefix in ("ray://", "rayclient://"):
        a = a.removeprefix(prefix)
    if a in ("auto", "local") or "://" in a:
        return
    host, sep, port = a.rpartition(":")
    if not sep or not port.isdigit() or not host or not 0 < int(port) < 65536:
        raise UserError(f"ray_address={address!r} is not host:port (e.g. 127.0.0.1:6379 or "
                        "ray://HOST:10001); fix it or leave ray_address unset")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except OSError as exc:
        reason = "timed out" if isinstance(exc, TimeoutError) else (exc.strerror or str(exc))
        raise UserError(f"no Ray cluster answers at ray_address={address} ({reason}); start "
                        "one with `ray start --head` or leave ray_address unset for a local "
                        "Ray") from None
    try:
        probe = subprocess.run([sys.executable, "-c", _RAY_PROBE, address], capture_output=True,
                               text=True, timeout=init_timeout)
    except subprocess.TimeoutExpired:
        raise UserError(f"ray_address={address} accepts connections but no Ray cluster "
                        f"answered within {init_timeout:g} s; check the address and port (the "
                        "GCS port, 6379 by default) or leave ray_address unset") from None
    if probe.returncode != 0:
        last = (probe.stderr.strip().splitlines() or ["no message"])[-1]
        raise UserError(f"cannot connect to Ray at ray_address={address} ({clip(last)}); check "
                        "the cluster or leave ray_address unset")
