"""`flycore validate`: the model against published measurements and closed forms.

Each comparison is a function that runs what it needs and returns one `Row`: the
quantity, flycore's value, the published value (with its spread or range where the
source gives one), and the source. Nothing here is tuned to the table: the runs use the
presets and the default fly as they are. docs/validation.md holds the table and what
would explain each disagreement.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from flycore.scenario import load

# Dynamic viscosity of air at 20 °C, Pa·s (CRC Handbook of Chemistry and Physics: 1.81e-5).
AIR_VISCOSITY = 1.81e-5


@dataclass(frozen=True)
class Row:
    """One comparison.

    Attributes
    ----------
    quantity : what is compared, with its unit
    flycore : the model's value
    published : the published (or closed-form) value; the middle of a range
    spread : ± of the published value (a standard deviation or half the range), or None
    source : where the published value comes from
    note : how flycore's value was obtained
    """

    quantity: str
    flycore: float
    published: float
    spread: float | None
    source: str
    note: str

    @property
    def ratio(self) -> float:
        return self.flycore / self.published if self.published else math.nan

    @property
    def agrees(self) -> bool:
        """Within the published spread (or 10 % of a value given without one)."""
        band = self.spread if self.spread is not None else 0.1 * abs(self.published)
        return abs(self.flycore - self.published) <= band

    def as_dict(self) -> dict:
        return {**asdict(self), "ratio": self.ratio, "agrees": self.agrees}


def mean_tip_speed(scenario) -> float:
    """Mean wing-tip speed in the stroke plane, m/s: ⟨|dφ/dt|⟩ R over one wingbeat of the
    baseline stroke position φ (the deviation's share of the tip's path is a few %)."""
    from flycore.kinematics import Baseline
    from flycore.plant import FlyModel

    n = 4096
    phi = Baseline.of(scenario.kinematics)(np.arange(n + 1) / n)[0]
    f = scenario.kinematics.frequency
    length = FlyModel.build(scenario).planform.length
    return float(np.abs(np.diff(phi)).sum() * f * length)


def tip_speed(quick: bool) -> Row:
    # Lehmann & Dickinson 1997 (J. Exp. Biol. 200:1133): stroke amplitude Φ ≈ 120°–180°
    # and wingbeat frequency ≈ 200 Hz in tethered flight; with the measured wing length
    # R = 2.41 mm (flycore/morphology.py) the mean tip speed 2ΦfR is 2.0–3.0 m/s.
    lo, hi = (2 * math.radians(a) * 200.0 * 2.41e-3 for a in (120.0, 180.0))
    scenario = load("hover")
    return Row("mean wing-tip speed (m/s)", mean_tip_speed(scenario), (lo + hi) / 2,
               (hi - lo) / 2, "2ΦfR, Φ = 120–180°, f = 200 Hz: Lehmann & Dickinson 1997",
               "mean stroke angular speed × R, default wingbeat")


def reynolds(quick: bool) -> Row:
    # Vogel 1966 (J. Exp. Biol. 44:567): "the Reynolds number, based on wing chord and
    # wing velocity ..., is around 100 to 200" for Drosophila.
    from flycore.plant import FlyModel

    scenario = load("hover")
    chord = FlyModel.build(scenario).planform.mean_chord
    nu = AIR_VISCOSITY / scenario.aero.air_density
    re = mean_tip_speed(scenario) * chord / nu
    return Row("wing Reynolds number", re, 150.0, 50.0, "Vogel 1966: 100–200",
               "mean tip speed × mean chord / ν (air, 20 °C)")


def lift_over_weight(quick: bool) -> Row:
    # Fry, Sayaman & Dickinson 2005 (J. Exp. Biol. 208:2303): hovering kinematics replayed
    # on a scaled robot wing give the force needed to hover; hovering means lift = weight.
    from flycore.simulation import Simulation

    scenario = load("hover", tethered=True, controller=None, duration=0.05 if quick else 0.1)
    sim = Simulation(scenario)
    sim.run()
    f = sim.recorder["force_z"]
    t = sim.recorder["t"]
    weight = sim.plant.model.total_mass * scenario.gravity
    last = t >= t[-1] - 5.0 / scenario.kinematics.frequency  # the last 5 wingbeats
    return Row("mean lift / weight, default wingbeat", float(f[last].mean() / weight), 1.0,
               None, "hover: lift = weight (Fry et al. 2005)",
               "tethered at 47.5°, no controller, the last 5 wingbeats")


# A 5 ms pulse, as the magnetic pulses of Ristroph et al. 2010 and Beatus et al. 2015.
PULSE_START, PULSE_DURATION = 0.1, 5e-3  # s
# ≈ 1e-9 N·m, as in Ristroph et al. 2010 (PNAS 107:4820); the same on both axes.
PULSE_TORQUE = 1e-9  # N·m
PEAK_WINDOW = 0.02  # s after the pulse's start in which the excursion peaks (the pulse's own)
AFTER = 0.1  # s simulated after the pulse's start (the corrections take tens of ms)


def correction(axis: str, quick: bool) -> tuple[float, float]:
    """(correction time, peak excursion) after a torque pulse about `axis` in the hover
    preset. The excursion is the wingbeat-averaged angle's difference from a twin run
    without the pulse (so the preset's own settling is not counted), its peak the largest
    in the `PEAK_WINDOW` after the pulse's start (later the twins drift apart by the
    hover's own slow oscillation); the correction time (s) runs from the pulse's start
    until the difference first comes back within 10 % of that peak (rad)."""

    duration = PULSE_START + AFTER
    document = load("hover", duration=duration).model_dump(mode="json")
    document["perturbations"] = [{"axis": axis, "torque": PULSE_TORQUE, "start": PULSE_START,
                                  "duration": PULSE_DURATION}]
    return pulse_correction(document)[:2]


def pulse_correction(document: dict) -> tuple[float, float, float]:
    """(correction time s, peak excursion rad, final excursion rad) of the scenario
    ``document``'s first torque pulse, as :func:`correction` measures it: against a twin
    run without the pulses, the peak within `PEAK_WINDOW` of the pulse's start, the time
    from that start until the excursion is first back within 10 % of the peak; the final
    excursion is the wingbeat-averaged difference at the end of the run."""
    from flycore.analysis import wingbeat_average
    from flycore.scenario import validate
    from flycore.simulation import Simulation

    pulse = document["perturbations"][0]
    axis, start = pulse["axis"], pulse["start"]
    angles = []
    for pulses in ([], document["perturbations"]):
        sim = Simulation(validate({**document, "perturbations": pulses}))
        sim.run()
        t = sim.recorder["t"]
        angle = sim.recorder[axis]
        angles.append(wingbeat_average(t, np.unwrap(angle) if axis == "yaw" else angle,
                                       sim.scenario.kinematics.frequency))
    signed = angles[1] - angles[0]
    d = np.abs(signed)
    window = (t >= start) & (t <= start + PEAK_WINDOW)
    k_peak = int(np.argmax(np.where(window, d, -1.0)))
    peak = float(d[k_peak])
    back = np.flatnonzero((t > t[k_peak]) & (d <= 0.1 * peak))
    return (float(t[back[0]] - start) if len(back) else math.inf), peak, float(signed[-1])


def pitch_correction(quick: bool) -> Row:
    # Whitehead, Beatus, Canale & Cohen 2015 (J. Exp. Biol. 218:3508): freely flying flies
    # correct magnetic pitch perturbations within 29 ± 8 ms.
    time, peak = correction("pitch", quick)
    return Row("pitch correction time after a 5 ms pulse (ms)", 1e3 * time, 29.0, 8.0,
               "Whitehead et al. 2015: 29 ± 8 ms",
               f"hover preset, peak excursion {math.degrees(peak):.0f}°, back within 10 %")


def roll_correction(quick: bool) -> Row:
    # Beatus, Guckenheimer & Cohen 2015 (J. R. Soc. Interface 12:20150075): flies correct
    # roll perturbations of up to 100° within 30 ± 7 ms.
    time, peak = correction("roll", quick)
    return Row("roll correction time after a 5 ms pulse (ms)", 1e3 * time, 30.0, 7.0,
               "Beatus et al. 2015: 30 ± 7 ms",
               f"hover preset, peak excursion {math.degrees(peak):.0f}°, back within 10 %")


def pitch_correction_large(quick: bool) -> Row:
    # Whitehead et al. 2015 (J. Exp. Biol. 218:3508) knocked flies by up to 40° in pitch;
    # the 29 ± 8 ms correction is theirs (pitch_correction, above).
    time, peak, _ = pulse_correction(load("pitch_pulse").model_dump(mode="json"))
    return Row("pitch correction time after a ≈ 40° pulse (ms)", 1e3 * time, 29.0, 8.0,
               "Whitehead et al. 2015: 29 ± 8 ms, up to 40°",
               f"pitch_pulse preset (paper's chain), peak excursion {math.degrees(peak):.0f}°, "
               "back within 10 %")


SACCADE_START, SACCADE_DURATION = 0.1, 0.05  # s


def saccade(quick: bool) -> Row:
    # Fry, Sayaman & Dickinson 2003 (Science 300:495): free-flight saccades turn the fly by
    # ≈ 90° in under 50 ms.
    from flycore.analysis import wingbeat_average
    from flycore.scenario import validate
    from flycore.simulation import Simulation

    # The yaw-rate set-point: a half-sine over 50 ms whose integral is 90° (peak
    # π²/(4·0.05 s) = 49 rad/s, inside the set-point's ±50 rad/s range).
    t0, span = SACCADE_START, SACCADE_DURATION
    ts = t0 + np.linspace(0.0, span, 26)
    rate = math.pi**2 / (4 * span) * np.sin(np.pi * (ts - t0) / span)
    document = load("hover", duration=t0 + 3 * span).model_dump(mode="json")
    document["controller"]["angular_rate"]["setpoint_yaw_rate"] = {
        "kind": "table", "t": [0.0, *ts.tolist()], "value": [0.0, *rate.tolist()]}
    sim = Simulation(validate(document))
    sim.run()
    t = sim.recorder["t"]
    yaw = wingbeat_average(t, np.unwrap(sim.recorder["yaw"]), sim.scenario.kinematics.frequency)
    turn = math.degrees(np.interp(t0 + span, t, yaw) - np.interp(t0, t, yaw))
    roll = np.degrees(np.abs(sim.recorder["roll"][t >= t0]))
    bank = f"banks up to {roll.max():.0f}°" if roll.max() < 90 else "rolls past 90° (tumbles)"
    return Row("heading change 50 ms into a 90°-in-50-ms saccade command (°)", turn, 90.0,
               None, "Fry et al. 2003: ≈ 90° in < 50 ms",
               f"hover preset, yaw-rate set-point a half-sine; within 150 ms the fly {bank}")


def vs_tuning(quick: bool) -> Row:
    # Krapp & Hengstenberg (1996, Nature 384:463): each VS cell's local preferred directions
    # form the flow field of a self-rotation about a horizontal axis, so its response to
    # rotations about horizontal axes is a cosine of the angle from that axis. Measured on
    # the 2008 model's visual system (Buchner's eye, fsee2008 detectors, flycore.lptc):
    # rotations at 0.5 rad/s about 12 horizontal axes in a random-textured room, a cosine
    # fitted per cell, its peak compared with the cell's design axis.
    from flycore.lptc import HS_CELLS, VS_CELLS, column
    from flycore.motion_vision import DETECTOR_PRESETS, Vision, VisionParams
    from flycore.rotations import exp_so3
    from flycore.scene import BoxPrimitive, RandomTexture, Scene

    room = Scene(primitives=[BoxPrimitive(half_sizes=(1.0, 1.0, 1.0), inside=True,
                                          texture=RandomTexture(cell_size=0.2, seed=3,
                                                                grey_levels=True))])
    vision = Vision(room, VisionParams(face_size=32, **DETECTOR_PRESETS["fsee2008"]),
                    eye_map="buchner1971", lptc=True)
    vs = [column(c, side) for c in VS_CELLS for side in ("left", "right")]
    hs = [column(c, side) for c in HS_CELLS for side in ("left", "right")]

    def mean_response(axis) -> np.ndarray:
        vision.reset()
        rows = []
        for n in range(round(0.6 * vision.params.rate)):
            t = n / vision.params.rate
            out = vision.step(np.zeros(3), exp_so3(np.asarray(axis) * 0.5 * t))
            if t >= 0.2:
                rows.append([out[c] for c in vs + hs])
        return np.mean(rows, axis=0)

    angles = np.radians(np.arange(0.0, 360.0, 30.0))
    responses = np.array([mean_response((math.cos(a), math.sin(a), 0.0))
                          for a in angles])[:, :len(vs)]
    # HS cells: answer yaw, not pitch (± each, halved differences).
    yaw = (mean_response((0, 0, 1.0)) - mean_response((0, 0, -1.0)))[len(vs):]
    pitch = (mean_response((0, 1.0, 0)) - mean_response((0, -1.0, 0)))[len(vs):]
    hs_ratio = float(np.max(np.abs(pitch / yaw)))
    coef, *_ = np.linalg.lstsq(np.stack([np.cos(angles), np.sin(angles)], 1),
                               np.asarray(responses), rcond=None)
    design = {c.column: c.axis for c in vision.lptc.cells}
    worst = max(abs(np.angle(np.exp(1j * (math.atan2(coef[1, j], coef[0, j])
                                          - math.atan2(design[c][1], design[c][0])))))
                for j, c in enumerate(vs))
    return Row("HS/VS tuning: cos of the worst VS angle, fitted vs design preferred axis",
               math.cos(worst), 1.0, 1.0 - math.cos(math.radians(10.0)),
               "cosine tuning about horizontal axes: Krapp & Hengstenberg 1996",
               f"Buchner eye, fsee2008, 12 rotations at 0.5 rad/s in a textured room; "
               f"worst {math.degrees(worst):.1f}° (bound 10°); HS cells' pitch response "
               f"≤ {hs_ratio:.2f} of their yaw response")


COMPARISONS: tuple[Callable[[bool], Row], ...] = (
    tip_speed, reynolds, lift_over_weight, pitch_correction, roll_correction,
    pitch_correction_large, saccade, vs_tuning)


def run_validation(quick: bool = False, progress: Callable[[], None] | None = None
                   ) -> list[Row]:
    """Every comparison, in table order. `quick` shortens the tethered run (10 wingbeats,
    not 20); the pulse runs are short either way."""
    rows = []
    for compare in COMPARISONS:
        rows.append(compare(quick))
        if progress:
            progress()
    return rows


def format_table(rows: list[Row]) -> str:
    """The rows as a Markdown table (quantity, flycore, published, ratio, source, how);
    ✗ marks a flycore value outside the published spread."""
    lines = ["| quantity | flycore | published | ratio | source | how flycore's value is "
             "obtained |", "|---|---|---|---|---|---|"]
    for r in rows:
        pub = f"{r.published:.3g}" + (f" ± {r.spread:.2g}" if r.spread is not None else "")
        lines.append(f"| {r.quantity} | {r.flycore:.3g} | {pub} | {r.ratio:.2f}"
                     f"{'' if r.agrees else ' ✗'} | {r.source} | {r.note} |")
    return "\n".join(lines)
