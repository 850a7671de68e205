"""The articulated fly on DART: mass, weight support, wing tracking, wrench application,
gravity, divergence and imposed body motion."""

import math

import numpy as np
import pytest
from scipy.linalg import expm

from flycore.aero import body_wrench
from flycore.plant import Divergence, Plant, plant_kernel
from flycore.rotations import exp_so3
from flycore.scenario import Scenario


def cycle_mean(plant: Plant, beats: int = 3, settle: int = 1) -> dict:
    """Mean of the recorded state over whole wingbeats, after `settle` beats."""
    period = 1.0 / plant.frequency
    plant.step(round(settle * period / plant.dt))
    n = round(beats * period / plant.dt)
    keys = ("force_x", "force_y", "force_z", "roll_torque", "pitch_torque", "yaw_torque")
    total = dict.fromkeys(keys, 0.0)
    for _ in range(n):
        plant.step(1)
        s = plant.state()
        for k in keys:
            total[k] += s[k]
    return {k: v / n for k, v in total.items()}


def test_body_and_wing_masses_are_those_of_a_fruit_fly():
    model = Plant(Scenario()).model
    print(f"body {model.body.mass * 1e6:.3f} mg, wing {model.wings[0].mass.mass * 1e9:.2f} µg")
    # Measured Drosophila: 1.10 ± 0.15 mg body; wings 5–8 µg (fmech, flybody meshes).
    assert 0.9e-6 <= model.body.mass <= 1.1e-6
    for w in model.wings:
        assert 5e-9 <= w.mass.mass <= 8e-9


def test_tethered_hovering_kinematics_support_the_body_weight():
    plant = Plant(Scenario(tethered=True))
    mean = cycle_mean(plant)
    ratio = mean["force_z"] / (plant.model.total_mass * 9.81)
    print(f"cycle-mean vertical force / weight = {ratio:.3f}")
    assert ratio == pytest.approx(0.98, abs=0.005)  # docs/plant.md; terms: test_lift_terms
    # Bilateral symmetry: no mean side force, roll or yaw torque.
    assert abs(mean["force_y"]) < 1e-6 * abs(mean["force_z"])
    assert abs(mean["roll_torque"]) < 1e-15 and abs(mean["yaw_torque"]) < 1e-15


def rotation_angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) of the rotation taking a to b: ‖a − b‖_F = 2√2 sin(θ/2), accurate for
    small angles (acos of the trace loses everything below ≈ 1e-8 rad)."""
    return 2.0 * math.asin(min(1.0, np.linalg.norm(a - b) / (2.0 * math.sqrt(2.0))))


def test_wings_track_the_commanded_kinematics_in_free_flight():
    """The velocity command log(R⁻¹ R(t + dt))/dt is integrated by the ball joint as
    R exp(dt ω), which lands on R(t + dt) up to round-off (≈ 1e-15 rad a step, not
    accumulating: each step corrects the last; measured ≈ 5e-14°). 1e-9° bounds that
    with four orders to spare; a command 1 % short misses by ≈ 1 % of a step's rotation
    (≈ 0.04°)."""
    plant = Plant(Scenario())
    worst = 0.0
    for _ in range(200):  # one wingbeat in steps of ~5 physics steps
        plant.step(5)
        for actual, desired in zip(plant.wing_rotations(), plant.desired_wing_rotations(),
                                   strict=True):
            worst = max(worst, math.degrees(rotation_angle_between(actual, desired)))
    print(f"max wing tracking error {worst:.2e}°")
    assert worst < 1e-9


def test_resultant_wrench_equals_applying_every_element_force():
    s = Scenario(initial={"velocity": (0.3, -0.1, 0.05)},
                 wind={"steady": (0.0, 0.4, 0.1)})
    fast, slow = Plant(s), Plant(s)
    skel, world = slow.skel, slow.world
    for _ in range(100):
        fast.step(1)
        q, dq = skel.getPositions(), skel.getVelocities()
        plant_kernel(q, dq, slow.steps, slow.params, slow.state_vector, slow.wind_table,
                     slow.pulse_table, np.zeros((0, 6)))
        r_body = exp_so3(q[0:3])
        f_body, m_body = body_wrench(r_body, dq[3:6], np.array(s.wind.steady), 1.2, 0.6, 1.2,
                                     1.8e-6, 2.5e-3, slow.coef[3], slow.coef[4])
        slow.body_node.addExtForce(f_body, np.zeros(3), False, True)
        slow.body_node.addExtTorque(m_body, False)
        for k, node in enumerate(slow.wing_nodes):
            tf = node.getWorldTransform()
            rot, origin = tf.rotation(), tf.translation()
            for f, p in zip(slow.element_forces[k], slow.element_points[k], strict=True):
                node.addExtForce(f, rot.T @ (p - origin), False, True)
        cmd = slow.cmd.copy()
        cmd[0:6] = 0.0  # no generalised force: the element forces act through DART
        skel.setCommands(cmd)
        world.step()
        slow.steps += 1
        slow.t = slow.steps * slow.dt
    np.testing.assert_allclose(fast.skel.getVelocities(), skel.getVelocities(),
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(fast.skel.getPositions(), skel.getPositions(),
                               rtol=1e-9, atol=1e-15)


def test_without_air_the_whole_fly_falls_at_g():
    """Wing actuation is internal: the system's centre of mass follows gravity alone."""
    s = Scenario(aero={"air_density": 1e-9})
    plant = Plant(s)
    z0 = plant.skel.getCOM()[2]
    vz0 = plant.skel.getCOMLinearVelocity()[2]
    t = 0.05
    plant.step(round(t / s.dt))
    z = plant.skel.getCOM()[2]
    expected = z0 + vz0 * t - 0.5 * 9.81 * t * t
    print(f"system COM drop {z - z0:.6e} m, ballistic {expected - z0:.6e} m")
    # DART's semi-implicit step conserves the momentum of the internally driven wings to
    # O(dt): at 2.5e-5 s the COM velocity wobbles by ≈ 1 mm/s (0.25 % of this drop).
    assert z - z0 == pytest.approx(expected - z0, rel=0.0025)  # docs/plant.md: to 0.25 %


def test_non_finite_state_stops_with_a_clear_error(capfd):
    plant = Plant(Scenario())
    plant.step(10)
    dq = plant.skel.getVelocities()
    dq[4] = math.nan
    plant.skel.setVelocities(dq)
    with pytest.raises(Divergence, match=r"diverged at t = 0\.000250 s.*body_joint"):
        plant.step(100)
    assert plant.steps == 10
    out = capfd.readouterr()
    assert "Warning" not in out.out + out.err


def test_tethered_body_does_not_move():
    plant = Plant(Scenario(tethered=True))
    plant.step(400)
    s = plant.state()
    assert (s["x"], s["y"], s["z"], s["vx"], s["vz"]) == (0.0, 0.0, 0.0, 0.0, 0.0)
    assert s["pitch"] == pytest.approx(math.radians(47.5), abs=1e-12)


def test_prescribed_motion_imposes_the_body_rates_and_velocity():
    s = Scenario(body_motion={"kind": "prescribed", "yaw_rate": -3.0, "pitch_rate": 0.5,
                              "velocity": (0.1, 0.0, 0.0)},
                 initial={"body_angle_deg": 0.0})
    plant = Plant(s)
    plant.step(400)
    st = plant.state()
    assert st["yaw_rate"] == pytest.approx(-3.0, abs=1e-9)
    assert st["pitch_rate"] == pytest.approx(0.5, abs=1e-9)
    assert st["x"] == pytest.approx(0.1 * plant.t, rel=1e-9)
    # Constant body-frame rates ω (FLU: pitch_rate = −ω_y) from a level start:
    # R(t) = exp(t [ω]×), the matrix exponential of the skew matrix (scipy, not the plant's
    # exp_so3).
    w = np.array([0.0, -0.5, -3.0]) * plant.t
    skew = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    np.testing.assert_allclose(plant.body_rotation(), expm(skew), atol=1e-9)
