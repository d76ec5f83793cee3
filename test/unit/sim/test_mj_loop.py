"""The compiled step loop (sim/mj_loop.py): the same sensor rows and MuJoCo state as the Python
loop, with vibration forces and external wrenches; the fallback when it cannot be built."""

import numpy as np
import pytest

import mujoco

from smach_recovery.sim import SimConfig, mj_loop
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
