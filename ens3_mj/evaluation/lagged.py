"""The lagged order of a `Lockstep` control step: the network, physics and sensing in two
MuJoCo calls per robot, either through one `mujoco.batch.Batch` for the whole batch
(`LaggedOrder._step_lagged`, from `engine.BATCH_MIN` active episodes) or as a Python loop over
each robot's MjData (`LaggedOrder._step_lagged_loop`). A mixin of `Lockstep`."""

from __future__ import annotations

from collections.abc import Hashable
from typing import TYPE_CHECKING

import mujoco
import numpy as np
from mujoco.batch import SimulationError
from mujoco.batch import _ids as _batch_ids

from ..episode import step_reward
from ._cfuncs import _concat
from .results import RolloutResult, log

if TYPE_CHECKING:
    from ..episode import Episode
    from .engine import Lockstep, _Slot

_INTEGRATION = mujoco.mjtState.mjSTATE_INTEGRATION
_isnan = getattr(np.isnan, "_implementation", np.isnan)
_copyto = getattr(np.copyto, "_implementation", np.copyto)


def _ids(rows: list[int], nsim: int) -> np.ndarray | None:
    """Batch ids of the sorted rows `rows` (None: all), checked as `Batch.step` would."""
    return _batch_ids(np.asarray(rows, dtype=np.int32), nsim) if rows != list(range(nsim)) \
        else None


def _rows(rows: list[int]) -> np.ndarray:
    """Batch ids of a subset of checked ids, in their order (so valid: no check)."""
    return np.array(rows, dtype=np.int32)


class LaggedOrder:
    """`Lockstep._step_lagged` and the failure it marks per row."""

    def _fail_row(self: Lockstep, i: int) -> None:
        """Slot `i`'s network gave NaN outputs (e.g. inf - inf in its sums): its rollout fails
        now, its wheels get 0 (never a NaN control) and it ends after this step."""
        c0 = 1 + self.n_in
        self._S[i, c0:c0 + 2] = 0.0
        self._A[i] = 0.0  # so the idle row stays finite once the episode has ended
        self.slots[i].failed = True

    def _step_lagged_loop(self: Lockstep, act: list[int]
                          ) -> list[tuple[Hashable, RolloutResult]]:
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
        motors, sl, tl = self._commands(ep, act)
        if self._lamp_table:
            for i in act:
                slots[i].mocap[:] = self._lamp_table[tl[i]]
        tracing = self._tracing
        cmd = self._cmd
        step = mujoco.mj_step
        more = ep.substeps - 1
        xa = ep.qpos_adr
        obstacle = ep.obstacle_flags
        floor_first = self._floor_first
        grid = self._grid
        cells, gn, gx0, ginv, lo, hi = grid.cells, grid.n, grid.x0, grid.inv, grid.lo, grid.hi
        term = self.spec.terminate_on_collision
        tc = self._common_t()
        ended: list[int] = []
        light, lsites, lxmat = self.sense_light, self._lsites, self._lxmat
        cull = self._cull
        culled: list[int] = []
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
            sense = ms
            if cull is not None and cull.clear(q[xa], q[xa + 1], q[xa + 2], q[xa + 4], q[xa + 5]):
                sense = m  # nothing within IR range: no casts (every ray reads "no hit")
                culled.append(i)
            try:
                step(sense, d, 1)  # mj_step1 at p(t) with the casts, then mj_step2
            except mujoco.FatalError as exc:
                log.warning("MuJoCo error in a rollout: %s", exc)
                s.failed = True
                ended.append(i)
                continue
            if light:  # p(t)'s kinematics, for its light readings
                lsites[i] = s.sites
                lxmat[i] = s.xmat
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
        if culled:
            self._rays[culled] = -1.0
            self.culled += len(culled)
        reward = self._read_and_score(ep, act, t, tc, motors, ended)
        if self._tracing:
            for i in act:
                s = slots[i]
                if s.rec is not None:
                    if tl[i]:  # p(0)'s readings came with the reset
                        s.rec["proximity"].append(self._prox[i].copy())
                    self._record_lagged(s, i, motors[i], reward[i], tl[i])
        if not ended:
            return []
        # an episode that ends gets the split order's last, sensing mj_step1 at its new pose
        finish = sorted(set(ended))
        for i in finish:
            s = slots[i]
            if s.failed or s.job is None:
                continue
            self._last_sensing(ep, i, s, ms)
        return self._finish(act, finish)

    def _step_lagged(self: Lockstep, act: list[int]) -> list[tuple[Hashable, RolloutResult]]:
        """The lagged order with the physics of the whole batch in `mujoco.batch.Batch` calls.

        The same C calls on the same states as `_step_lagged_loop` (per robot: `mj_step` with
        sensors on, whose `mj_step1` casts the rays at p(t), then `substeps - 1` steps with
        sensors off), but one Batch call steps every active robot (the library guarantees
        results bit-identical to one MjData per simulation). Each robot's state lives in its
        row of the batch (`mjSTATE_INTEGRATION`); the sensing substep runs with the batch's
        per-simulation `opt.disableflags` set to the sensing copy's. A robot whose last substep
        starts outside a `SafeGrid` safe cell takes that substep on a scratch MjData instead
        (its state copied in and back), so that its contact list, which a Batch does not
        return, is there to test. The wheel commands, motion noise, failure tests and the grid
        test are the loop's Python floats, through flat memoryviews of the state rows and the
        per-simulation warning counters.
        """
        m, ms, ep, slots = self.model, self._sensing, self.episode, self.slots
        b = self._bt
        motors, sl, tl = self._commands(ep, act)
        if self._lamp_table:
            for i in act:
                self._bmocap[i] = self._lamp_table[tl[i]]
        tracing = self._tracing
        cmd = self._cmd
        loop = self._loop
        if loop is None:
            ns, nw = b.nstate, 2 * self._bwarn.shape[1]
            co, qo = self._bctrl_at, self._bqpos_at + ep.qpos_adr
            # per row: slot, offsets of its ctrl, root x and warning numbers in the flat
            # memoryviews of the state rows and warnings, motion-noise gains
            self._loop = loop = ([(i, slots[i], i * ns + co, i * ns + qo, i * nw + 1,
                                   slots[i].gains) for i in act], _ids(act, b.nsim))
        rows_of, ids = loop
        smv, wmv = self._bsmv, self._bwmv
        warn = self._bwarn  # (nsim, warnings, [lastinfo, number])
        ended: list[int] = []
        culled: list[int] = []
        if self._cull is not None:  # nothing within IR range at p(t): no casts (`RayCull`)
            a = np.asarray(act)
            xa = ep.qpos_adr
            culled = a[self._cull.clear_many(self._bqpos[a, xa:xa + 6])].tolist()
        for i, _s, kc, _, _, g in rows_of:  # wheel commands, as `_step_lagged_loop`
            v0, v1 = sl[i]
            if v0 != v0 or v1 != v1:  # NaN network outputs (tanh never gives inf)
                self._fail_row(i)
                v0 = v1 = 0.0  # rint(0 * max_speed)
                ended.append(i)
            if g is not None:  # motor_commands with this step's motion noise, term by term
                gl, gr, gw = g[tl[i]]
                vl = gl * v0
                vr = gr * v1
                mean = (vl + vr) * 0.5
                half = gw * ((vr - vl) * 0.5)
                v0, v1 = mean - half, mean + half
            if tracing:
                cmd[i] = v0, v1
            smv[kc] = v0
            smv[kc + 1] = v1
        more = ep.substeps - 1
        flags = self._bflags
        skip: set[int] = set()  # rows that take no further physics this step
        flags.fill(self._bflag_on)
        if culled:
            flags[culled] = self._bflag_off
        try:
            self._bstep(ids, 1)  # mj_step1 at p(t) with the casts, then mj_step2
        except SimulationError as exc:
            skip.update(self._batch_failed(exc, ended))
        _copyto(self._rays, self._bsensor[:len(sl)])  # the rays of p(t)
        if culled:
            self._rays[culled] = -1.0  # (their sensordata was not computed)
            self.culled += len(culled)
        if self.sense_light:  # and the kinematics its light readings need
            rs, rx = ep.sensors._site_rows, ep.sensors._xmat_rows
            _copyto(self._lsites, self._bsites[:len(sl), rs])
            _copyto(self._lxmat, self._bxmat[:len(sl), rx])
        flags.fill(self._bflag_off)
        if more > 1:
            rows = ids if not skip else _rows([i for i in act if i not in skip])
            try:
                self._bstep(rows, more - 1)
            except SimulationError as exc:
                skip.update(self._batch_failed(exc, ended))
        # the contacts tested below are found at the start of the last substep: where the
        # robot is then decides whether its last substep runs on its own MjData
        grid = self._grid
        cells, gn, gx0, ginv, lo, hi = grid.cells, grid.n, grid.x0, grid.inv, grid.lo, grid.hi
        own: list[int] = []
        for i, s, _, kq, kw, _ in rows_of:
            if skip and i in skip:
                continue
            if wmv[kw + 6] or wmv[kw + 8]:  # p(t) was bad (mjWARN_BADQPOS, BADQVEL): the
                s.failed, s.fail_at = True, tl[i]  # split order found it ending step t - 1
                ended.append(i)
                skip.add(i)
                continue
            if wmv[kw + 10]:  # mjWARN_BADQACC: it ends after this step; like the split order,
                s.failed = True  # its physics and collision test go on until then
                ended.append(i)
            if s.collided:
                continue
            x, y = smv[kq], smv[kq + 1]
            if (lo < x < hi and lo < y < hi  # SafeGrid.safe, inline
                    and cells[int((x - gx0) * ginv) * gn + int((y - gx0) * ginv)] == 1):
                continue
            own.append(i)
        if own or skip:
            out = skip.union(own)
            rows = _rows([i for i in act if i not in out])
        else:
            rows = ids
        if rows is None or len(rows):
            try:
                self._bstep(rows, 1)
            except SimulationError as exc:
                skip.update(self._batch_failed(exc, ended))
            if warn.any():  # (rows that ended have none: they are cleared when they finish)
                for i in (act if rows is None else rows.tolist()):
                    w = warn[i, :, 1]
                    if w[3] or w[4] or w[5]:
                        slots[i].failed = True
                        ended.append(i)
        if own:
            ended += self._own_substep(own)
        t = self._t  # (still this step's t: it advances below)
        tc = self._common_t()
        # the readings of p(t), from the casts of this step's first mj_step1
        reward = self._read_and_score(ep, act, t, tc, motors, ended)
        if self._tracing:
            for i in act:
                s = slots[i]
                if s.rec is not None:
                    if self._lamp_table or self.sense_light:  # the lamps' xpos (a moving
                        self._pull(i, s)  # lamp) and the light sensors' poses after the step
                        mujoco.mj_kinematics(m, s.data)
                    else:  # the pose and odometry are read from qpos; static lamps' xpos
                        s.data.qpos[:] = self._bqpos[i]  # are those of the reset
                    if tl[i]:  # p(0)'s readings came with the reset
                        s.rec["proximity"].append(self._prox[i].copy())
                    self._record_lagged(s, i, motors[i], reward[i], tl[i], kinematics=False)
        if not ended:
            return []
        # an episode that ends gets the split order's last, sensing mj_step1 at its new pose,
        # on its own MjData (which then holds the episode's final state)
        finish = sorted(set(ended))
        for i in finish:
            s = slots[i]
            if s.job is None:
                continue
            self._pull(i, s)
            warn[i] = 0  # the row starts clean when the slot takes its next episode
            if s.failed:
                continue
            self._last_sensing(ep, i, s, ms)
        return self._finish(act, finish)

    def _commands(self: Lockstep, ep: Episode, act: list[int]
                  ) -> tuple[np.ndarray, list[list[float]], list[int]]:
        """The networks' step, then the motor signals (tanh outputs, so Episode.act's clip to
        [-1, 1] is the identity), every row's commanded wheel speeds (two numpy calls, then
        Python floats) and each row's step index (its first mj_step1 senses at p(t))."""
        self._network(act)
        c0 = 1 + self.n_in
        motors = self._S[:, c0:c0 + 2]
        speed = motors * ep.max_speed
        if ep.quantize:
            np.rint(speed, out=speed)
        return motors, speed.tolist(), self._t.tolist()

    def _read_and_score(self: Lockstep, ep: Episode, act: list[int], t: np.ndarray,
                        tc: int | None, motors: np.ndarray, ended: list[int]) -> np.ndarray:
        """The readings of p(t) from this step's casts (into the history the networks read),
        the clocks advanced, the episodes whose deadline it is added to `ended`, and this
        step's reward added to the fitness: the part of a step both physics paths share."""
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
        self._remember(self._hprox, self._prox, t, tc)
        light_reward = None
        if self.sense_light:
            self._read_light(act, t, tc)
            if ep.light_task:  # step t - 1's reward, which needs p(t)'s light readings
                light_reward = step_reward(True, ep.weights, self._mprev, self._light)
                light_reward[t == 0] = 0.0  # (no step before the first)
                self._mprev[:] = motors
        self._t += self._on  # idle slots stay at t = 0
        self._clock += 1
        ended += self._deadline.pop(self._clock, ())
        if light_reward is not None:
            self._fitness += light_reward
            return light_reward
        reward = self._obstacle_reward(motors, self._prox)  # the casts of p(t - 1), see above
        self._fitness += reward
        return reward

    def _read_light(self: Lockstep, act: list[int], t: np.ndarray, tc: int | None) -> None:
        """The light readings of p(t) of the rows `act` from the kinematics of this step's
        first mj_step1 (`_lsites`, `_lxmat`), the lamps where step t - 1 put them (the
        composer reads p(t) after step t - 1's act) and the lines of sight cast on the shared
        static MjData; into the history the networks read, as the proximity readings."""
        ep = self.episode
        ta = t[act]
        lamp = self._lamp_xpos[np.maximum(ta - 1, 0)] if len(self._lamp_xpos) > 1 else \
            np.broadcast_to(self._lamp_xpos, (len(act), *self._lamp_xpos.shape[1:]))
        gain = self._light_gain(act, ta)
        sites = self._lsites[act]
        clear = None
        if self._los_box is not None:  # lines of sight known free: no cast (`_free_box`)
            half, floor = self._los_box
            c = sites[:, ep.sensors._centre_row]
            clear = (np.abs(c[:, 0]) < half) & (np.abs(c[:, 1]) < half) & (c[:, 2] > floor)
        self._light[act] = ep.sensors.light_batch([self._ray_data] * len(act), sites,
                                                  self._lxmat[act], lamp, gain, clear)
        self._remember(self._hlight, self._light, t, tc)

    def _light_after(self: Lockstep, i: int, s: _Slot, tn: int) -> np.ndarray:
        """(8,) light readings of slot `i`'s (`s`) MjData at its current kinematics, with the
        light noise of step index `tn` (an ending episode's last pose, a trace's)."""
        gain = self._light_gain([i], np.array([tn]))
        return self.episode.sensors.light_batch([s.data], s.sites[None], s.xmat[None],
                                                s.lamps[None], gain)[0]

    def _record_lagged(self: Lockstep, s: _Slot, i: int, motors: np.ndarray, reward: float,
                       t: int, kinematics: bool = True) -> None:
        """A trace's step t in the lagged order: with light sensed, its readings after the
        step (and the light task's reward of the step) are computed now on the slot's own
        MjData, at the kinematics of p(t + 1) (the fitness gets them a step later)."""
        if not self.sense_light:
            self._record(s, i, motors, reward, prox=False)
            return
        if kinematics:
            mujoco.mj_kinematics(self.model, s.data)
        light = self._light_after(i, s, t + 1)
        if self.episode.light_task:
            reward = float(step_reward(True, self.episode.weights, motors, light))
        self._record(s, i, motors, reward, prox=False, light=light)

    def _last_sensing(self: Lockstep, ep: Episode, i: int, s: _Slot, ms: mujoco.MjModel
                      ) -> None:
        """An ending episode's last, sensing mj_step1 at its new pose (the split order's),
        on its own MjData: a failure marks the slot, a trace gets the last readings."""
        try:
            mujoco.mj_step1(ms, s.data)
        except mujoco.FatalError as exc:
            log.warning("MuJoCo error in a rollout: %s", exc)
            s.failed = True
            return
        w = s.wmv
        if w[3] or w[4] or w[5]:
            s.failed = True
            return
        if ep.light_task and self.sense_light:  # the last step's reward: p(T)'s light
            light = self._light_after(i, s, int(self._t[i]))
            self._fitness[i] += step_reward(True, ep.weights, self._mprev[i], light)
        if s.rec is not None:
            tn = int(self._t[i])
            _, gain, offset, _ = self._tables[s.job.seed]
            r = s.rays[None]
            last = (ep.ir.readings(r, gain[tn][None], offset[tn][None]) if gain is not None
                    else ep.ir.readings(r))
            s.rec["proximity"].append(last[0])

    def _pull(self: Lockstep, i: int, s: _Slot) -> None:
        """Row `i`'s state into its slot's MjData, warnings cleared (as after its reset)."""
        mujoco.mj_setState(self.model, s.data, self._bstate[i], _INTEGRATION)
        w = s.wmv
        w[3] = w[4] = w[5] = 0

    def _own_substep(self: Lockstep, own: list[int]) -> list[int]:
        """The last substep of the rows `own` on their own MjData, then the collision test on
        its contact list (as the loop does); the state goes back into the batch. Returns the
        rows that end."""
        m, ep, slots, state = self.model, self.episode, self.slots, self._bstate
        obstacle = ep.obstacle_flags
        floor_first = self._floor_first
        term = self.spec.terminate_on_collision
        ended: list[int] = []
        d, w = self._own, self._own_wmv  # one MjData for all: its memory stays in the cache
        for i in own:
            s = slots[i]
            mujoco.mj_setState(m, d, state[i], _INTEGRATION)
            w[3] = w[4] = w[5] = 0
            try:
                mujoco.mj_step(m, d, 1)
            except mujoco.FatalError as exc:
                log.warning("MuJoCo error in a rollout: %s", exc)
                s.failed = True
                ended.append(i)
                continue
            finally:
                mujoco.mj_getState(m, d, state[i], _INTEGRATION)
            if w[3] or w[4] or w[5]:
                s.failed = True
                ended.append(i)
            if not d.ncon:
                continue
            con = d.contact
            # a floor contact has the floor (a plane, the lowest geom type) as geom1
            if floor_first and not any(con.geom1.tolist()):
                continue
            s.collided = any(obstacle[a] or obstacle[b] for a, b in con.geom.tolist())
            if s.collided and term:
                ended.append(i)
        return ended

    def _bstep(self: Lockstep, ids: np.ndarray | None, nstep: int) -> None:
        """`Batch.step(ids, nstep)` without re-validating ids (`_ids` checked them once)."""
        b = self._bt
        if b._b.step(ids, nstep, 0):
            sel = np.arange(b.nsim) if ids is None else ids
            failed = sel[b.status[sel] != 0]
            raise SimulationError(failed, b.error(int(failed[0])), len(sel))

    def _batch_failed(self: Lockstep, exc: SimulationError, ended: list[int]) -> list[int]:
        """The rows where MuJoCo raised in a Batch call: they fail now (their state is the one
        before the call) and end after this step."""
        rows = [int(i) for i in exc.ids]
        for i in rows:
            log.warning("MuJoCo error in a rollout: %s", self._bt.error(i))
            self.slots[i].failed = True
            ended.append(i)
        return rows
