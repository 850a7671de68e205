"""The tethered fly's lift, term by term, against an independent quasi-steady computation.

The reference below is written from the paper's equations (Eqs. 2–4) and the published
coefficients, vectorised over the blade elements, with the wing's angular velocity and
the rate of change of the flow speed taken by central differences of the prescribed
kinematics — none of it shares code with `flycore.aero` or the plant. Only the inputs
are shared: the wingbeat (`flycore.kinematics`, tested on its own) and the planform.

The plant steps the wings with velocity commands `log(R⁻¹ R(t + dt))/dt`, i.e. the mean
angular velocity over the coming step, so its rotational and added-mass terms carry an
O(dt) error (−7 % and +2.6 % of those terms at dt = 25 µs; 0.4 % of the total lift, as
docs/plant.md's convergence study finds). Richardson extrapolation of the runs at dt and
dt/2 removes it; what remains is O(dt²).
"""

import math

import numpy as np
import pytest
from scipy import integrate
from test_plant import cycle_mean

from flycore.kinematics import Baseline, wing_rotation
from flycore.morphology import Planform
from flycore.plant import Plant
from flycore.rotations import rotation_from_euler
from flycore.scenario import Scenario

RHO, CR, G = 1.2, 1.55, 9.81  # kg/m³; Sane & Dickinson 2002; m/s²
F0, BODY_ANGLE, STROKE_PLANE = 200.0, 47.5, 47.5  # Hz, degrees (docs/plant.md defaults)
DT = 2.5e-5  # s, the default physics step


def cl(a):
    return 0.225 + 1.58 * np.sin(np.radians(2.13 * np.degrees(a) - 7.20))  # Dickinson 1999


def cd(a):
    return 1.92 - 1.55 * np.cos(np.radians(2.04 * np.degrees(a) - 9.82))


def quasi_steady_lift(n_phase: int = 400, n_elements: int = 10) -> dict[str, float]:
    """Cycle-mean vertical force (N) of each term, both wings, body fixed at 47.5°."""
    pf = Planform()
    edges = np.linspace(0.0, pf.length, n_elements + 1)
    r, dr = 0.5 * (edges[1:] + edges[:-1]), np.diff(edges)
    c = np.array([integrate.quad(pf.chord, a, b)[0] for a, b in zip(edges[:-1], edges[1:],
                                                                    strict=True)]) / dr
    baseline = Baseline.from_fourier()
    body = rotation_from_euler(0.0, math.radians(BODY_ANGLE), 0.0)
    h = 1e-6  # cycles, for the central differences
    dt_h = h / F0

    def pose(phase, side):
        phi, theta, alpha = baseline(phase)
        return body @ wing_rotation(phi, theta, alpha, math.radians(STROKE_PLANE), side)

    def flow(rots, i, side):
        """Element air velocities (n, 3) and the wing's angular velocity at rots[i]."""
        w_hat = (rots[i + 1] - rots[i - 1]) / (2 * dt_h) @ rots[i].T
        omega = np.array([w_hat[2, 1], w_hat[0, 2], w_hat[1, 0]])
        span = rots[i][:, 1] * side
        u = -np.cross(omega, np.outer(r, span))  # hinge at rest: air = −ω × r
        return u - np.outer(u @ span, span), omega  # the part in the element's plane

    total = {"translational": 0.0, "rotational": 0.0, "added_mass": 0.0}
    for side in (1, -1):
        for k in range(n_phase):
            rots = [pose(k / n_phase + j * h, side) for j in (-2, -1, 0, 1, 2)]
            u, omega = flow(rots, 2, side)
            speed = np.linalg.norm(u, axis=1)
            speed_rate = (np.linalg.norm(flow(rots, 3, side)[0], axis=1)
                          - np.linalg.norm(flow(rots, 1, side)[0], axis=1)) / (2 * dt_h)
            span, normal = rots[2][:, 1] * side, rots[2][:, 2]
            d = u / speed[:, None]
            un = d @ normal
            alpha = np.arcsin(np.abs(un))  # angle between the flow and the plate
            pushed = np.sign(un)[:, None] * normal  # the side the flow pushes
            lift = pushed - (pushed * d).sum(1)[:, None] * d  # ⟂ the flow
            lift /= np.linalg.norm(lift, axis=1)[:, None]
            q = 0.5 * RHO * c * speed**2 * dr
            f = (q * cd(alpha))[:, None] * d + (q * cl(alpha))[:, None] * lift
            # α̇ from turning the plate about its span at ω·ŝ with the flow held:
            # d|n·d|/dt = sign(n·d) ω_s (ŝ × n)·d, and d(arcsin x)/dt = ẋ / cos α.
            alpha_dot = np.sign(un) * (omega @ span) * (d @ np.cross(span, normal)) / np.cos(alpha)
            rot = CR * RHO * alpha_dot * c**2 * speed * dr  # Eq. 3
            added = RHO * math.pi * c**2 / 4 * (speed_rate * np.sin(alpha)
                                                + speed * alpha_dot * np.cos(alpha)) * dr  # Eq. 4
            total["translational"] += f[:, 2].sum()
            total["rotational"] += (rot * pushed[:, 2]).sum()
            total["added_mass"] += (added * pushed[:, 2]).sum()
    return {k: v / n_phase for k, v in total.items()}


def plant_lift(rotational: bool, added_mass: bool, dt: float = DT) -> tuple[float, float]:
    """(cycle-mean vertical force in N, weight in N from DART's skeleton mass)."""
    plant = Plant(Scenario(tethered=True, dt=dt,
                           aero={"wing": {"rotational": rotational, "added_mass": added_mass}}))
    return cycle_mean(plant)["force_z"], plant.skel.getMass() * G


@pytest.fixture(scope="module")
def lifts():
    configs = {"none": (False, False), "rotational": (True, False),
               "added_mass": (False, True), "all": (True, True)}
    out = {(name, dt): plant_lift(*cfg, dt)[0] for name, cfg in configs.items()
           for dt in (DT, DT / 2) if name != "all" or dt == DT}
    return out, plant_lift(False, False)[1], quasi_steady_lift()


def test_each_lift_term_converges_to_the_independent_quasi_steady_value(lifts):
    plant, weight, ref = lifts

    def term(name, dt):
        return plant[(name, dt)] - (plant[("none", dt)] if name != "none" else 0.0)

    tolerance = {"none": 1e-3, "rotational": 1e-3, "added_mass": 4e-3}
    for name, key in (("none", "translational"), ("rotational", "rotational"),
                      ("added_mass", "added_mass")):
        coarse, fine = term(name, DT), term(name, DT / 2)
        extrapolated = 2 * fine - coarse  # Richardson: the O(dt) error cancels
        err = extrapolated / ref[key] - 1
        print(f"{key:13s}: reference {ref[key] / weight:.4f} W; plant dt {coarse / weight:.4f}, "
              f"dt/2 {fine / weight:.4f}, extrapolated {extrapolated / weight:.4f} W "
              f"({err:+.1e})")
        assert abs(err) < tolerance[name]
        # The plant's own O(dt) error at the default step, first order: it halves with dt.
        assert abs(fine / ref[key] - 1) < 0.6 * abs(coarse / ref[key] - 1) + tolerance[name]


def test_tethered_lift_figures_of_docs_plant_md(lifts):
    """docs/plant.md, "Weight support": 0.79, 0.87, 0.90 and 0.98 × weight (2 decimals)."""
    plant, weight, _ = lifts
    got = {name: plant[(name, DT)] / weight for name in ("none", "rotational", "added_mass",
                                                         "all")}
    print("lift / weight: " + ", ".join(f"{k} {v:.4f}" for k, v in got.items()))
    for name, stated in (("none", 0.79), ("rotational", 0.87), ("added_mass", 0.90),
                         ("all", 0.98)):
        assert got[name] == pytest.approx(stated, abs=0.005)
