"""The split order of a `Lockstep` control step: the network, the physics, then a sensing
`mj_step1` at the new pose, so that the next network can read it (`Lockstep.step` runs it when
the lagged order does not apply: no latency, light sensed, or a single physics step per
control step). A mixin of `Lockstep`, moved here as is from engine.py."""

from __future__ import annotations

from collections.abc import Hashable
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from ..episode import motor_commands, step_reward
from ._cfuncs import _concat
from .results import RolloutResult, log

if TYPE_CHECKING:
    from .engine import Lockstep


class SplitOrder:
    """`Lockstep._step_split` and the batch operations only it uses."""

    def _step_split(self: Lockstep, act: list[int]) -> list[tuple[Hashable, RolloutResult]]:
        """One control step of the active episodes `act` in the split order: network, wheel
        commands with motion noise, `mj_step2` + `mj_step(substeps - 1)` + the sensing
        `mj_step1`, readings, reward."""
        spec, ep, m = self.spec, self.episode, self.model
        slots = self.slots
        self._network(act)
        c0 = 1 + self.n_in
        S = self._S
        # act: motor signals (tanh outputs, so Episode.act's clip to [-1, 1] is the identity),
        # wheel speeds, lamps
        motors = S[:, c0:c0 + 2]
        if not np.isfinite(motors).all():  # all rows: idle ones hold finite leftovers
            self._fail_non_finite(act, motors)
        speed = motors * ep.max_speed
        if ep.quantize:
            np.rint(speed, out=speed)
        speed = self._motion_noise(act, speed)
        self._cmd = speed
        speeds = speed.tolist()
        if self._lamp_table:
            tl = self._t.tolist()
            for i in act:
                slots[i].mocap[:] = self._lamp_table[tl[i]]
        step2, step, step1 = mujoco.mj_step2, mujoco.mj_step, mujoco.mj_step1
        ms = self._sensing
        more = ep.substeps - 1
        obstacle = ep.obstacle_flags
        floor_first = self._floor_first
        safe = self._grid.safe
        xa = ep.qpos_adr
        ended: list[int] = []
        term = spec.terminate_on_collision
        for i in act:
            s = slots[i]
            d = s.data
            c = s.cmv
            c[0], c[1] = speeds[i]
            q = s.qmv
            try:
                # the contacts checked below are found at the start of the last substep:
                # note where the robot is then
                if more:
                    step2(m, d)
                    if more > 1:
                        step(m, d, more - 1)
                    x, y = q[xa], q[xa + 1]
                    step(m, d, 1)
                else:
                    x, y = q[xa], q[xa + 1]
                    step2(m, d)
            except mujoco.FatalError as exc:
                log.warning("MuJoCo error in a rollout: %s", exc)
                s.failed = True
            else:
                if not (s.collided or not d.ncon or safe(x, y)):
                    con = d.contact
                    # a floor contact has the floor (a plane, the lowest geom type) as geom1
                    if not floor_first or any(con.geom1.tolist()):
                        s.collided = any(obstacle[a] or obstacle[b]
                                         for a, b in con.geom.tolist())
                        if s.collided and term:
                            ended.append(i)
            # sense: kinematics, collisions and rangefinders at the new pose, in one mj_step1
            try:
                step1(ms, d)
            except mujoco.FatalError as exc:
                log.warning("MuJoCo error in a rollout: %s", exc)
                s.failed = True
            # NaN/huge qpos, qvel or qacc: MuJoCo warns (and resets the data); mj_step1
            # checks qpos and qvel right after the integration
            w = s.wmv
            if s.failed or w[3] or w[4] or w[5]:
                s.failed = True
                ended.append(i)
        t = self._t
        t += self._on  # idle slots stay at t = 0
        self._clock += 1
        ended += self._deadline.pop(self._clock, ())
        _concat(self._ray_views, out=self._rays.reshape(-1))
        one_seed = len(self._seeds) == 1
        before = self._prox  # the readings this step began with (reassigned below, not written)
        if one_seed:
            _, gain, offset, _ = self._tables[next(iter(self._seeds))]
            if gain is not None:
                self._prox = ep.ir.readings(self._rays, gain[t], offset[t])
            else:
                self._prox = ep.ir.readings(self._rays)
        else:  # mixed seeds (incremental feeding): per-slot gains
            self._prox = self._prox_mixed(act)
        if self.sense_light:
            self._sense_light(act)
        if self._latency:
            rows = np.arange(len(self.slots))
            k = t % (self._latency + 1)
            self._hprox[rows, k] = self._prox
            self._hlight[rows, k] = self._light
        if ep.user_fitness is not None:
            reward = self._user_reward(act, motors, ended)
        else:
            reward = (step_reward(True, ep.weights, motors, self._light) if ep.light_task
                      else self._obstacle_reward(motors, before))
        self._fitness += reward
        if self._tracing:
            for i in act:
                if slots[i].rec is not None:
                    self._record(slots[i], i, motors[i], reward[i])
        if not ended:
            return []
        return self._finish(act, sorted(set(ended)))

    def _user_reward(self: Lockstep, act: list[int], motors: np.ndarray, ended: list[int]
                     ) -> np.ndarray:
        """This step's value of the user's fitness function for every row (idle rows get 0):
        the active rows as one batch, their quantities gathered as `Episode.user_step` reads
        them. A non-finite value fails that rollout (worst fitness), with one warning."""
        from ..fitness import Step

        ep, slots = self.episode, self.slots
        rows = np.array(act)
        pose = np.array([ep.pose(slots[i].data) for i in act])
        lamps = np.array([ep.lamp_positions(slots[i].data) for i in act]).reshape(
            len(act), -1, 3)
        step = Step.of(motors[rows], self._prox[rows], self._light[rows],
                       np.array([slots[i].collided for i in act]), pose, lamps, self._t[rows])
        try:
            values = np.asarray(ep.user_fitness(step), dtype=float).reshape(len(act))
        except Exception as exc:  # noqa: BLE001 - the user's function: its error, one line
            raise RuntimeError(f"fitness.function={self.spec.fitness_function} raised "
                               f"{type(exc).__name__}: {exc}") from None
        reward = np.zeros(len(slots))
        reward[rows] = values
        bad = ~np.isfinite(values)
        if bad.any():
            log.warning("fitness.function=%s returned a non-finite value: rollout scored as "
                        "failed", self.spec.fitness_function)
            for i in rows[bad].tolist():
                slots[i].failed = True
                ended.append(i)
            reward[rows[bad]] = 0.0
        return reward

    def _fail_non_finite(self: Lockstep, act: list[int], motors: np.ndarray) -> None:
        """A network whose outputs are NaN (e.g. inf - inf in its sums): its rollout fails now,
        its wheels get 0 (never a NaN control) and it ends after this step."""
        for i in act:
            if not np.isfinite(motors[i]).all():
                motors[i] = 0.0
                self._A[i] = 0.0  # so the idle row stays finite once the episode has ended
                self.slots[i].failed = True

    def _motion_noise(self: Lockstep, act: list[int], speed: np.ndarray) -> np.ndarray:
        """The commanded speeds (rows, 2) with each slot's motion noise of its step t."""
        if len(self._seeds) == 1:  # one seed: its gains of every slot's step t in one take
            gains = self._motor_gain[next(iter(self._seeds))]
            if gains is None:
                return speed
            tc = self._common_t()
            g = (gains[tc] if tc is not None
                 else gains[np.minimum(self._t, len(gains) - 1)].T)  # (idle slots: t = 0)
            vl = g[0] * speed[:, 0]  # motor_commands, term by term
            vr = g[1] * speed[:, 1]
            mean = (vl + vr) * 0.5
            half = g[2] * ((vr - vl) * 0.5)
            return np.stack((mean - half, mean + half), axis=-1)
        tables = [self._motor.get(self.slots[i].job.seed) for i in act]
        if all(tb is None for tb in tables):
            return speed
        noise = np.zeros((speed.shape[0], 3))
        tl = self._t.tolist()
        for i, tb in zip(act, tables, strict=True):
            if tb is not None:
                noise[i] = tb[tl[i]]
        return motor_commands(speed, noise, self.episode.motor_level)

    def _sense_light(self: Lockstep, act: list[int]) -> None:
        slots = self.slots
        sub = [slots[i] for i in act]
        k = len(sub)
        sites = np.concatenate([s.sites for s in sub]).reshape(k, -1, 3)
        xmat = np.concatenate([s.xmat for s in sub]).reshape(k, -1, 9)
        lamps = np.concatenate([s.lamps for s in sub]).reshape(k, -1, 3)
        gain = self._light_gain(act, self._t[act])
        self._light[act] = self.episode.sensors.light_batch([s.data for s in sub], sites, xmat,
                                                            lamps, gain)
