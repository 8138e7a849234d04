"""snake_avoid.Simulator (the pyo3 binding of the Rust core): validation, errors, shapes,
determinism, physics invariants and the type stub."""

from __future__ import annotations

import math
import pickle
from pathlib import Path

import numpy as np
import pytest
from helpers import SIM_ARRAYS, assert_identical, run_python, sim_snapshot, simulator_digest, simulator_run

import snake_avoid
from snake_avoid import InfeasibleSwitchError, InvalidParameterError, NumericalError, Simulator

# ----------------------------------------------------------------------------- exceptions


def test_exception_hierarchy() -> None:
    assert issubclass(InvalidParameterError, ValueError)
    assert issubclass(InfeasibleSwitchError, InvalidParameterError)
    assert issubclass(NumericalError, ArithmeticError)
    assert not issubclass(NumericalError, ValueError)
    assert snake_avoid._core.InvalidParameterError is InvalidParameterError


def test_exceptions_are_importable_and_picklable() -> None:
    """Exceptions cross process boundaries (AsyncVectorEnv, SubprocVecEnv send them through
    pipes), so their classes must be found again by module and name."""
    modules = {exc.__name__: exc.__module__ for exc in (InvalidParameterError, InfeasibleSwitchError, NumericalError)}
    assert set(modules.values()) == {"snake_avoid._core"}, modules
    for exc in (InvalidParameterError, InfeasibleSwitchError, NumericalError):
        err = pickle.loads(pickle.dumps(exc("invalid x = 1: allowed [0, 1)")))
        assert type(err) is exc and str(err) == "invalid x = 1: allowed [0, 1)"


# ----------------------------------------------------------------------------- constructor

BAD_CONSTRUCTOR = [
    ("n", 1),
    ("n", 0),
    ("n", 300),
    ("n", -5),
    ("l", 0.0),
    ("l", -1.0),
    ("l", math.nan),
    ("l", 1e3),
    ("m", math.nan),
    ("m", 0.0),
    ("m", -2.0),
    ("c_t", -1.0),
    ("c_t", math.inf),
    ("c_r", -1.0),
    ("half_width", 0.6),  # > l = 0.5
    ("half_width", -0.1),
    ("alpha", 0.0),
    ("beta", -1.0),
    ("vartheta", 0.0),
    ("xi", math.inf),
    ("speed", 0.0),
    ("speed", -1.0),
    ("speed", math.nan),
    ("torque_limit", 0.0),
    ("torque_limit", -3.0),
    ("min_singular_value", -0.1),
    ("min_singular_value", 2.0),
    ("dt", 0.0),
    ("dt", 1.0),
    ("dt", -1e-3),
    ("dt", math.nan),
    ("w", 0.0),
    ("w", 2.0),
    ("w", -0.5),
    ("w", math.nan),
    ("L", 0.01),
    ("L", 0.0),
    ("L", 1e4),
    ("phase", math.inf),
    ("phase", math.nan),
    ("head", (math.nan, 0.0)),
    ("head", (0.0, math.inf)),
]


@pytest.mark.parametrize(("name", "value"), BAD_CONSTRUCTOR, ids=[f"{n}={v}" for n, v in BAD_CONSTRUCTOR])
def test_constructor_rejects_bad_value(name: str, value: object) -> None:
    with pytest.raises(InvalidParameterError) as info:
        Simulator(**{name: value})
    assert isinstance(info.value, ValueError)
    assert f"invalid {name} =" in str(info.value), str(info.value)
    assert "allowed" in str(info.value)


def test_half_width_limit_follows_l() -> None:
    Simulator(l=0.8, half_width=0.6)  # fine: half_width <= l
    with pytest.raises(InvalidParameterError, match="half_width"):
        Simulator(l=0.3, half_width=0.35)


def test_constructor_is_keyword_only_and_rejects_unknown() -> None:
    with pytest.raises(TypeError):
        Simulator(10)  # type: ignore[misc]
    with pytest.raises(TypeError):
        Simulator(bogus=1.0)  # type: ignore[call-arg]


def test_constructor_defaults() -> None:
    sim = Simulator()
    assert sim.n == 10
    assert sim.dt == 5e-3
    assert sim.time == 0.0 and sim.eta == 0.0
    assert sim.gait == (math.pi / 4, 2.5, 0.0)
    assert sim.pending_switch is None
    assert sim.nu[0] == 0.5  # the reference speed
    np.testing.assert_allclose(sim.wheel_positions[0], [0.0, 0.0], atol=1e-12)  # head wheel at `head`
    shifted = Simulator(head=(2.0, -3.0))
    np.testing.assert_allclose(shifted.wheel_positions - sim.wheel_positions, np.tile([2.0, -3.0], (10, 1)), atol=1e-12)


# ----------------------------------------------------------------------------- switches

BAD_SWITCH = [
    ({"w": 0.0, "L": 2.5}, "invalid w ="),
    ({"w": 2.0, "L": 2.5}, "invalid w ="),
    ({"w": -0.3, "L": 2.5}, "invalid w ="),
    ({"w": math.nan, "L": 2.5}, "invalid w ="),
    ({"w": 0.5, "L": 0.01}, "invalid L ="),
    ({"w": 0.5, "L": math.inf}, "invalid L ="),
    ({"w": 0.5, "L": 2.5, "at_eta": math.nan}, "invalid at_eta ="),
    ({"w": 0.5, "L": 2.5, "rule": "x"}, "invalid rule ="),
    ({"w": 0.5, "L": 2.5, "infeasible": "x"}, "invalid infeasible ="),
]


@pytest.mark.parametrize(
    ("kwargs", "message"), BAD_SWITCH, ids=[",".join(f"{k}={v}" for k, v in kw.items()) for kw, _ in BAD_SWITCH]
)
def test_switch_rejects_bad_arguments_without_changing_state(kwargs: dict, message: str) -> None:
    sim = Simulator(phase=0.4)
    sim.step(20)
    sim.switch(0.9, 2.0, at_eta=sim.eta + 1.0)  # a pending switch that must survive
    before = sim_snapshot(sim)
    with pytest.raises(InvalidParameterError) as info:
        sim.switch(**kwargs)
    assert message in str(info.value), str(info.value)
    assert_identical(sim_snapshot(sim), before)


def infeasible_sim() -> Simulator:
    """At phase pi/2 the head's desired angle is at its crest w = pi/4."""
    sim = Simulator(phase=math.pi / 2)
    sim.step(3)
    assert abs(sim.theta_d(sim.eta)[0]) > 0.7
    return sim


def test_infeasible_switch_raise_leaves_state_unchanged() -> None:
    sim, reference = infeasible_sim(), infeasible_sim()
    before = sim_snapshot(sim)
    with pytest.raises(InfeasibleSwitchError) as info:
        sim.switch(0.3, 2.5, infeasible="raise")
    assert isinstance(info.value, InvalidParameterError)
    assert "infeasible" in str(info.value)
    assert_identical(sim_snapshot(sim), before)
    # ... and the future is that of a simulator that never saw the request.
    sim.step(200)
    reference.step(200)
    assert_identical(sim_snapshot(sim), sim_snapshot(reference))


def test_infeasible_switch_raise_keeps_pending_switch() -> None:
    sim = infeasible_sim()
    scheduled = sim.switch(0.9, 2.0, at_eta=sim.eta + 2.0)
    with pytest.raises(InfeasibleSwitchError):
        sim.switch(0.3, 2.5, infeasible="raise")
    assert sim.pending_switch == scheduled


def test_infeasible_switch_defers_to_feasible_point() -> None:
    sim = infeasible_sim()
    now = sim.eta
    eta_sw = sim.switch(0.3, 2.5)  # infeasible="defer" by default
    assert eta_sw > now
    assert sim.pending_switch == eta_sw
    # The deferred point is where |theta_d| has fallen to the new amplitude, within half a cycle.
    assert abs(sim.theta_d(eta_sw)[0]) == pytest.approx(0.3, abs=1e-9)
    assert eta_sw - now <= 2 * 2.5 + 1e-9
    sim.run((eta_sw - now) / 0.5 + 1.0)
    assert sim.pending_switch is None
    w, L, _ = sim.gait
    assert (w, L) == (0.3, 2.5)
    assert len(sim.segments) == 2
    assert sim.segments[1]["eta_start"] == pytest.approx(eta_sw, abs=1e-9)


def test_continuous_switch_keeps_desired_angle_continuous() -> None:
    sim = Simulator(phase=0.3)
    sim.step(100)
    eta_sw = sim.switch(0.9, 1.5, at_eta=sim.eta + 0.4)
    before = sim.theta_d(eta_sw - 1e-9)[0]
    sim.step(200)
    after = sim.theta_d(eta_sw + 1e-9)[0]
    assert after == pytest.approx(before, abs=1e-7)
    assert sim.gait[:2] == (0.9, 1.5)


def test_cancel_switch() -> None:
    sim = Simulator()
    scheduled = sim.switch(0.5, 2.0, at_eta=3.0)
    assert scheduled >= 3.0 and sim.pending_switch == scheduled
    sim.cancel_switch()
    assert sim.pending_switch is None
    sim.run(8.0)
    assert sim.gait[:2] == (math.pi / 4, 2.5) and len(sim.segments) == 1


def test_step_argument_validation() -> None:
    sim = Simulator()
    for bad in (-1, 2_000_000_000):
        with pytest.raises(InvalidParameterError, match="steps"):
            sim.step(bad)
    with pytest.raises(InvalidParameterError, match="duration"):
        sim.run(-1.0)
    with pytest.raises(InvalidParameterError, match="duration"):
        sim.run(math.nan)
    with pytest.raises(InvalidParameterError, match="eta"):
        sim.theta_d(math.inf)
    with pytest.raises(InvalidParameterError):
        sim.trace_curve(1.0, 0.0)
    with pytest.raises(InvalidParameterError, match="ds"):
        sim.trace_curve(0.0, 1.0, ds=0.0)
    assert sim.time == 0.0


def test_time_advances_by_whole_steps() -> None:
    sim = Simulator(dt=0.01)
    sim.step(0)
    assert sim.time == 0.0
    sim.step(7)
    assert sim.time == pytest.approx(0.07, abs=1e-12)
    sim.run(0.124)  # rounds to 12 steps
    assert sim.time == pytest.approx(0.19, abs=1e-12)
    assert sim.eta == pytest.approx(0.5 * sim.time, rel=1e-6)  # eta follows V t


# ----------------------------------------------------------------------------- numerical failure


def test_tiny_amplitude_raises_numerical_error_and_keeps_state() -> None:
    sim = Simulator(w=1e-4)  # nearly straight: the input matrix B is near-singular
    before = sim_snapshot(sim)
    with pytest.raises(NumericalError) as info:
        sim.step()
    assert isinstance(info.value, ArithmeticError)
    assert not isinstance(info.value, ValueError)
    assert "singular" in str(info.value)
    assert_identical(sim_snapshot(sim), before)
    with pytest.raises(NumericalError):
        sim.diagnostics()
    with pytest.raises(NumericalError):
        sim.step(10)
    assert_identical(sim_snapshot(sim), before)


def straightening_sim() -> Simulator:
    """A simulator that switches to a tiny amplitude: the body straightens until B is singular."""
    sim = Simulator()
    sim.step(100)
    sim.switch(1e-4, 2.5)
    return sim


def test_numerical_error_mid_run_keeps_last_good_state() -> None:
    sim = straightening_sim()
    with pytest.raises(NumericalError):
        sim.step(100_000)
    good_steps = round(sim.time / sim.dt)
    assert 150 < good_steps < 100_000
    failed = sim_snapshot(sim)
    # An identical simulator stepped exactly that many steps is in the same state ...
    reference = straightening_sim()
    reference.step(good_steps - 100)
    assert_identical(failed, sim_snapshot(reference))
    # ... and the next step fails for both, changing nothing.
    for s in (sim, reference):
        with pytest.raises(NumericalError):
            s.step()
    assert_identical(sim_snapshot(sim), failed)
    assert_identical(sim_snapshot(reference), failed)


# ----------------------------------------------------------------------------- shapes and dtypes


@pytest.mark.parametrize(("n", "steps"), [(3, 0), (3, 20), (10, 20), (33, 20)])
def test_property_shapes_and_dtypes(n: int, steps: int) -> None:
    sim = Simulator(n=n, l=0.3, half_width=0.05)
    sim.step(steps)
    expected = {
        "wheel_positions": (n, 2),
        "joint_positions": (n - 1, 2),
        "body_points": (n + 1, 2),
        "link_angles": (n,),
        "joint_angles": (n - 1,),
        "trace_gaps": (n,),
        "work": (3,),
        "nu": (2,),
    }
    assert set(expected) == set(SIM_ARRAYS)
    for name, shape in expected.items():
        value = getattr(sim, name)
        assert isinstance(value, np.ndarray), name
        assert value.shape == shape, (name, value.shape)
        assert value.dtype == np.float64, (name, value.dtype)
        assert np.all(np.isfinite(value)), name
    assert sim.n == n
    # Consistency between the arrays.
    pts = sim.body_points
    np.testing.assert_allclose(sim.joint_positions, pts[1:-1], atol=0)
    np.testing.assert_allclose(sim.wheel_positions, 0.5 * (pts[:-1] + pts[1:]), atol=1e-12)
    np.testing.assert_allclose(np.hypot(*np.diff(pts, axis=0).T), 2 * 0.3, atol=1e-12)
    np.testing.assert_allclose(sim.joint_angles, sim.link_angles[:-1] - sim.link_angles[1:], atol=1e-15)


def test_two_links_either_rejected_or_simulated() -> None:
    """n = 2 passes validation ([2, 256]), so it must be simulable: with one joint torque the
    two constraints F1, F2 cannot both be zeroed (B is 2 x 1, sigma_min = 0) and every step
    fails. Either the allowed range starts at 3 or a two-link robot steps."""
    try:
        sim = Simulator(n=2)
    except InvalidParameterError as e:
        assert "invalid n =" in str(e)
        return
    sim.step(100)
    assert sim.time == pytest.approx(0.5)


@pytest.mark.parametrize("n", [3, 10])
def test_diagnostics_shapes_and_dtypes(n: int) -> None:
    sim = Simulator(n=n)
    sim.step(10)
    d = sim.diagnostics()
    arrays = {"torques": (n - 1,), "wheel_speeds": (n,), "link_rates": (n,), "nudot": (2,)}
    scalars = (
        "input_power",
        "dissipated_power",
        "kinetic_energy",
        "slip_residual",
        "f1",
        "f1_rate",
        "f2",
        "f2_rate",
        "sigma_min",
    )
    assert set(d) == set(arrays) | set(scalars)
    for name, shape in arrays.items():
        assert isinstance(d[name], np.ndarray) and d[name].shape == shape and d[name].dtype == np.float64, name
    for name in scalars:
        assert isinstance(d[name], float) and math.isfinite(d[name]), name
    assert d["kinetic_energy"] > 0 and d["dissipated_power"] >= 0 and d["sigma_min"] > 0
    np.testing.assert_allclose(d["link_rates"][0], sim.nu[1], rtol=1e-12)
    np.testing.assert_allclose(d["wheel_speeds"][0], sim.nu[0], rtol=1e-12)


def test_trace_curve_shape_and_spacing() -> None:
    sim = Simulator()
    curve = sim.trace_curve(0.0, 2.0, ds=0.05)
    assert isinstance(curve, np.ndarray) and curve.dtype == np.float64
    assert curve.ndim == 2 and curve.shape[1] == 2
    assert curve.shape[0] == 41
    np.testing.assert_allclose(curve[0], [0.0, 0.0], atol=1e-12)  # starts at the head at eta = 0
    np.testing.assert_allclose(np.hypot(*np.diff(curve, axis=0).T), 0.05, rtol=1e-3)  # arc length
    assert sim.trace_curve(0.0, 1.0, ds=0.01).shape == (101, 2)


def test_segments_describe_the_trace() -> None:
    sim = Simulator()
    sim.step(100)
    sim.switch(0.6, 2.0)
    sim.step(10)
    segs = sim.segments
    assert len(segs) == 2
    for seg in segs:
        assert set(seg) == {"eta_start", "w", "L", "psi", "x", "y", "axis_x"}
        assert all(isinstance(v, float) for v in seg.values())
    assert segs[0]["eta_start"] == 0.0 and (segs[1]["w"], segs[1]["L"]) == (0.6, 2.0)


# ----------------------------------------------------------------------------- determinism


def test_two_simulators_are_bit_identical() -> None:
    assert_identical(simulator_run(), simulator_run())


def test_simulator_is_bit_identical_across_processes() -> None:
    child = run_python("import helpers; print(helpers.simulator_digest())")
    assert child == simulator_digest()


# ----------------------------------------------------------------------------- physics


def test_no_slip_and_zeroed_constraints_in_steady_gait() -> None:
    sim = Simulator(phase=1.0)
    for _ in range(20):
        sim.step(50)
        d = sim.diagnostics()
        assert d["slip_residual"] < 1e-12
        assert abs(d["f1"]) < 1e-9 and abs(d["f2"]) < 1e-9
        assert sim.nu[0] == pytest.approx(0.5, abs=1e-9)
    assert sim.eta == pytest.approx(0.5 * sim.time, abs=1e-9)


def test_constraint_converges_after_switch() -> None:
    sim = Simulator()
    sim.step(200)
    sim.switch(0.6, 2.0)
    sim.step(700)
    early = abs(sim.diagnostics()["f1"])
    assert early > 1e-7  # the switch disturbs the head angle ...
    sim.run(15.0)
    d = sim.diagnostics()
    assert abs(d["f1"]) < 1e-9  # ... and the zeroing controller drives F1 back to zero
    assert d["slip_residual"] < 1e-12  # wheels never slip, at any time


def test_energy_balance() -> None:
    """Work in minus dissipated work equals the change of kinetic energy."""
    sim = Simulator(phase=0.5)
    ke0 = sim.diagnostics()["kinetic_energy"]
    sim.step(400)
    sim.switch(0.6, 2.0)
    sim.step(600)
    work_in, work_abs, dissipated = sim.work
    ke1 = sim.diagnostics()["kinetic_energy"]
    assert work_abs >= abs(work_in) - 1e-12 and dissipated > 0
    assert work_in - dissipated == pytest.approx(ke1 - ke0, abs=1e-6)


# ----------------------------------------------------------------------------- type stub


def test_stub_matches_runtime(stubtest_result: tuple[int, str]) -> None:
    """The stub _core.pyi must exist and agree with the compiled module (mypy stubtest; the
    process is started by conftest.py)."""
    stub = Path(snake_avoid.__file__).with_name("_core.pyi")
    assert stub.is_file(), f"missing type stub {stub}"
    code, output = stubtest_result
    assert code == 0, output
    assert "Success" in output, output
