"""What a scenario from a client costs, and the bounds a server puts on it: one estimate
for a headless run and for the live session, with the compound eye counted.

Work is counted in physics steps. A vision frame costs as many steps as its cubemap
render and weight map take, which grow with the face's pixels (and the render with the
scene's primitives): measured in docs/benchmarks.md (2026-12-14), a frame of 64² faces
costs render 90 µs + optics 151 µs + motion 6.5 µs + stripe 1.4 µs against a 9.9 µs
plant step — about 25 steps.
"""

from __future__ import annotations

from .schemas import MAX_ADVANCE, MAX_ROWS, MAX_STEPS

PLANT_STEP_US = 9.9  # µs, docs/benchmarks.md (plant step)
RENDER_US, OPTICS_US, REST_US = 90.0, 151.0, 7.9  # µs a frame at 64² faces (same table)
RENDER_PRIMITIVES = 4  # the benchmark scene's primitives (a ground and walls)


class CostError(ValueError):
    """Too much work or memory; `field` names the setting that asks for it."""

    def __init__(self, message: str, field: str):
        super().__init__(message)
        self.field = field


def frame_steps(scenario) -> float:
    """One vision frame of the scenario, in physics steps (0 without vision in the loop)."""
    if not scenario.sensors.vision or scenario.scene is None:
        return 0.0
    primitives = len(scenario.build_scene().primitives)
    pixels = (scenario.vision.face_size / 64) ** 2
    render = RENDER_US * max(1.0, primitives / RENDER_PRIMITIVES)
    return ((render + OPTICS_US) * pixels + REST_US) / PLANT_STEP_US


def work(scenario, duration: float) -> tuple[float, str]:
    """The physics-step equivalents of `duration` s of the scenario, and the setting that
    dominates them (``dt`` or ``vision.rate``)."""
    steps = duration / scenario.dt
    frames = duration * scenario.vision.rate * frame_steps(scenario)
    return steps + frames, "dt" if steps >= frames else "vision.rate"


def check_run(scenario) -> None:
    """A headless run: its whole duration's work and its rows are bounded."""
    total, field = work(scenario, scenario.duration)
    field = "duration" if field == "dt" else field
    if total > MAX_STEPS:
        raise CostError(f"{field}: {scenario.duration} s at dt = {scenario.dt} s"
                        + _vision(scenario) + f" is {total:.3g} physics steps' work; a run "
                        f"may take at most {MAX_STEPS:.3g}", field)
    rows = scenario.duration / _interval(scenario)
    if rows > MAX_ROWS:
        raise CostError(f"record.interval: {scenario.duration} s every "
                        f"{scenario.record.interval} s is {rows:.3g} rows; a run may record "
                        f"at most {MAX_ROWS:.3g}", "record.interval")


def check_live(scenario, window: float) -> None:
    """The live session: the longest advance (MAX_ADVANCE) is bounded like a run, and the
    ring of `window` s of rows like a run's recording."""
    total, field = work(scenario, MAX_ADVANCE)
    if total > MAX_STEPS:
        raise CostError(f"{field}: {MAX_ADVANCE:g} s of this scenario (dt = {scenario.dt} s"
                        + _vision(scenario) + f") is {total:.3g} physics steps' work; the live "
                        f"session takes at most {MAX_STEPS:.3g} per {MAX_ADVANCE:g} s", field)
    rows = window / _interval(scenario)
    if rows > MAX_ROWS:
        raise CostError(f"record.interval: the live window of {window:g} s every "
                        f"{scenario.record.interval} s is {rows:.3g} rows; the live ring holds "
                        f"at most {MAX_ROWS:.3g} (record less often, or start the server with "
                        "a shorter --window)", "record.interval")


def _interval(scenario) -> float:
    """The recorder's real interval: a row a step at most."""
    return max(scenario.record.interval, scenario.dt)


def _vision(scenario) -> str:
    if not frame_steps(scenario):
        return ""
    return (f", vision at {scenario.vision.rate:g} Hz on {scenario.vision.face_size}² "
            "faces")
