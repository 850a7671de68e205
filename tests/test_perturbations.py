"""External torque pulses (flycore.perturbations): the body's generalised momentum gains
exactly the applied angular impulse, about the named axis, with the named sign."""

import numpy as np
import pytest

from flycore.plant import Plant
from flycore.rotations import exp_so3, named_rates
from flycore.scenario import Scenario, ScenarioError, validate
from flycore.simulation import Simulation

TORQUE, DURATION = 2e-9, 2e-3  # N·m, s: about the pulses of Ristroph et al. (2010)


def momentum_impulse_and_rates(pulses, body_axis):
    """Run 3.5 ms (a 2 ms pulse from t = 0.5 ms) in near-vacuum — so no air torque acts
    and only the pulse changes the angular momentum — and return the body's generalised
    angular momentum (M q̇)[0:3] (world) and named body rates at the end, and the world
    angular impulse Σ R(t) τ Δt of the pulse, summed along the way (the flapping wings
    rock the body, so R changes during the pulse)."""
    plant = Plant(Scenario(perturbations=pulses, aero={"air_density": 1e-9,
                                                         "body_forces": False}))
    impulse = np.zeros(3)
    for _ in range(round(3.5e-3 / plant.dt)):
        if 0.5e-3 <= plant.t < 0.5e-3 + DURATION - plant.dt / 2:
            impulse += plant.body_rotation() @ np.array(body_axis) * TORQUE * plant.dt
        plant.step(1)
    q, dq = plant.skel.getPositions(), plant.skel.getVelocities()
    r = exp_so3(q[0:3])
    return (plant.skel.getMassMatrix() @ dq)[0:3], named_rates(r.T @ dq[0:3]), impulse


@pytest.mark.parametrize("axis, index, body_axis", [
    ("pitch", 1, (0.0, -1.0, 0.0)), ("roll", 0, (1.0, 0.0, 0.0)), ("yaw", 2, (0.0, 0.0, 1.0)),
])
def test_a_pulse_adds_its_angular_impulse_about_its_axis(axis, index, body_axis):
    plain, rates0, _ = momentum_impulse_and_rates([], body_axis)
    pulsed, rates1, expected = momentum_impulse_and_rates(
        [{"axis": axis, "torque": TORQUE, "start": 0.5e-3, "duration": DURATION}], body_axis)
    # Newton–Euler: the momentum change is the angular impulse. What the pulse changes in
    # the body's own rocking (a slightly different attitude history) is second order.
    got = pulsed - plain
    print(axis, got, expected, rates1 - rates0)
    assert np.linalg.norm(got - expected) <= 0.01 * np.linalg.norm(expected)
    # A positive torque speeds up the named rate it is named after (docs/conventions.md).
    change = rates1 - rates0
    assert change[index] > 0 and abs(change[index]) > 5 * np.delete(np.abs(change), index).max()


def test_pulses_are_validated_with_the_field_named():
    with pytest.raises(ScenarioError, match="perturbations.0.torque"):
        validate({"perturbations": [{"axis": "pitch", "torque": 1.0}]})
    with pytest.raises(ScenarioError, match="perturbations.0.axis"):
        validate({"perturbations": [{"axis": "sideways", "torque": 1e-9}]})


def test_a_pulse_set_while_running_acts_from_its_start():
    """A pulse set at t = 5 ms for 3 ms adds τΔt / I_pitch to the pitch rate (I_pitch the
    whole fly's inertia about the pitch axis, from DART's mass matrix at the onset): the
    same run without it is the reference."""
    from flycore.rotations import exp_so3

    torque, duration = 5e-9, 3e-3
    sim = Simulation(validate({"duration": 0.02}))
    sim.advance(0.005)
    r = exp_so3(sim.plant.skel.getPositions()[0:3])
    inertia = sim.plant.skel.getMassMatrix()[0:3, 0:3]  # world, about the COM
    pitch_axis = r @ np.array([0.0, -1.0, 0.0])  # nose-up (docs/conventions.md)
    hand = -(r.T @ np.linalg.solve(inertia, pitch_axis * torque * duration))[1]
    sim.set("perturbations", [{"axis": "pitch", "torque": torque, "start": 0.005,
                               "duration": duration}])
    sim.advance(duration)
    twin = Simulation(validate({"duration": 0.02}))
    twin.advance(0.008)
    kick = sim.plant.state()["pitch_rate"] - twin.plant.state()["pitch_rate"]
    print(f"kick {kick:.2f} rad/s, τΔt/I = {hand:.2f} rad/s")
    # 15 pN·m·s on I_pitch ≈ 4.8e-13 kg·m² is ≈ 31 rad/s; the air's damping over the 3 ms
    # (a time constant of tens of ms: paper Fig. 10's recovery) takes off at most a few %.
    assert hand == pytest.approx(31.0, rel=0.05)
    assert 0.95 * hand <= kick <= 1.01 * hand
