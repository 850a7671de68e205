"""Property-based tests (hypothesis): inside the documented ranges no NaN comes out of
the schema or the numerical blocks; outside them the error names the field."""

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pydantic import BaseModel

from flycore.aero import body_wrench
from flycore.plant import Plant
from flycore.rotations import rotation_from_euler
from flycore.scenario import Scenario, ScenarioError, validate
from flycore.wind import MAX_SPEED, Wind, wind_velocity

FAST = settings(max_examples=40, deadline=None, suppress_health_check=list(HealthCheck))
speeds = st.floats(-MAX_SPEED, MAX_SPEED)
vectors = st.tuples(speeds, speeds, speeds)


def bounded_fields(model: type[BaseModel], prefix: str = ""):
    """(dotted path, lower, upper) of every float field with both bounds, recursively
    through nested models — the ranges the schema documents."""
    for name, info in model.model_fields.items():
        path = f"{prefix}{name}"
        ann = info.annotation
        if isinstance(ann, type) and issubclass(ann, BaseModel):
            yield from bounded_fields(ann, path + ".")
            continue
        if ann is not float:
            continue
        los = [getattr(m, k) for m in info.metadata for k in ("ge", "gt")
               if getattr(m, k, None) is not None]
        his = [getattr(m, k) for m in info.metadata for k in ("le", "lt")
               if getattr(m, k, None) is not None]
        if los and his:
            yield path, float(los[0]), float(his[0])


FIELDS = list(bounded_fields(Scenario))


def document_with(path: str, value) -> dict:
    """A scenario document that sets only the dotted `path` to `value`."""
    doc: dict = {}
    node = doc
    *parents, leaf = path.split(".")
    for key in parents:
        node = node.setdefault(key, {})
    node[leaf] = value
    return doc


def test_the_schema_documents_ranges_for_its_numbers():
    print(f"{len(FIELDS)} bounded float fields, e.g. {FIELDS[:3]}")
    assert len(FIELDS) > 30


@FAST
@given(st.sampled_from(FIELDS), st.floats(0, 1), st.sampled_from([1, -1]))
def test_values_outside_a_fields_range_are_refused_naming_it(field, frac, side):
    path, lo, hi = field
    span = max(hi - lo, 1e-9)
    value = hi + (1 + frac) * span if side > 0 else lo - (1 + frac) * span
    doc = document_with(path, value)
    with pytest.raises(ScenarioError) as err:
        validate(doc)
    assert path in str(err.value)


@FAST
@given(st.sampled_from(FIELDS), st.sampled_from([math.nan, math.inf, -math.inf]))
def test_non_finite_values_are_refused_naming_the_field(field, value):
    path = field[0]
    doc = document_with(path, value)
    with pytest.raises(ScenarioError) as err:
        validate(doc)
    assert path in str(err.value)


@FAST
@given(st.lists(st.tuples(st.floats(0, 10), vectors), max_size=8), st.floats(0, 20),
       st.tuples(st.floats(-100, 100), st.floats(-100, 100), st.floats(-100, 100)), vectors)
def test_step_gusts_add_up_after_their_onsets(gusts, t, position, steady):
    wind = Wind(steady=steady, gusts=[{"kind": "step", "start": s, "velocity": v}
                                      for s, v in gusts])
    got = wind_velocity(wind.compile(), t, np.array(position))
    expected = np.array(steady) + sum((np.array(v) for s, v in gusts if t >= s), np.zeros(3))
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, expected, atol=1e-12)


@FAST
@given(st.floats(-math.pi, math.pi), st.floats(-1.5, 1.5), st.floats(-math.pi, math.pi),
       vectors, vectors)
def test_the_body_model_is_finite_and_opposes_the_airflow(roll, pitch, yaw, v, wind):
    rot = rotation_from_euler(roll, pitch, yaw)
    force, moment = body_wrench(rot, np.array(v), np.array(wind), 1.2, 0.6, 1.2, 1.8e-6,
                                2.5e-3, np.zeros(4), np.zeros(4))
    assert np.all(np.isfinite(force)) and np.all(np.isfinite(moment))
    air = np.array(v) - np.array(wind)  # the body's velocity through the air
    assert force @ air <= 1e-18  # drag never pushes along the motion through the air


@settings(max_examples=8, deadline=None, suppress_health_check=list(HealthCheck))
@given(st.floats(-60, 60), st.floats(-30, 30), st.floats(-180, 180),
       st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)),
       st.floats(0, 0.999))
def test_the_plant_stays_finite_from_any_documented_start(pitch, roll, heading, v, phase):
    s = Scenario(initial={"body_angle_deg": pitch, "roll_deg": roll, "heading_deg": heading,
                          "velocity": v, "wing_phase": phase})
    plant = Plant(s)
    plant.step(200)  # one wingbeat
    state = plant.state()
    assert all(math.isfinite(x) for x in state.values()), state
