"""The Gymnasium environments (flycore.gym): the Env contract, reproducibility, and the
paper's controller as a policy."""

import re
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import flycore.gym  # noqa: F401 — registers the environments
from flycore.kinematics import MODE_NAMES
from flycore.simulation import Simulation

ENVS = ["flycore/Hover-v0", "flycore/Tunnel-v0"]
GYM_DOC = Path(__file__).resolve().parent.parent / "docs" / "gym.md"


@pytest.mark.parametrize("name", ENVS)
def test_registered_environment_passes_check_env(name):
    env = gym.make(name, duration=0.05)
    with warnings.catch_warnings():
        # Physical units are deliberate: an unbounded observation and an action box in
        # rad and Hz (the mode limits) draw advice, not errors.
        warnings.filterwarnings("ignore", message=".*(normalized space|infinity)")
        check_env(env.unwrapped)
    assert env.action_space.shape == (len(MODE_NAMES),)
    env.close()


def first_observations(env, seed, n=100):
    obs, _ = env.reset(seed=seed)
    policy = env.unwrapped.paper_policy()
    out = [obs]
    for _ in range(n - 1):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        assert not (terminated or truncated)
        out.append(obs)
    return np.array(out)


@pytest.mark.parametrize("name", ENVS)
def test_the_same_seed_gives_the_same_first_100_observations_bit_for_bit(name):
    a = gym.make(name, duration=0.2)
    b = gym.make(name, duration=0.2)
    first = first_observations(a, seed=11)
    again = first_observations(a, seed=11)  # the same instance, reset again
    other = first_observations(b, seed=11)  # a fresh instance
    assert first.shape == (100, a.observation_space.shape[0])
    assert np.isfinite(first).all()
    assert np.array_equal(first, again) and np.array_equal(first, other)
    assert first.tobytes() == other.tobytes()
    b.reset(seed=12)
    assert b.unwrapped.scenario != a.unwrapped.scenario  # another seed, another episode


def test_the_paper_controller_through_the_env_is_the_preset_closed_loop_exactly():
    env = gym.make("flycore/Hover-v0", duration=0.3).unwrapped
    obs, _ = env.reset(seed=2)
    gust, pulse = env.scenario.wind.gusts[0], env.scenario.perturbations[0]
    policy = env.paper_policy()
    reference = Simulation(env.scenario)  # the same episode, the preset's own controller
    for _ in range(250):  # past the gust's and the pulse's onsets (0.1–0.15 s)
        obs, _, terminated, _, info = env.step(policy(obs))
        reference.advance(reference.control_period * reference.plant.dt)
        assert not terminated
        assert np.array_equal(info["position"], reference.plant.skel.getPositions()[3:6])
    assert gust.start < env.sim.t and pulse.start + pulse.duration < env.sim.t


def test_tunnel_observation_carries_vision_and_optionally_the_ommatidia():
    env = flycore.gym.TunnelEnv(duration=0.02, ommatidia=True)
    obs, _ = env.reset(seed=0)
    names = env.observations
    assert names[-4:] == ["wfi", "stripe_angle", "stripe_seen", "forward_flow"]
    assert obs.shape == (len(names) + 642 * 3,)
    for _ in range(10):
        obs, *_ = env.step(np.zeros(5))
    rgb = obs[len(names):].reshape(642, 3)
    assert np.all((rgb >= 0) & (rgb <= 1)) and rgb.std() > 0.05  # walls, floor, sky
    assert obs[names.index("stripe_seen")] == 1.0  # the overhead stripe is in view


def test_the_docs_example_runs_and_the_paper_controller_beats_a_random_policy(capsys):
    blocks = re.findall(r"```python\n(.*?)```", GYM_DOC.read_text(), flags=re.S)
    assert blocks
    namespace: dict = {}
    for code in blocks:
        exec(compile(code, str(GYM_DOC), "exec"), namespace)
    printed = capsys.readouterr().out
    stated = re.search(r"which prints.*?```\n(.*?)```", GYM_DOC.read_text(), flags=re.S)
    assert printed == stated.group(1)  # the doc shows what the example prints
    paper = float(re.search(r"paper controller: return (\S+)", printed).group(1))
    random = float(re.search(r"random policy: return (\S+)", printed).group(1))
    steps = namespace["env"].unwrapped.duration * 1000  # control steps at 1 kHz
    # The paper's controller holds on for the whole episode (each step earns
    # 1 − distance/2 cm), at the docs' per-step figure; the random policy's mode jumps
    # tumble the fly within steps.
    assert "after 0.300 s" in printed.splitlines()[0]
    assert paper / steps == pytest.approx(0.70, abs=0.005)
    assert random < 0.1 * steps


def test_wing_reach_is_the_wing_tips_greatest_distance_from_the_body_centre():
    """docs/gym.md: Tunnel-v0 ends when a wing tip — 2.9 mm from the body's centre of mass —
    would touch a wall. Measured on DART's wing joints over one baseline wingbeat: the tip
    (R = 2.5 mm along the span from the hinge) reaches 2.94 mm."""
    from flycore.plant import Plant
    from flycore.scenario import Scenario

    plant = Plant(Scenario(tethered=True))
    reach = 0.0
    for _ in range(round(1 / (plant.f0 * plant.dt))):
        plant.step(1)
        for wing, rotation in zip(plant.model.wings, plant.wing_rotations(), strict=True):
            tip = wing.hinge + 2.5e-3 * rotation @ np.array([0.0, wing.side, 0.0])
            reach = max(reach, float(np.linalg.norm(tip)))  # body frame: origin at the COM
    print(f"greatest wing-tip distance from the COM {reach * 1e3:.3f} mm; "
          f"WING_REACH {flycore.gym.WING_REACH * 1e3} mm")
    assert reach * 1e3 == pytest.approx(2.9, abs=0.05)  # the doc's one decimal
    assert flycore.gym.WING_REACH == pytest.approx(reach, abs=0.05e-3)


# --- rewards and terminations against hand values, on scripted (prescribed) flights ------------

def _scripted(preset: str, velocity) -> dict:
    """The preset, its body moved at a constant world velocity (m/s) from the start pose
    (body_motion `prescribed`), so each step's displacement is known by hand."""
    from flycore.scenario import load

    doc = load(preset).model_dump(mode="json")
    doc["body_motion"] = {"kind": "prescribed", "velocity": list(velocity)}
    return doc


@pytest.mark.parametrize("vx, per_step", [(0.2, 1.0), (0.1, 0.5), (0.0, 0.0), (-0.3, -1.5)])
def test_tunnel_rewards_forward_progress_in_units_of_0_2_m_per_s(vx, per_step):
    """docs/gym.md: 1 a step at the set-point speed 0.2 m/s forward, in proportion; flying
    backward costs as much."""
    env = flycore.gym.TunnelEnv(duration=0.02, max_offset=0.0, max_heading_deg=0.0,
                                scenario=_scripted("tunnel", (vx, 0, 0)))
    env.reset(seed=0)
    rewards = []
    for _ in range(10):
        _, reward, terminated, truncated, _ = env.step(np.zeros(5))
        assert not terminated
        rewards.append(reward)
    assert rewards == pytest.approx([per_step] * 10, abs=1e-6)


def test_tunnel_ends_when_a_wing_tip_would_touch_the_wall():
    """Drifting left at 1 m/s from the mid-line of the 50 mm tunnel, a wing tip (2.9 mm
    from the centre) reaches the wall at y = 25 − 2.9 = 22.1 mm: after 22.1 ms, so the
    episode terminates at the 23rd 1 ms step, not before."""
    env = flycore.gym.TunnelEnv(duration=0.1, max_offset=0.0, max_heading_deg=0.0,
                                scenario=_scripted("tunnel", (0, 1.0, 0)))
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, terminated, truncated, info = env.step(np.zeros(5))
        steps += 1
        if terminated or truncated:
            break
    assert terminated and info["failure"] == "hit a wall" and steps == 23
    assert info["position"][1] == pytest.approx(0.023, abs=1e-6)


def test_hover_rewards_staying_put_and_ends_beyond_two_centimetres():
    """1 − d / 2 cm a step, d the distance from the start: drifting at 0.7 m/s the fly is
    0.7 mm further each 1 ms step, and past 2 cm after 28.6 ms — the 29th step ends it."""
    v = np.array([0.42, 0.0, -0.56])  # |v| = 0.7 m/s, forward and down
    doc = _scripted("hover", v)
    doc["initial"]["position"] = [0.01, -0.02, 0.05]  # the start, not the world origin
    env = flycore.gym.HoverEnv(duration=0.1, scenario=doc)
    env.reset(seed=0)
    for n in range(1, 40):
        _, reward, terminated, truncated, info = env.step(np.zeros(5))
        if terminated:
            break
        assert reward == pytest.approx(1 - 0.7 * n * 1e-3 / 0.02, abs=1e-6), n
    assert n == 29 and info["failure"] == "left the hover region"
