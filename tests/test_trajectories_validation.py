"""Range checks of trajectory parameters: hostile values are ConfigErrors naming key, value and range;
the extremes of every range still give a finite reference on its path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosim.errors import ConfigError
from cosim.trajectories import (PathTrajectory, canonical_circle, from_gcode, from_spec, parse_gcode,
                                polyline, star)
from cosim.trajectories.path import ContourPath, Line


@pytest.mark.parametrize("spec, message", [
    ("circle:radius=inf", r"radius = inf .*from 1e-06 to 100 m"),
    ("circle:radius=nan", r"radius = nan .*from 1e-06 to 100 m"),
    ("circle:radius=101", r"radius = 101.0 .*from 1e-06 to 100 m"),
    ("circle:radius=9e-7", r"radius = 9e-07 .*from 1e-06 to 100 m"),
    ("circle:start_angle_deg=-inf", r"start_angle_deg = -inf .*from -3600 to 3600 deg"),
    ("circle:cx=nan", r"cx = nan .*from -100 to 100 m"),
    ("circle:cy=1e300", r"cy = 1e\+300 .*from -100 to 100 m"),
    ("line:angle_deg=inf", r"angle_deg = inf .*from -3600 to 3600 deg"),
    ("line:length=1e300", r"length = 1e\+300 .*from 1e-06 to 100 m"),
    ("line:x1=1e-300", r"length_m of the line .* = 1e-300 .*from 1e-06 to 100 m"),
    ("line:x0=-60,x1=60", r"length_m of the line .* = 120.0 .*from 1e-06 to 100 m"),
    ("line:y0=inf", r"y0 = inf .*from -100 to 100 m"),
    ("square:side=1e-300", r"side = 1e-300 .*from 1e-06 to 100 m"),
    ("rectangle:width=0.01,height=inf", r"height = inf .*from 1e-06 to 100 m"),
    ("star:points=inf", r"points = inf .*from 2 to 1000"),
    ("star:points=1001", r"points = 1001.0 .*from 2 to 1000"),
    ("star:points=2.5", r"points = 2.5 is not a whole number; allowed: an integer from 2 to 1000"),
    ("star:outer_radius=1e300", r"outer_radius = 1e\+300 .*from 1e-06 to 100 m"),
    ("star:inner_radius=0.03", r"inner_radius \(0.03\) < outer_radius_m \(0.02\)"),
    ("star:rotation_deg=nan", r"rotation_deg = nan .*from -3600 to 3600 deg"),
    ("eight:radius=1e300", r"radius = 1e\+300 .*from 1e-06 to 100 m"),
    ("circle:feed=inf", r"feed = inf .*from 1e-06 to 10 m/s"),
    ("circle:feed=10.5", r"feed = 10.5 .*from 1e-06 to 10 m/s"),
    ("circle:feed=1e-300", r"feed = 1e-300 .*from 1e-06 to 10 m/s"),
    ("circle:accel=1e300", r"accel = 1e\+300 .*from 0.001 to 1000 m/s\^2"),
    ("circle:accel=1e-300", r"accel = 1e-300 .*from 0.001 to 1000 m/s\^2"),
    ("square:jerk=1e-300", r"jerk = 1e-300 .*from 0.01 to 1e\+06 m/s\^3"),
    ("square:jerk=-inf", r"jerk = -inf .*from 0.01 to 1e\+06 m/s\^3"),
    ("square:jerk=nan", r"jerk = nan .*from 0.01 to 1e\+06 m/s\^3"),
    ("circle:dwell=inf", r"dwell = inf .*from 0 to 3600 s"),
    ("circle:dwell=-1e-9", r"dwell = -1e-09 .*from 0 to 3600 s"),
    ({"kind": "circle", "radius": float("inf")}, r"radius = inf"),
])
def test_a_value_out_of_range_is_refused_naming_key_value_and_range(spec, message):
    with pytest.raises(ConfigError, match=message):
        from_spec(spec)


@pytest.mark.parametrize("spec", [
    "circle:radius=1e-6,feed=1e-6,accel=1e-3",
    "circle:radius=100,feed=10,accel=1e-3,jerk=1e-2,dwell=3600",
    "circle:radius=100,cx=-100,cy=100,start_angle_deg=-3600,feed=10,accel=1000,jerk=1e6",
    "line:length=100,angle_deg=3600,feed=10,accel=1000,jerk=0.01,dwell=0",
    "line:length=1e-6,feed=1e-6,accel=1e-3,jerk=1e6",
    "line:x0=-50,y0=100,x1=50,y1=100",
    "square:side=1e-6,feed=10,accel=1000,jerk=1e6",
    "rectangle:width=100,height=1e-6,feed=1e-6",
    "star:points=2,outer_radius=100,inner_radius=1e-6",
    "star:points=1000,outer_radius=0.02,inner_radius=0.019,feed=0.2,accel=5,jerk=100",
    "eight:radius=1e-6,feed=10,accel=1000",
])
def test_the_extremes_of_the_ranges_give_a_finite_reference_on_the_path(spec):
    trajectory = from_spec(spec)
    t = np.linspace(0.0, 1.5 * trajectory.motion_end_s, 400)
    ref = trajectory.sample(t)
    fields = [getattr(ref, f) for f in ("x", "y", "vx", "vy", "ax", "ay", "tx", "ty")]
    assert all(np.isfinite(f).all() for f in fields)
    scale_m = max(1.0, float(np.max(np.abs(trajectory.start_point_m))))
    assert trajectory.contour_error_m(ref.x, ref.y).max() <= 1e-12 * scale_m + 1e-15
    feed = float(np.max(trajectory.programmed_feed_m_s))
    # The jerk smoothing differences arc lengths over T = 2 a / j (2 ns at the extremes): rounding
    # then costs up to ~1e-7 of the feed.
    assert np.hypot(ref.vx, ref.vy).max() <= feed * (1 + 1e-6)
    np.testing.assert_allclose(np.hypot(ref.tx, ref.ty), 1.0, atol=1e-12)


def test_a_whole_number_of_points_may_be_written_as_a_float():
    a, b = from_spec("star:points=6"), from_spec("star:points=6.0")
    assert a.describe() | {"spec": None} == b.describe() | {"spec": None}
    assert a.describe()["points"] == 6 and len(a.path.segments) == 12


def test_an_infinite_or_absent_jerk_means_no_jerk_limit():
    assert from_spec("circle:jerk=inf").jerk_m_s3 is None
    assert from_spec("circle:jerk=none").jerk_m_s3 is None
    assert from_spec("circle:jerk=50").jerk_m_s3 == 50.0


def test_the_canonical_circle_still_has_its_theoretical_timing():
    """Dwell 0.2 s, ramp v/a = 0.05 s over v²/2a = 1.25 mm, then the rest of 2π·20 mm at 50 mm/s."""
    circle = canonical_circle()
    expected_s = 0.2 + 0.05 + (2 * math.pi * 0.02 - 0.05**2 / 2) / 0.05
    assert circle.motion_end_s == pytest.approx(expected_s, rel=1e-12)
    assert circle.motion_start_s == 0.2 and circle.jerk_m_s3 is None


# -- the Python API --------------------------------------------------------------------------------

def test_constructors_check_their_parameters_too():
    path = ContourPath([Line((0.0, 0.0), (0.01, 0.0)), Line((0.01, 0.0), (0.01, 0.01))])
    with pytest.raises(ConfigError, match=r"feed_m_s of segment 2 = inf"):
        PathTrajectory(path, feed_m_s=[0.01, math.inf])
    with pytest.raises(ConfigError, match=r"accel_m_s2 = nan"):
        PathTrajectory(path, accel_m_s2=math.nan)
    with pytest.raises(ConfigError, match=r"the path is 1e-07 m long; it must be at least 1e-06 m"):
        PathTrajectory(ContourPath([Line((0.0, 0.0), (1e-7, 0.0))]))
    with pytest.raises(ConfigError, match=r"points = 3.5 is not a whole number"):
        star(points=3.5)
    with pytest.raises(ConfigError, match=r"cx = inf"):
        star(centre_m=(math.inf, 0.0))
    with pytest.raises(ConfigError, match=r"point 2 has y = nan; allowed: finite coordinates within ±100 m"):
        polyline([[0.0, 0.0], [0.01, math.nan], [0.02, 0.0]])


# -- files -----------------------------------------------------------------------------------------

@pytest.mark.parametrize("row, shown", [("inf,0.01", "'inf,0.01'"), ("0.01,nan", "'0.01,nan'"),
                                        ("1e300,0", "'1e300,0'"), ("0,-101", "'0,-101'")])
def test_a_csv_point_out_of_range_is_refused_with_its_line(tmp_path, row, shown):
    f = tmp_path / "points.csv"
    f.write_text(f"# a comment\nx,y\n0,0\n0.01,0\n{row}\n0,0.01\n")
    with pytest.raises(ConfigError, match=rf"points.csv line 5 \({shown}\): x, y must be finite "
                                          r"coordinates within ±100 m"):
        from_spec(str(f))


@pytest.mark.parametrize("program, message", [
    ("G21 G90\nG01 X10 F1000000000\n", r"line 2 \('G01 X10 F1000000000'\): the feed F1e\+09 "
                                       r"\(16666\.7 m/s\) is out of range; allowed: F0.06 to F600000 "
                                       r"\(1e-06 to 10 m/s\)"),
    ("G01 X10 F0.00001\n", r"line 1 .*the feed F1e-05 .* out of range"),
    ("G20 G01 X1 F30000\n", r"line 1 .*\(12\.7 m/s\) is out of range; allowed: F0\.00236"),
    ("G01 X10 F600\nG02 X20 Y0 R1" + "0" * 300 + "\n",
     r"line 2 \('G02 X20 Y0 R10+'\): the arc radius 1e\+300 \(1e\+297 m\) is out of range; allowed: "
     r"0\.001 to 100000 in program units \(1e-06 to 100 m\)"),
    ("G01 X10 F600\nG03 X10 Y0 I-1" + "0" * 300 + "\n", r"line 2 .*the arc radius 1e\+300"),
    ("G01 X0.0001 F600\nG03 X0.0001 Y0.0001 R0.00005\n",
     r"line 2 .*the arc radius 5e-05 \(5e-08 m\) is out of range"),
    ("G01 X1" + "0" * 300 + " F600\n", r"line 1 .*the end point \(1e\+297, 0\) m is out of range; "
                                       r"allowed: coordinates within ±100 m \(±100000 in program units\)"),
    ("G91 G01 X90000 F600\nX20000\n", r"line 2 .*the end point \(110, 0\) m is out of range"),
])
def test_a_gcode_value_out_of_range_is_refused_with_its_line(tmp_path, program, message):
    with pytest.raises(ConfigError, match=message):
        parse_gcode(program)
    f = tmp_path / "part.nc"
    f.write_text(program)
    with pytest.raises(ConfigError, match=r"part.nc line"):
        from_spec(str(f))


def test_gcode_rapid_start_and_default_feed_are_checked():
    with pytest.raises(ConfigError, match=r"rapid_m_s = 50"):
        from_gcode("G00 X10\n", rapid_m_s=50)
    with pytest.raises(ConfigError, match=r"x0 = inf"):
        from_gcode("G01 X10\n", start_m=(math.inf, 0.0))
    with pytest.raises(ConfigError, match=r"feed_m_s = 0"):
        parse_gcode("G01 X10\n", default_feed_m_s=0)
