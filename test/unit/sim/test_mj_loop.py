"""The compiled step loop (sim/mj_loop.py): the same sensor rows and MuJoCo state as the Python
loop, with vibration forces and external wrenches; the fallback when it cannot be built."""

import numpy as np
import pytest

import mujoco

from smach_recovery.sim import SimConfig, Simulator, mj_loop
from smach_recovery.sim.mj_engine import MjEngine


def _state(eng):
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    out = np.empty(mujoco.mj_stateSize(eng.model, spec))
    mujoco.mj_getState(eng.model, eng.data, out, spec)
    return out


def _drive(eng, seed):
    """A few control periods with ramps, vibration and a push on the gripper; the sensor rows."""
    rng = np.random.default_rng(seed)
    K = 5
    c0 = eng.ctrl.copy()
    rows = []
    eng.compensate_payload(2.0)
    for period in range(6):
        c1 = c0.copy()
        c1[eng.arm_act] += rng.normal(0, 0.004, len(eng.arm_act))
        c1[eng.finger_act] -= 0.002
        for k0, n in ((0, 2), (2, 3)):                     # a period split over two calls
            force = rng.normal(0, 0.5, (n, 6)) if period % 2 else None
            push = [(eng.body_id["gripper"], rng.normal(0, 3.0, (n, 6)))] if period >= 3 else None
            rows.append(eng.step(n, c0, c1, k0, K, xfrc=push, arm_force=force).copy())
        c0 = c1
    return np.vstack(rows)


def test_the_compiled_loop_gives_the_python_loops_numbers():
    if mj_loop.load() is None:
        pytest.fail(f"the C step loop should build on this machine: {mj_loop.status()}")
    cfg = SimConfig(engine="mujoco", physics_dt=0.002)
    fast, slow = MjEngine(cfg, use_c=True), MjEngine(cfg, use_c=False)
    assert fast._c_loop is not None and slow._c_loop is None
    a, b = _drive(fast, 3), _drive(slow, 3)
    assert a.shape == (30, fast.n_sensor)
    assert np.array_equal(a, b)                                # bit for bit
    assert np.array_equal(_state(fast), _state(slow))
    assert np.array_equal(fast.ctrl, slow.ctrl)
    assert not fast.data.xfrc_applied.any()                    # the pushes are taken off again
    assert fast.data.qfrc_applied[fast.arm_dadr[2]] == 2.0     # the payload feed-forward stays


def test_a_bad_output_array_is_refused_by_name():
    eng = MjEngine(SimConfig(engine="mujoco"), use_c=True)
    if eng._c_loop is None:
        pytest.fail(f"the C step loop should build on this machine: {mj_loop.status()}")
    with pytest.raises(ValueError, match="C-contiguous float64"):
        eng.step(3, eng.ctrl, eng.ctrl, 0, 10, out=np.empty((eng.n_sensor, 3)).T)


def test_without_the_loop_the_engine_steps_in_python(monkeypatch):
    monkeypatch.setattr(mj_loop, "_STATE", {"fn": None, "tried": False, "why": ""})
    monkeypatch.setenv("SMACH_RECOVERY_NO_C", "1")
    assert mj_loop.load() is None
    assert "SMACH_RECOVERY_NO_C" in mj_loop.status()
    eng = MjEngine(SimConfig(engine="mujoco"))
    assert eng._c_loop is None
    assert eng.step(4, eng.ctrl, eng.ctrl, 0, 10).shape == (4, eng.n_sensor)


def test_a_failed_build_falls_back_with_the_reason(monkeypatch, tmp_path):
    monkeypatch.setattr(mj_loop, "_STATE", {"fn": None, "tried": False, "why": ""})
    monkeypatch.delenv("SMACH_RECOVERY_NO_C", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    monkeypatch.setattr(mj_loop, "C_SOURCE", mj_loop.C_SOURCE + "\nthis is not C;\n")
    assert mj_loop.load() is None
    assert "compiling the C step loop failed" in mj_loop.status()
    assert not list(tmp_path.rglob("*.so"))                    # nothing half-written is left


# ---------------------------------------------------------------- the compiled control period
def _python_periods(sim):
    """``sim`` made to run its control periods' arm law and contact sort in Python."""
    sim._arm_c = None
    sim._contacts_c = None
    return sim


def _pick_and_place(sim):
    return _pick_and_place_named(sim, "tea_box")


def _pick_and_place_named(sim, name):
    """A grasp, a lift with a squish-free carry, a pause, a hold and a release: every batch."""
    from sim_scenarios import above, grasp_pose, move_over_box_and_release, pick
    from smach_recovery.sim import SimRobot
    robot = SimRobot(sim, keep_batches=True)
    pick(robot, name)
    sim.arm.pause(sim.time, 0.15)                   # the squish reaction's hold, then on
    robot.execute_trajectory([0.6], [above(sim.endpoint_pose(), 0.03)])
    move_over_box_and_release(robot)
    robot.execute_trajectory([0.5], [above(grasp_pose(sim, name), 0.2)])
    return robot.recorded()


def test_the_compiled_control_period_gives_the_python_numbers():
    """Arm set-point filter, impedance set-points and contact sort in C: every stream of a
    pick-and-place bit for bit as in Python, and the same world."""
    from sim_scenarios import sim_with_object
    fast, _ = sim_with_object("tea_box", seed=5)
    slow, _ = sim_with_object("tea_box", seed=5)
    if fast._arm_c is None or fast._contacts_c is None:
        pytest.fail(f"the compiled control period should be in use on this machine: {mj_loop.status()}")
    _python_periods(slow)
    a, b = _pick_and_place(fast), _pick_and_place(slow)
    assert a.gripper_gripping.any() and a.gripper_force.max() > 5.0        # the grasp happened
    for name, arr in a.arrays().items():
        assert np.array_equal(arr, b.arrays()[name]), name
    assert np.array_equal(_state(fast.engine), _state(slow.engine))
    assert fast.world_summary() == slow.world_summary()


def test_the_compiled_arm_law_matches_python_on_random_states():
    """``smr_arm_period`` against CartesianArm.step_setpoint + MjEngine.arm_ctrl, on random
    references and set-points (saturating and not, a still set-point, hold and trajectory
    references, near-equal and distant slerp ends), bit for bit."""
    from smach_recovery.sim.arm import Trajectory
    rng = np.random.default_rng(7)
    sim = Simulator(SimConfig(seed=0))
    if sim._arm_c is None:
        pytest.fail(f"the compiled control law should be in use on this machine: {mj_loop.status()}")
    ref = Simulator(SimConfig(seed=0))
    _python_periods(ref)

    def unit(q):
        return (np.asarray(q) / np.linalg.norm(q)).tolist()

    for trial in range(300):
        home = np.array(sim.cfg.arm.home_pose, dtype=float)
        pc = (home[:3] + rng.normal(0, 0.05, 3)).tolist()
        qc = unit(home[3:] + rng.normal(0, 0.3 if trial % 3 else 1e-9, 4))
        scale = 10.0 if trial % 4 == 0 else 0.1          # every 4th: beyond the saturations
        vc, wc = rng.normal(0, scale, 3).tolist(), rng.normal(0, scale, 3).tolist()
        if trial % 5 == 0:
            vc, wc = [0.0] * 3, [0.0] * 3
        prev = rng.normal(0, 1.0, 8)
        last = None if trial % 7 == 0 else tuple(rng.normal(0, 1.0, 6).tolist())
        t = 10.0 + rng.uniform(0, 3)
        if trial % 2:
            p0 = np.concatenate([pc, qc])
            goal = np.concatenate([home[:3] + rng.normal(0, 0.1, 3),
                                   unit(np.asarray(qc) + rng.normal(0, 1e-3 if trial % 6 == 1 else 0.5, 4))])
            traj = Trajectory(9.5 + rng.uniform(0, 1), p0, np.array([rng.uniform(0.2, 2.5)]), goal[None])
        else:
            traj = None
        for s in (sim, ref):
            s.arm._pc, s.arm._qc, s.arm._vc, s.arm._wc = list(pc), list(qc), list(vc), list(wc)
            s.arm.trajectory = traj
            s.arm._hold = (list(pc), list(qc), [0.0] * 3, [0.0] * 3)
            s.arm.paused_until = t + 0.5 if trial % 9 == 0 else -np.inf        # a squish pause
            s.arm._pause_hold = (list(pc), list(qc), [0.0] * 3, [0.0] * 3)
            s.engine._last_rates = last
            s._c_to = prev.copy()
        got, want = sim._arm_setpoints(t), ref._arm_setpoints(t)
        assert np.array_equal(got, want), trial
        for attr in ("_pc", "_qc", "_vc", "_wc"):
            assert getattr(sim.arm, attr) == getattr(ref.arm, attr), (trial, attr)
        assert sim.engine._last_rates == ref.engine._last_rates, trial


# ---------------------------------------------------------------- the compiled read-out helpers
def test_the_compiled_interpolation_gives_numpys_numbers():
    from smach_recovery.sim.streams import interp_index, interp_rows
    interp = mj_loop.function("smr_interp")
    if interp is None:
        pytest.fail(f"the compiled read-out helpers should be in use on this machine: {mj_loop.status()}")
    rng = np.random.default_rng(3)
    for trial in range(50):
        n, cols = int(rng.integers(2, 60)), int(rng.integers(1, 40))
        table = rng.normal(0, 10.0 ** rng.integers(-3, 3), (n, cols))
        t0, dt = float(rng.uniform(0, 100)), 0.001 * (1 + trial % 2)
        # stamps inside, on the rows, on the round-off edge and outside the table's span
        ts = np.sort(np.concatenate([t0 + rng.uniform(-0.01, n * dt + 0.01, 20), t0 + dt * np.arange(n),
                                     t0 + dt * np.arange(n) - 1e-12]))
        out = np.empty((len(ts), cols))
        interp(table.ctypes.data, n, cols, ts.ctypes.data, len(ts), t0, dt, out.ctypes.data)
        i, f = interp_index(ts, t0, dt, n)
        assert np.array_equal(out, interp_rows(table, i, f)), trial


def test_the_compiled_first_order_filter_gives_scipys_numbers():
    from scipy.signal import lfilter
    filt = mj_loop.function("smr_lfilter1")
    if filt is None:
        pytest.fail(f"the compiled read-out helpers should be in use on this machine: {mj_loop.status()}")
    rng = np.random.default_rng(4)
    for b, a in (([0.3, -0.3], [1.0, -0.3]), ([0.05], [1.0, -0.95]), ([0.9, 0.1], [1.0, 0.2])):
        x = rng.normal(0, 5.0, (37, 6))
        zi = rng.normal(0, 1.0, (1, 6))
        want, zf = lfilter(b, a, x, axis=0, zi=zi)
        z, got = zi.copy(), np.empty_like(x)
        b1 = b[1] if len(b) > 1 else 0.0
        filt(x.ctypes.data, len(x), 6, b[0], b1, a[1], z.ctypes.data, got.ctypes.data)
        assert np.array_equal(got, want) and np.array_equal(z, zf), (b, a)


def test_the_compiled_read_outs_give_the_python_streams():
    """Records, interpolation and both low-passes in C: every stream of a pick-and-place as with
    the numpy / scipy paths, bit for bit."""
    from sim_scenarios import sim_with_object
    fast, _ = sim_with_object("juice_bottle", seed=8)
    slow, _ = sim_with_object("juice_bottle", seed=8)
    if None in (fast._rows_c, fast._interp_c, fast.dynamic._c_filter, fast.endpoint_model._c_filter):
        pytest.fail(f"the compiled read-outs should be in use on this machine: {mj_loop.status()}")
    slow._rows_c = slow._interp_c = slow.dynamic._c_filter = slow.endpoint_model._c_filter = None
    _python_periods(slow)
    a, b = _pick_and_place_named(fast, "juice_bottle"), _pick_and_place_named(slow, "juice_bottle")
    assert a.gripper_gripping.any()
    for name, arr in a.arrays().items():
        assert np.array_equal(arr, b.arrays()[name]), name
