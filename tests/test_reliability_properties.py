"""Property-based tests (hypothesis) of the parsers and the arithmetic every run depends on (issue 9):
configuration files, trajectory specifications and sampling, and the error metrics.

Properties the other test modules already check with hypothesis (the circle's start and end, the
eq. 12 under-read, chunked statistics) are not repeated.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cosim.metrics import statistics as metrics
from cosim.config import CONFIG_KEYS, load_config
from cosim.errors import ConfigError
from cosim.trajectories import from_spec

SETTINGS = settings(max_examples=60, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])

# ---------------------------------------------------------------------------------------------- config files

NUMBER_KEYS = ("step", "stop_time", "controller_sample_time", "timeout")
TABLE_KEYS = ("params", "controller_params", "nominal")
finite = st.floats(min_value=1e-6, max_value=1e3, allow_nan=False, allow_infinity=False)
names = st.from_regex(r"[A-Za-z][A-Za-z0-9_]{0,11}", fullmatch=True)
printable = st.text(st.characters(blacklist_categories=("Cs", "Cc")), max_size=5)


def toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else
                                                         ("inf" if value > 0 else "-inf"))
    if isinstance(value, int):
        return str(value)
    return json.dumps(value, ensure_ascii=False)  # a TOML basic string (printable text only)


def toml_document(top: dict, tables: dict) -> str:
    lines = [f"{key} = {toml_value(value)}" for key, value in top.items()]
    for name, table in tables.items():
        lines.append(f"[{name}]")
        lines += [f"{key} = {toml_value(value)}" for key, value in table.items()]
    return "\n".join(lines) + "\n"


@SETTINGS
@given(top=st.dictionaries(st.sampled_from(NUMBER_KEYS), st.one_of(finite, st.integers(1, 100)), max_size=4),
       strings=st.dictionaries(st.sampled_from(("controller", "trajectory", "scenario", "timeseries")),
                               st.text(alphabet="abcdefgh_:=.,0123456789", max_size=20), max_size=4),
       tables=st.dictionaries(st.sampled_from(TABLE_KEYS),
                              st.dictionaries(names, st.one_of(finite, st.booleans(), st.integers(-5, 5)),
                                              max_size=4), max_size=3),
       isolate=st.one_of(st.none(), st.booleans()))
def test_a_well_typed_config_reads_back_field_for_field(tmp_path, top, strings, tables, isolate):
    document = {**top, **strings, **({} if isolate is None else {"isolate": isolate})}
    path = tmp_path / "case.toml"
    path.write_text(toml_document(document, tables))
    fields = load_config(path)
    expected = {CONFIG_KEYS[key]: value for key, value in {**document, **tables}.items()}
    assert fields == expected


@SETTINGS
@given(key=names.filter(lambda k: k not in CONFIG_KEYS), value=st.one_of(finite, st.booleans(), printable))
def test_an_unknown_key_is_refused_with_a_hint(tmp_path, key, value):
    path = tmp_path / "case.toml"
    path.write_text(toml_document({"step": 0.001, key: value}, {}))
    with pytest.raises(ConfigError, match=rf"unknown key {key!r}\.( Did you mean '\w+'\?| Known keys: )"):
        load_config(path)


@SETTINGS
@given(key=st.sampled_from(NUMBER_KEYS + TABLE_KEYS + ("isolate",)),
       value=st.one_of(printable, st.lists(st.integers(), max_size=2)))
def test_a_number_table_or_switch_of_another_type_is_refused(tmp_path, key, value):
    path = tmp_path / "case.toml"
    path.write_text(f"{key} = {toml_value(value)}\n")
    with pytest.raises(ConfigError, match=key):
        load_config(path)


@SETTINGS
@given(text=st.one_of(st.text(max_size=80), st.binary(max_size=80).map(lambda b: b.decode("latin-1"))))
def test_any_text_is_read_or_refused_as_config_never_crashes(tmp_path, text):
    path = tmp_path / "case.toml"
    path.write_bytes(text.encode("utf-8", "surrogatepass"))
    try:
        fields = load_config(path)
    except ConfigError:
        return
    assert set(fields) <= set(CONFIG_KEYS.values())


# ---------------------------------------------------------------------------------------------- trajectories

lengths = st.floats(min_value=0.002, max_value=0.2)
feeds = st.floats(min_value=0.005, max_value=0.2)
accels = st.floats(min_value=0.2, max_value=5.0)
specs = st.one_of(
    st.builds(lambda r, f, a, d: f"circle:radius={r!r},feed={f!r},accel={a!r},direction={d}", lengths, feeds,
              accels, st.sampled_from(["ccw", "cw"])),
    st.builds(lambda s, f, a: f"square:side={s!r},feed={f!r},accel={a!r}", lengths, feeds, accels),
    st.builds(lambda w, h, f: f"rectangle:width={w!r},height={h!r},feed={f!r}", lengths, lengths, feeds),
    st.builds(lambda n, o, f: f"star:points={n},outer_radius={o!r},inner_radius={o / 2!r},feed={f!r}",
              st.integers(3, 7), lengths, feeds),
    st.builds(lambda r, f: f"eight:radius={r!r},feed={f!r}", lengths, feeds),
    st.builds(lambda length, ang, f: f"line:length={length!r},angle_deg={ang!r},feed={f!r}", lengths,
              st.floats(-180, 180), feeds),
)


@SETTINGS
@given(spec=specs, seed=st.integers(0, 2**32 - 1), cuts=st.lists(st.integers(1, 199), max_size=4))
def test_sampling_in_chunks_and_in_any_order_gives_the_same_reference(spec, seed, cuts):
    trajectory = from_spec(spec)
    t = np.random.default_rng(seed).uniform(0.0, 1.2 * trajectory.motion_end_s, 200)
    whole = trajectory.sample(t)
    order = np.argsort(t)
    shuffled = trajectory.sample(t[order])
    pieces = [trajectory.sample(part) for part in np.split(t, sorted(set(cuts)))]
    for field in ("x", "y", "vx", "vy", "ax", "ay", "tx", "ty"):
        reference = getattr(whole, field)
        np.testing.assert_allclose(getattr(shuffled, field), reference[order], rtol=0, atol=1e-15)
        np.testing.assert_allclose(np.concatenate([getattr(p, field) for p in pieces]), reference, rtol=0,
                                   atol=1e-15)


@SETTINGS
@given(spec=specs)
def test_the_reference_lies_on_its_own_path_with_a_unit_tangent_and_at_most_the_feed(spec):
    trajectory = from_spec(spec)
    t = np.linspace(0.0, trajectory.motion_end_s, 400)
    ref = trajectory.sample(t)
    assert trajectory.contour_error_m(ref.x, ref.y).max() < 1e-9
    np.testing.assert_allclose(np.hypot(ref.tx, ref.ty), 1.0, atol=1e-12)
    feed = float(spec.split("feed=")[1].split(",")[0])
    assert np.hypot(ref.vx, ref.vy).max() <= feed * (1 + 1e-9)


HOSTILE_SPECS = ["circle:radius=inf", "line:angle_deg=inf", "star:points=inf", "eight:radius=1e300",
                 "square:side=1e-300", "line:x1=1e-300", "square:jerk=1e-300"]


@pytest.mark.parametrize("spec", HOSTILE_SPECS)
def test_hostile_trajectory_values_are_refused_as_config_errors(spec):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        with pytest.raises(ConfigError):
            from_spec(spec).sample(np.linspace(0.0, 1.0, 5))


spec_words = st.builds(
    lambda kind, items: kind + (":" + ",".join(f"{k}={v}" for k, v in items) if items else ""),
    st.sampled_from(["circle", "line", "square", "rectangle", "star", "eight", "8", "rect", "circel", "", "x.txt"]),
    st.lists(st.tuples(st.sampled_from(["radius", "feed", "accel", "jerk", "dwell", "cx", "side", "width", "points",
                                        "outer_radius", "inner_radius", "length", "angle_deg", "x1", "direction",
                                        "radius_m", "feed_m_s", "raduis", "", "=", "r"]),
                       st.sampled_from(["0", "-1", "0.01", "0.5", "3", "2.5", "abc", "", "cw", "none", "nan", "-0"])),
             max_size=4))


@SETTINGS
@given(spec=spec_words)
def test_a_mistyped_spec_is_refused_as_config_never_crashes(spec):
    """Typos, wrong kinds, missing or non-numeric values, zero, negative and NaN: ConfigError or a usable path."""
    try:
        trajectory = from_spec(spec)
    except ConfigError:
        return
    ref = trajectory.sample(np.linspace(0.0, trajectory.motion_end_s, 50))
    assert np.isfinite(ref.x).all() and np.isfinite(ref.y).all()


# ---------------------------------------------------------------------------------------------- metrics

coordinates = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False)
points = st.lists(st.tuples(coordinates, coordinates, coordinates, coordinates), min_size=1, max_size=50).map(
    lambda rows: np.array(rows).T)


@SETTINGS
@given(p=points, angle=st.floats(0, 2 * math.pi), shift=st.tuples(coordinates, coordinates))
def test_tracking_error_is_a_distance(p, angle, shift):
    x_ref, y_ref, x, y = p
    e = metrics.tracking_error_m(x_ref, y_ref, x, y)
    assert (e >= 0).all()
    np.testing.assert_array_equal(e, metrics.tracking_error_m(x, y, x_ref, y_ref))  # symmetric
    c, s = math.cos(angle), math.sin(angle)
    moved = [c * a - s * b + shift[0] for a, b in ((x_ref, y_ref), (x, y))], \
            [s * a + c * b + shift[1] for a, b in ((x_ref, y_ref), (x, y))]
    np.testing.assert_allclose(metrics.tracking_error_m(moved[0][0], moved[1][0], moved[0][1], moved[1][1]), e,
                               atol=1e-12)  # invariant under rotation and translation
    assert (metrics.tracking_error_m(x, y, x, y) == 0).all()


@SETTINGS
@given(p=points, theta=st.floats(-math.pi, math.pi))
def test_the_estimate_is_the_normal_component_of_the_tracking_error(p, theta):
    """|eq. 12| <= e_t, and eq. 12 squared plus the tangential component squared is e_t squared."""
    x_ref, y_ref, x, y = p
    tx, ty = np.full_like(x, math.cos(theta)), np.full_like(x, math.sin(theta))
    estimate = metrics.contour_error_estimate_m(x_ref, y_ref, x, y, tx, ty)
    e_t = metrics.tracking_error_m(x_ref, y_ref, x, y)
    tangential = (x_ref - x) * tx + (y_ref - y) * ty
    assert (np.abs(estimate) <= e_t + 1e-15).all()
    np.testing.assert_allclose(estimate**2 + tangential**2, e_t**2, atol=1e-14)


@SETTINGS
@given(radius=st.floats(0.001, 0.5), phase=st.floats(0, 2 * math.pi), actual=points,
       centre=st.tuples(coordinates, coordinates))
def test_exact_circle_contour_error_never_exceeds_the_tracking_error(radius, phase, actual, centre):
    """The same-time reference point lies on the path, so the nearest path point is no farther."""
    x, y = actual[2], actual[3]
    angle = phase + np.linspace(0, 2 * math.pi, x.size, endpoint=False)
    x_ref, y_ref = centre[0] + radius * np.cos(angle), centre[1] + radius * np.sin(angle)
    contour = metrics.circle_contour_error_m(x, y, radius, centre)
    assert (contour >= 0).all()
    assert (contour <= metrics.tracking_error_m(x_ref, y_ref, x, y) + 1e-12).all()
    on_path = metrics.circle_contour_error_m(x_ref, y_ref, radius, centre)
    assert on_path.max() < 1e-12
