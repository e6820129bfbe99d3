"""The compiled closed loop for any serial arm (numba): sampled-data control, zero-order hold, RK4.

It runs what the readable simulator runs (``edrm.simulation._simulator``), in the same order, for an
electrically driven URDF arm: the plant's derivative from :mod:`edrm.simulation._chain_plant_kernels`, every
built-in controller from :mod:`edrm.simulation._chain_control_kernels`, and the nominal model's terms from
:func:`edrm.simulation._chain_kernels.chain_terms_work` (one recursive pass over the exported chain, with
workspaces made once per run). Two things are shared because the plant and the controller's model have one
geometry: the first RK4 stage takes the true arm's D and C q' + g from the controller's pass at the sample
(:func:`~edrm.simulation._chain_kernels.chain_dynamics_at`: only the bodies' terms are computed again), and one
LU factorisation of J gives both the singularity bound and, without sensors, the controller's solve.

The loop itself (:func:`_closed_loop`) allocates nothing and runs without numba's reference counting, with the
kernels inlined: a call to a kernel passes every array of the model tuple as separate arguments, about 30 ns a
call, which was a fifth of a ``ur5`` run. The four RK4 stages share one call site, so that the plant's pass and
solve are inlined once; the controller's pass (two sites, with and without sensors) stays a call (inlined at
both, the loop takes minutes to compile). The reference model's solution, the path and the measurement
noise are computed before the run (the same arrays as the readable path's); a logged run's metrics are computed
afterwards from its logs, a Monte Carlo trial's on the fly. The robot is data: one compiled loop serves every arm
and every controller.

Status codes are those of the two-link core (``edrm.simulation._kernels.STATUS_*``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from edrm.control._law import NominalView, ReferenceView, lu_factor
from edrm.simulation._chain_control_kernels import (
    builtin_state_row,
    builtin_update,
    builtin_voltages,
    regular_by_bound,
    singular_value_ratio,
)
from edrm.simulation._chain_kernels import WORK_COLUMNS, chain_dynamics_at, chain_terms_near, chain_terms_work
from edrm.simulation._chain_plant_kernels import add_joint_disturbances, derivative_from_terms, motor_constants
from edrm.simulation._kernels import (
    CURRENT_LIMIT_TOLERANCE,
    MAX_ABS_U,
    MAX_PATH,
    MAX_TASK,
    N_METRIC_SUMS,
    SAMPLES,
    SATURATED,
    STATUS_NONFINITE_STATE,
    STATUS_NONFINITE_VOLTAGE,
    STATUS_OK,
    STATUS_RUNAWAY,
    STATUS_SINGULAR,
    SUM_PATH_SQ,
    SUM_TASK_SQ,
    SUM_U_SQ,
    TOTAL_VARIATION,
)
from edrm.simulation._law_cache import cache_under

#: The metric accumulators of a run (``sums``): the two-link core's nine, then the orientation error's.
SUM_ANGLE_SQ, MAX_ANGLE = N_METRIC_SUMS, N_METRIC_SUMS + 1
N_CHAIN_SUMS = N_METRIC_SUMS + 2
#: The inner loop's answer when the singularity bound cannot decide (never a run's status).
_STATUS_UNDECIDED = -1


@njit(cache=True, inline="always", error_model="numpy")
def _half_angle_quaternion(x, y, z):
    """The unit quaternion ``(w, v)`` of the rotation vector ``(x, y, z)`` (rad): ``cos(theta/2), sin(theta/2) a``."""
    theta = math.sqrt(x * x + y * y + z * z)
    if theta < 1e-4:  # sin(theta / 2) / theta by its series (error below 1e-20)
        t2 = theta * theta
        scale = 0.5 - t2 / 48.0 + t2 * t2 / 3840.0
    else:
        scale = math.sin(0.5 * theta) / theta
    return math.cos(0.5 * theta), scale * x, scale * y, scale * z


@njit(cache=True, inline="always", error_model="numpy")
def orientation_error_angle(h, hd):
    """The angle (rad, in [0, pi]) of ``R_d^T R`` for the pose coordinates ``h[3:6]``, ``hd[3:6]``.

    ``R = R_ref exp(phi)`` and ``R_d = R_ref exp(phi_d)``, so ``R_d^T R = exp(phi_d)^T exp(phi)`` (``R_ref``
    cancels): the angle of the quaternion ``conj(q_d) q`` is ``2 atan2(|vector part|, |scalar part|)``
    (``edrm.analysis.orientation_error_angles`` computes the same from rotation matrices).
    """
    aw, ax, ay, az = _half_angle_quaternion(h[3], h[4], h[5])
    dw, dx, dy, dz = _half_angle_quaternion(hd[3], hd[4], hd[5])
    # conj(d) a = (dw aw + d . a, dw a - aw d - d x a)
    w = dw * aw + dx * ax + dy * ay + dz * az
    vx = dw * ax - aw * dx - (dy * az - dz * ay)
    vy = dw * ay - aw * dy - (dz * ax - dx * az)
    vz = dw * az - aw * dz - (dx * ay - dy * ax)
    return 2.0 * math.atan2(math.sqrt(vx * vx + vy * vy + vz * vz), abs(w))


def make_chain_core(voltage_law, update_law, state_row, *, identity, nrt=False):  # type: ignore[no-untyped-def]
    """The compiled closed loop with one controller law in it: returns its ``run_chain`` (a numba dispatcher).

    ``voltage_law(gains, t, view, reference, law_state, out)`` writes the voltages of a sample into ``out``;
    ``update_law(gains, t, period, view, reference, law_state, asked, applied, limited)`` advances the law's
    state over the period (in place), ``state_row(gains, law_state, row)`` copies it into its log row. ``view`` is an
    ``edrm.control.NominalView`` and ``reference`` an ``edrm.control.ReferenceView``; ``gains`` and
    ``law_state`` are whatever the caller packs (a tuple of numbers and arrays). The loop is cached on disk
    under ``identity`` (numba's default key would hold the laws' process-local identities, so it would never
    be found again); ``nrt``: numba's reference counting, for a law that allocates.
    """

    @njit(error_model="numpy", _nrt=nrt, fastmath={"contract"})
    def closed_loop(  # type: ignore[no-untyped-def]
        plant_side, nominal_side, gains, law_state, sensor, reference, path, reference_gains, period, substeps,
        limit, max_speed, threshold, orientation_scale, delay, logging, log_x, log_h, log_u, log_z, sums, final, x,
        constants, nominal_constants, scratch, first, decided,
    ):  # fmt: skip
        """The loop of ``run_chain`` over the arrays it made (``scratch``: the work arrays, in its order).

        From sample ``first`` on; at sample ``decided`` the Jacobian is known to be regular. Returns ``(status,
        k)``; ``_STATUS_UNDECIDED`` at sample k when the singularity bound cannot decide there (``scaled`` holds
        the scaled J): the caller runs the SVD and calls again from k. Up to that point the sample has changed
        nothing that it does not compute again (the state, the law's state, the voltages and the sums are
        changed later).
        """
        (
            u, held, delayed, d_hat, bias_hat, h, h_true, jac, jdqd, velocity, scaled, factored, pivots,
            q_measured, qd_measured, scratch_d, scratch_bias, rhs, acc, work_plant, work_nominal, work_measured,
            ks, stage, previous, asked, applied, vd, hd, hdv, hdd,
        ) = scratch  # fmt: skip
        plant, plant_motors, friction, load_kind, load = plant_side
        nominal, _, nominal_friction, nominal_load_kind, nominal_load = nominal_side
        sensing, resolution, noise = sensor
        a0, a1 = reference_gains
        n = plant_motors.shape[1]
        m = reference.shape[1] // 2
        samples = reference.shape[0]
        size = x.size
        inductive = size == 3 * n
        positions = min(m, 3)
        step = period / substeps
        view = NominalView(
            q_measured, qd_measured, h, velocity, jac, jdqd, d_hat, bias_hat, nominal_constants[0],
            nominal_constants[8], nominal_constants[9], factored, pivots,
        )  # fmt: skip
        target = ReferenceView(vd, hd, hdv, hdd)
        for k in range(first, samples):
            t = k * period
            # -- the state checks of the readable path's state_failure, in its order, at the true state
            for i in range(size):
                if not np.isfinite(x[i]):
                    return _stop(STATUS_NONFINITE_STATE, k, x, final, sums)
            for j in range(n):
                if abs(x[n + j]) > max_speed:
                    return _stop(STATUS_RUNAWAY, k, x, final, sums)
            q = x[:n]
            qd = x[n : 2 * n]
            chain_terms_work(nominal, q, qd, True, d_hat, bias_hat, h, jac, jdqd, work_nominal)
            frobenius_sq = 0.0
            for i in range(m):
                h_true[i] = h[i]
                factor = orientation_scale if i >= 3 else 1.0
                for j in range(n):
                    scaled[i, j] = jac[i, j] * factor
                    frobenius_sq += scaled[i, j] * scaled[i, j]
                    factored[i, j] = jac[i, j]
            # as the readable path's state_failure: sigma_min / sigma_max < threshold stops the run. One
            # factorisation of J serves the test and (without sensors) the law's solves: the orientation rows of
            # the scaled J are J's times orientation_scale, so |det scaled| = |det J| orientation_scale^3.
            det = lu_factor(factored, pivots)
            scaled_det = det * orientation_scale**3 if m == 6 else det
            if k != decided and not regular_by_bound(scaled_det, frobenius_sq, m, threshold):
                return _STATUS_UNDECIDED, k
            # -- what the controller sees
            for j in range(n):
                q_measured[j] = q[j]
                qd_measured[j] = qd[j]
            if sensing:  # quantised, noisy joint measurements (as SimulationOptions documents)
                for j in range(n):
                    if resolution > 0.0:
                        q_measured[j] = resolution * np.floor(q_measured[j] / resolution + 0.5)
                    q_measured[j] = q_measured[j] + noise[k, j]
                    qd_measured[j] = qd_measured[j] + noise[k, n + j]
                chain_terms_work(nominal, q_measured, qd_measured, True, d_hat, bias_hat, h, jac, jdqd, work_measured)
                for i in range(m):
                    for j in range(n):
                        factored[i, j] = jac[i, j]
                det = lu_factor(factored, pivots)
            add_joint_disturbances(bias_hat, qd_measured, t, nominal_friction, nominal_load_kind, nominal_load)
            for i in range(m):
                value = 0.0
                for j in range(n):
                    value += jac[i, j] * qd_measured[j]
                velocity[i] = value
                vd[i] = path[k, i]
                hd[i] = reference[k, i]
                hdv[i] = reference[k, m + i]
                hdd[i] = a0[i] * (vd[i] - hd[i]) - a1[i] * hdv[i]  # eq. 16
            if det == 0.0:  # a zero pivot: J is singular
                return _stop(STATUS_SINGULAR, k, x, final, sums)
            # -- the controller's law
            voltage_law(gains, t, view, target, law_state, u)
            limited = False
            at_current_limit = False
            for j in range(n):
                asked[j] = u[j]
                u[j] = min(max(u[j], -limit), limit)
                applied[j] = u[j]  # what the controller learns the drive applied
                current_limit = plant_motors[7, j]
                if current_limit < np.inf:
                    back_emf = plant_motors[3, j] * x[n + j] / plant_motors[6, j]
                    if inductive:  # the plant holds the current; the controller learns the holding voltage
                        current = x[2 * n + j]
                        hit = abs(current) >= current_limit * (1.0 - CURRENT_LIMIT_TOLERANCE)
                        holding = plant_motors[0, j] * current + back_emf
                        if hit and (u[j] - holding) * current > 0.0:
                            applied[j] = holding
                    else:  # L = 0: u within Kb q'/r +- R i_max, at the true joint speed
                        bound = plant_motors[0, j] * current_limit
                        u[j] = min(max(u[j], back_emf - bound), back_emf + bound)
                        applied[j] = u[j]
                        hit = abs(u[j] - back_emf) >= bound * (1.0 - CURRENT_LIMIT_TOLERANCE)
                    at_current_limit = at_current_limit or hit
                limited = limited or applied[j] != asked[j]
            for j in range(n):
                if not np.isfinite(u[j]):
                    return _stop(STATUS_NONFINITE_VOLTAGE, k, x, final, sums)
            if delay:
                for j in range(n):
                    u[j], delayed[j] = delayed[j], u[j]
            if logging:
                for i in range(size):
                    log_x[k, i] = x[i]
                for i in range(m):
                    log_h[k, i] = h_true[i]
                state_row(gains, law_state, log_z[k])
                for j in range(n):
                    log_u[k, j] = u[j]
            if not logging:  # the metrics, on the fly (a logged run's come from its time series)
                task_sq = 0.0
                path_sq = 0.0
                for i in range(positions):
                    e = h_true[i] - reference[k, i]
                    task_sq += e * e
                    e = h_true[i] - path[k, i]
                    path_sq += e * e
                sums[SUM_TASK_SQ] += task_sq
                sums[MAX_TASK] = max(sums[MAX_TASK], task_sq)
                sums[SUM_PATH_SQ] += path_sq
                sums[MAX_PATH] = max(sums[MAX_PATH], path_sq)
                if m == 6:
                    angle = orientation_error_angle(h_true, reference[k, :m])
                    sums[SUM_ANGLE_SQ] += angle * angle
                    sums[MAX_ANGLE] = max(sums[MAX_ANGLE], angle * angle)
                at_limit = False
                for j in range(n):
                    sums[MAX_ABS_U] = max(sums[MAX_ABS_U], abs(u[j]))
                    sums[SUM_U_SQ] += u[j] * u[j]
                    if k > 0:
                        sums[TOTAL_VARIATION] += abs(u[j] - previous[j])
                    previous[j] = u[j]
                    at_limit = at_limit or abs(u[j]) >= limit  # clipped voltages equal the limit (inf: no limit)
                if at_limit or at_current_limit:
                    sums[SATURATED] += 1.0
                sums[SAMPLES] += 1.0
            if k == samples - 1:
                break
            update_law(gains, t, period, view, target, law_state, asked, applied, limited)
            # -- the plant over the period, the voltages held
            for j in range(n):
                held[j] = u[j]
            for sub in range(substeps):
                start = t + sub * step
                # one call site for the four stages: the pass and the solve are inlined here once
                for st in range(4):
                    if st == 0:
                        for i in range(size):
                            stage[i] = x[i]
                    else:
                        factor = step if st == 3 else 0.5 * step
                        for i in range(size):
                            stage[i] = x[i] + factor * ks[st - 1, i]
                    if st == 0 and sub == 0:  # at the sample: from the controller's pass (same geometry and state)
                        chain_dynamics_at(plant, work_nominal, scratch_d, scratch_bias, work_plant)
                    else:
                        chain_terms_near(
                            plant, stage[:n], stage[n : 2 * n], work_nominal, scratch_d, scratch_bias, work_plant
                        )
                    offset = 0.0 if st == 0 else (step if st == 3 else 0.5 * step)
                    derivative_from_terms(
                        constants, inductive, start + offset, stage, held, ks[st], scratch_d, scratch_bias, rhs,
                        acc, friction, load_kind, load,
                    )  # fmt: skip
                for i in range(size):
                    x[i] = x[i] + (step / 6.0) * (ks[0, i] + 2.0 * (ks[1, i] + ks[2, i]) + ks[3, i])
                if inductive:  # a drive's current limit (ElectricallyDrivenArm.limit_currents; inf: none)
                    for j in range(n):
                        x[2 * n + j] = min(max(x[2 * n + j], -plant_motors[7, j]), plant_motors[7, j])
        return _stop(STATUS_OK, samples, x, final, sums)

    @njit(error_model="numpy", _nrt=True)
    def run_chain(  # type: ignore[no-untyped-def]
        plant_side, nominal_side, gains, law_state, sensor, reference, path, reference_gains, period, substeps,
        limit, max_speed, threshold, orientation_scale, delay, x0, logging, log_x, log_h, log_u, log_z, sums,
        final,
    ):  # fmt: skip
        """One closed-loop run; returns ``(status, samples done)``, with the metrics' sums and the last state.

        Parameters
        ----------
        plant_side, nominal_side : tuple
            ``(ChainModel, motors (8, n), friction (3, n), load kind, load parameters)`` of the true arm and of
            the controller's model (same geometry; masses, motors, friction and load may differ; the nominal
            model's L is not used: it is quasi-static). See
            :func:`~edrm.simulation._chain_plant_kernels.derivative_from_terms`.
        gains, law_state : tuple
            The law's packed parameters and its state (changed in place), as the law reads them.
        sensor : tuple
            ``(on, encoder resolution (rad, 0: none), noise (N + 1, 2 n))``: with ``on`` the controller sees
            ``q`` rounded to the resolution plus ``noise[k, :n]`` and ``q'`` plus ``noise[k, n:]``.
        reference : numpy.ndarray, shape (N + 1, 2 m)
            ``[hd, hd']`` at the control instants (the reference model's exact solution).
        path : numpy.ndarray, shape (N + 1, m)
            ``Vd`` at the control instants.
        reference_gains : tuple of two numpy.ndarray, shape (m,)
            The reference model's ``a0`` (1/s^2) and ``a1`` (1/s), for ``hd''`` (eq. 16).
        period : float
            s. ``substeps``: RK4 steps per period.
        limit : float
            Voltage limit, V (inf for none). ``max_speed`` rad/s; ``threshold``: the singularity stop.
        orientation_scale : float
            Length (m) the orientation rows of J are multiplied by for the singularity test (1 for position
            tasks).
        delay : bool
            Voltages applied one sample after they are computed.
        x0 : numpy.ndarray, shape (state_size,)
        logging : bool
            Fill the logs; otherwise (a Monte Carlo trial, which keeps only its metrics) accumulate the metrics
            instead, and the logs may be empty.
        log_x, log_h, log_u, log_z : numpy.ndarray
            Logs, shapes (N + 1, state_size), (N + 1, m), (N + 1, n), (N + 1, controller states).
        sums : numpy.ndarray, shape (N_CHAIN_SUMS,)
            Out, without ``logging`` (zeros with it): the metrics accumulated over the samples done
            (``edrm.analysis.compute_metrics``' definitions): the position part of the task error (the first
            min(m, 3) coordinates), the path error, the voltages, and for a pose task the orientation error
            angle; the maxima of the errors are kept squared until the run ends, then their square roots are
            taken (also after a failure).
        final : numpy.ndarray, shape (state_size,)
            Out: the state the run stopped at (a failure's), or the last sample's.
        """
        plant_motors, nominal_motors = plant_side[1], nominal_side[1]
        n = plant_motors.shape[1]
        m = reference.shape[1] // 2
        size = x0.size
        x = x0.copy()
        for i in range(N_CHAIN_SUMS):
            sums[i] = 0.0
        constants = motor_constants(plant_motors)
        nominal_constants = motor_constants(nominal_motors)
        scratch = (
            np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, n)), np.zeros(n), np.zeros(m), np.zeros(m),
            np.zeros((m, n)), np.zeros(m), np.zeros(m), np.zeros((m, n)), np.zeros((m, n)), np.zeros(m),
            np.zeros(n), np.zeros(n), np.zeros((n, n)), np.zeros(n), np.zeros(n), np.zeros(n),
            np.empty((n, WORK_COLUMNS)), np.empty((n, WORK_COLUMNS)), np.empty((n, WORK_COLUMNS)),
            np.zeros((4, size)), np.zeros(size), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(m),
            np.zeros(m), np.zeros(m), np.zeros(m),
        )  # fmt: skip
        # typed, not literal: a literal 0 and -1 would make numba compile the whole loop a second time for them
        first, decided = np.int64(0), np.int64(-1)
        while True:
            status, done = closed_loop(
                plant_side, nominal_side, gains, law_state, sensor, reference, path, reference_gains, period,
                substeps, limit, max_speed, threshold, orientation_scale, delay, logging, log_x, log_h, log_u,
                log_z, sums, final, x, constants, nominal_constants, scratch, first, decided,
            )  # fmt: skip
            if status != _STATUS_UNDECIDED:
                return status, done
            # the bound could not tell at sample `done`: an SVD decides (it allocates, so it runs here, outside
            # the loop), and the loop goes on from that sample, which it starts again (nothing of it was kept)
            if singular_value_ratio(scratch[10]) < threshold:
                return _stop(STATUS_SINGULAR, done, x, final, sums)
            first, decided = done, done

    cache_under(closed_loop, identity)
    cache_under(run_chain, identity)
    return run_chain


@njit(cache=True, inline="always", error_model="numpy")
def _stop(status, done, x, final, sums):
    """End a run: the state it stopped at into ``final``, the square roots of the squared maxima."""
    for i in range(x.size):
        final[i] = x[i]
    sums[MAX_TASK] = math.sqrt(sums[MAX_TASK])
    sums[MAX_PATH] = math.sqrt(sums[MAX_PATH])
    sums[MAX_ANGLE] = math.sqrt(sums[MAX_ANGLE])
    return status, done


#: The built-in controllers' core (every kind of ``edrm.control``'s registry that runs compiled).
run_chain = make_chain_core(builtin_voltages, builtin_update, builtin_state_row, identity="edrm.builtin-controllers")
