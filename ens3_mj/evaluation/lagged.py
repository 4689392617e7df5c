"""The lagged order of a `Lockstep` control step: the network, physics and sensing in two
MuJoCo calls per robot (see `LaggedOrder._step_lagged`). A mixin of `Lockstep`, moved here as
is from engine.py."""

from __future__ import annotations

from collections.abc import Hashable
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from ..episode import step_reward
from ._cfuncs import _concat
from .results import RolloutResult, log

if TYPE_CHECKING:
    from .engine import Lockstep


class LaggedOrder:
    """`Lockstep._step_lagged` and the failure it marks per row."""

    def _fail_row(self: Lockstep, i: int) -> None:
        """Slot `i`'s network gave NaN outputs (e.g. inf - inf in its sums): its rollout fails
        now, its wheels get 0 (never a NaN control) and it ends after this step."""
        c0 = 1 + self.n_in
        self._S[i, c0:c0 + 2] = 0.0
        self._A[i] = 0.0  # so the idle row stays finite once the episode has ended
        self.slots[i].failed = True

    def _step_lagged(self: Lockstep, act: list[int]) -> list[tuple[Hashable, RolloutResult]]:
        """The network, physics and sensing of one control step in two MuJoCo calls per robot.

        The split order (`_step_split`) ends a control step with a sensing `mj_step1` at the new
        pose, so that the next network can read it. When the network acts on readings at
        least one step old, the sensing can wait for the next control step's first physics
        step: `mj_step` with sensors on (its `mj_step1` at p(t) casts the rays there) and then
        the remaining substeps with sensors off. The C calls, their order and the state they
        see are the same as the split order's; only the Python in between moved (ctrl does
        not enter `mj_step1`), so every number is the same (tests/test_evaluator.py against
        the composer task). The readings of p(t) therefore come out of step t, and an episode
        that ends gets the final sensing `mj_step1` of the split order.

        The wheel commands are computed per robot in the physics loop, in Python floats with
        `motor_commands`' operations in its order (IEEE double arithmetic either way, so the
        same numbers as the composer's numpy), which saves a dozen numpy calls per step.
        """
        m, ms, ep, slots = self.model, self._sensing, self.episode, self.slots
        self._network(act)
        c0 = 1 + self.n_in
        motors = self._S[:, c0:c0 + 2]
        # motor signals (tanh outputs, so Episode.act's clip to [-1, 1] is the identity), then
        # the commanded wheel speeds of all rows in two numpy calls
        speed = motors * ep.max_speed
        if ep.quantize:
            np.rint(speed, out=speed)
        sl = speed.tolist()
        tl = self._t.tolist()  # index of this step: its first mj_step1 senses at p(t)
        if self._lamp_table:
            for i in act:
                slots[i].mocap[:] = self._lamp_table[tl[i]]
        tracing = self._tracing
        cmd = self._cmd
        step, step1 = mujoco.mj_step, mujoco.mj_step1
        more = ep.substeps - 1
        xa = ep.qpos_adr
        obstacle = ep.obstacle_flags
        floor_first = self._floor_first
        grid = self._grid
        cells, gn, gx0, ginv, lo, hi = grid.cells, grid.n, grid.x0, grid.inv, grid.lo, grid.hi
        term = self.spec.terminate_on_collision
        tc = self._common_t()
        ended: list[int] = []
        loop = self._loop
        if loop is None:
            self._loop = loop = [(i, slots[i], slots[i].data, slots[i].cmv, slots[i].wmv,
                                  slots[i].qmv, slots[i].gains) for i in act]
        for i, s, d, c, w, q, g in loop:
            v0, v1 = sl[i]
            if v0 != v0 or v1 != v1:  # NaN network outputs (tanh never gives inf)
                self._fail_row(i)
                v0 = v1 = 0.0  # rint(0 * max_speed)
            if g is not None:  # motor_commands with this step's motion noise, term by term
                gl, gr, gw = g[tl[i]]
                vl = gl * v0
                vr = gr * v1
                mean = (vl + vr) * 0.5
                half = gw * ((vr - vl) * 0.5)
                v0, v1 = mean - half, mean + half
            if tracing:
                cmd[i] = v0, v1
            c[0], c[1] = v0, v1
            try:
                step(ms, d, 1)  # mj_step1 at p(t) with the casts, then mj_step2
            except mujoco.FatalError as exc:
                log.warning("MuJoCo error in a rollout: %s", exc)
                s.failed = True
                ended.append(i)
                continue
            if w[3] or w[4]:  # p(t) was bad: the split order found it ending step t - 1
                s.failed, s.fail_at = True, tl[i]
                ended.append(i)
                continue
            if w[5] or s.failed:  # it ends after this step; like the split order, its
                s.failed = True  # physics and collision test go on until then
                ended.append(i)
            try:
                # the contacts checked below are found at the start of the last substep:
                # note where the robot is then
                if more > 1:
                    step(m, d, more - 1)
                x, y = q[xa], q[xa + 1]
                step(m, d, 1)
            except mujoco.FatalError as exc:
                log.warning("MuJoCo error in a rollout: %s", exc)
                s.failed = True
                ended.append(i)
                continue
            if (w[3] or w[4] or w[5]) and not s.failed:
                s.failed = True
                ended.append(i)
            if s.collided:
                continue
            if (lo < x < hi and lo < y < hi  # SafeGrid.safe, inline
                    and cells[int((x - gx0) * ginv) * gn + int((y - gx0) * ginv)] == 1):
                continue
            if not d.ncon:
                continue
            con = d.contact
            # a floor contact has the floor (a plane, the lowest geom type) as geom1
            if floor_first and not any(con.geom1.tolist()):
                continue
            s.collided = any(obstacle[a] or obstacle[b] for a, b in con.geom.tolist())
            if s.collided and term:
                ended.append(i)
        t = self._t  # (still this step's t: it advances below)
        # the readings of p(t), from the casts of this step's first mj_step1
        _concat(self._ray_views, out=self._rays.reshape(-1))
        if len(self._seeds) == 1:
            _, gain, offset, _ = self._tables[next(iter(self._seeds))]
            if gain is None:
                self._prox = ep.ir.readings(self._rays)
            elif tc is not None:  # one row of gains for all (broadcast: the same products)
                self._prox = ep.ir.readings(self._rays, gain[tc], offset[tc])
            else:
                self._prox = ep.ir.readings(self._rays, gain[t], offset[t])
        else:
            self._prox = self._prox_mixed(act, t)
        if self._latency == 1:
            pass  # the next network reads self._prox itself (`_observed`)
        elif tc is not None:
            self._hprox[:, tc % (self._latency + 1)] = self._prox
        else:
            self._hprox[np.arange(len(self.slots)), t % (self._latency + 1)] = self._prox
        self._t += self._on  # idle slots stay at t = 0
        self._clock += 1
        ended += self._deadline.pop(self._clock, ())
        reward = step_reward(False, ep.weights, motors, self._light)
        self._fitness += reward
        if self._tracing:
            for i in act:
                s = slots[i]
                if s.rec is not None:
                    if tl[i]:  # p(0)'s readings came with the reset
                        s.rec["proximity"].append(self._prox[i].copy())
                    self._record(s, i, motors[i], reward[i], prox=False)
        if not ended:
            return []
        # an episode that ends gets the split order's last, sensing mj_step1 at its new pose
        finish = sorted(set(ended))
        for i in finish:
            s = slots[i]
            if s.failed or s.job is None:
                continue
            try:
                step1(ms, s.data)
            except mujoco.FatalError as exc:
                log.warning("MuJoCo error in a rollout: %s", exc)
                s.failed = True
                continue
            w = s.wmv
            if w[3] or w[4] or w[5]:
                s.failed = True
            elif s.rec is not None:
                tn = int(self._t[i])
                _, gain, offset, _ = self._tables[s.job.seed]
                r = s.rays[None]
                last = (ep.ir.readings(r, gain[tn][None], offset[tn][None]) if gain is not None
                        else ep.ir.readings(r))
                s.rec["proximity"].append(last[0])
        return self._finish(act, finish)
