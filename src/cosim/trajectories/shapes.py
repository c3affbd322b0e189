"""Reference trajectories: a :class:`ContourPath` travelled with a :class:`FeedProfile`.

Every trajectory starts at rest at its start point, dwells there for ``dwell_s``, then moves with
the feed ramped under the acceleration limit (and the jerk limit, if given). Sharp corners are
passed with an exact stop (the feed goes to zero), so the axis accelerations stay bounded.

After one pass (``motion_end_s``):

* an open path (line, polyline, G-code) holds its end point, at rest;
* a closed path without corners and with one feed (circle, figure eight) keeps going round at the
  feed without stopping;
* any other closed path (square, star, closed polyline) stops at its start point at the end of
  the pass, exactly as at its corners, and repeats the pass: the motion is periodic with period
  ``motion_end_s - motion_start_s``.
"""

from __future__ import annotations

import logging
import math
from typing import Sequence

import numpy as np

from cosim.values import not_a_regular_file
from cosim.errors import ConfigError
from cosim.trajectories.base import ReferenceSamples, Trajectory
from cosim.trajectories.limits import (COORDINATE_LIMIT_M, LENGTH_RANGE_M, STAR_POINTS_RANGE,
                                       check_accel, check_angle, check_count, check_dwell,
                                       check_feed, check_jerk, check_length, check_point,
                                       first_bad_coordinate)
from cosim.trajectories.path import Arc, ContourPath, Line, Segment
from cosim.trajectories.profile import FeedProfile

log = logging.getLogger(__name__)

#: Default feed of every shape [m/s] (3000 mm/min).
DEFAULT_FEED_M_S = 0.05
#: Default path acceleration limit [m/s²].
DEFAULT_ACCEL_M_S2 = 1.0
#: Default jerk limit [m/s³] (a finishing value of machine-tool interpolators; ``None`` = trapezoidal feed).
DEFAULT_JERK_M_S3 = 100.0
#: Where the curvature changes at a tangent-continuous junction, the feed is capped so that the normal
#: acceleration steps by at most ``jerk × ACCEL_STEP_TIME_S`` [s] (no cap without a jerk limit).
ACCEL_STEP_TIME_S = 0.01
#: Default dwell at the start point before the motion [s].
DEFAULT_DWELL_S = 0.2
#: Junctions whose tangent turns by more than this are exact stops [rad].
CORNER_TOLERANCE_RAD = 1e-6


class PathTrajectory(Trajectory):
    """A path of lines and arcs travelled from rest under feed, acceleration and jerk limits.

    Parameters
    ----------
    path : ContourPath
        The geometry.
    feed_m_s : float or sequence of float
        Programmed feed [m/s], one value or one per segment of ``path`` (G-code's F words).
    accel_m_s2 : float
        Path acceleration limit [m/s²]. On arcs the feed is also capped at ``sqrt(accel * R)``
        so that the normal (centripetal) acceleration stays below the limit too.
    jerk_m_s3 : float or None
        Jerk limit [m/s³], ``None`` for a trapezoidal feed profile.
    dwell_s : float
        Rest at the start point before the motion [s].
    name : str
        Short name recorded in ``summary.json``.
    parameters : dict, optional
        The shape's parameters (SI units), recorded by :meth:`describe`.

    Raises
    ------
    cosim.errors.ConfigError
        A feed, acceleration, jerk or dwell outside the ranges of
        :mod:`cosim.trajectories.limits`, or a path shorter than 1 µm.

    Notes
    -----
    The limits bound the path (tangential) acceleration and, on arcs, the normal acceleration
    separately; their vector sum can exceed ``accel`` by up to a factor sqrt(2) while the feed
    ramps on an arc (0.8 % on the canonical circle). Where the curvature changes abruptly (line to
    tangent arc, the crossing of the figure eight) the axis accelerations step by ``v² / R`` even
    with a jerk limit; with a jerk limit the feed entering an arc can exceed the arc's cap by at
    most ``accel * T / 2`` (``T = 2 accel / jerk``), since the smoothing averages the feed over
    ``T``.
    """

    #: The spec this trajectory was made from (set by :func:`cosim.trajectories.from_spec`).
    spec: str | dict | None = None

    def __init__(self, path: ContourPath, feed_m_s: float | Sequence[float] = DEFAULT_FEED_M_S,
                 accel_m_s2: float = DEFAULT_ACCEL_M_S2, jerk_m_s3: float | None = DEFAULT_JERK_M_S3,
                 dwell_s: float = DEFAULT_DWELL_S, name: str = "path",
                 parameters: dict | None = None) -> None:
        if np.ndim(feed_m_s) == 0:
            check_feed("feed_m_s", feed_m_s)
        feeds = np.broadcast_to(np.asarray(feed_m_s, dtype=float), (len(path.segments),)).copy()
        for i, feed in enumerate(feeds):
            check_feed(f"feed_m_s of segment {i + 1}", float(feed))
        check_accel("accel_m_s2", accel_m_s2)
        check_jerk("jerk_m_s3", jerk_m_s3)
        check_dwell("dwell_s", dwell_s)
        _require(path.length_m >= LENGTH_RANGE_M[0],
                 f"the path is {path.length_m:g} m long; it must be at least {LENGTH_RANGE_M[0]:g} m")
        self.path = path
        self.name = name
        self.closed = path.closed
        self.programmed_feed_m_s = feeds
        self.accel_m_s2 = float(accel_m_s2)
        self.jerk_m_s3 = None if jerk_m_s3 is None else float(jerk_m_s3)
        self.dwell_s = float(dwell_s)
        self._parameters = dict(parameters or {})
        limits = feeds.copy()
        for i, seg in enumerate(path.segments):
            if isinstance(seg, Arc):
                limits[i] = min(limits[i], math.sqrt(self.accel_m_s2 * seg.radius_m))
        self.feed_limits_m_s = limits
        self.capped_segments = [i for i in range(len(feeds)) if limits[i] < feeds[i] * (1.0 - 1e-12)]
        corners = path.corner_angles_rad() > CORNER_TOLERANCE_RAD
        stops = corners.copy()
        stops[-1] = True  # the end of the pass, unless the path cruises through (below)
        self.accel_step_m_s2 = (None if self.jerk_m_s3 is None else self.jerk_m_s3 * ACCEL_STEP_TIME_S)
        jumps = path.curvature_jumps_1_m()
        with np.errstate(divide="ignore"):
            caps = (np.full(len(jumps), np.inf) if self.accel_step_m_s2 is None
                    else np.where(jumps > 0, np.sqrt(self.accel_step_m_s2 / np.maximum(jumps, 1e-300)), np.inf))
        self.cruises_through = bool(path.closed and not corners.any()
                                    and np.all(limits == limits[0]) and np.all(caps >= limits[0]))
        if self.cruises_through:
            stops[:] = False
        self.profile = FeedProfile(path.lengths_m, limits, stops, self.accel_m_s2,
                                   self.jerk_m_s3, start_s=self.dwell_s,
                                   cruise_forever=self.cruises_through, junction_limits_m_s=caps)
        if self.capped_segments:
            log.warning("%s", self.feed_cap_message())

    def feed_cap_message(self) -> str | None:
        """What the arc cap ``sqrt(accel R)`` did to the programmed feed, or None if it did not apply."""
        if not self.capped_segments:
            return None
        worst = min(self.capped_segments, key=lambda i: self.feed_limits_m_s[i] / self.programmed_feed_m_s[i])
        radius = self.path.segments[worst].radius_m
        feed, cap = float(self.programmed_feed_m_s[worst]), float(self.feed_limits_m_s[worst])
        return (f"trajectory {self.name}: the feed {feed:g} m/s is capped at sqrt(accel * R) = {cap:.4g} m/s on "
                f"{len(self.capped_segments)} arc(s) (smallest ratio on R = {radius * 1e3:g} mm at accel = "
                f"{self.accel_m_s2:g} m/s^2), so that the centripetal acceleration stays within accel; "
                f"for the full feed raise accel to {feed * feed / radius:.4g} m/s^2 or more "
                f"(add accel={_round_up(feed * feed / radius):g} to the trajectory spec)")

    def achieved_feed_m_s(self) -> float:
        """The highest path speed of one pass [m/s] (below the programmed feed where a cap or a short segment holds it)."""
        t = np.linspace(self.motion_start_s, self.motion_end_s, 4001)
        return float(np.max(self.profile.evaluate(t).v))

    # -- Trajectory API ---------------------------------------------------------------------------
    @property
    def start_point_m(self) -> tuple[float, float]:
        return tuple(float(c) for c in self.path.start_point_m)

    @property
    def motion_start_s(self) -> float:
        return self.dwell_s

    @property
    def motion_end_s(self) -> float:
        return float(self.profile.motion_end_s)

    @property
    def length_m(self) -> float:
        """Length of one pass of the path [m]."""
        return self.path.length_m

    def sample(self, t_s: np.ndarray) -> ReferenceSamples:
        t = np.asarray(t_s, dtype=float)
        if self.closed and not self.cruises_through:
            period = self.motion_end_s - self.motion_start_s
            later = t > self.motion_end_s
            t = np.where(later, self.motion_start_s + np.mod(t - self.motion_start_s, period), t)
        feed = self.profile.evaluate(t)
        geo = self.path.evaluate(feed.s)
        nx, ny = -geo.ty, geo.tx
        normal_accel = feed.v**2 * geo.curvature_1_m
        return ReferenceSamples(
            x=geo.x, y=geo.y,
            vx=feed.v * geo.tx, vy=feed.v * geo.ty,
            ax=feed.a * geo.tx + normal_accel * nx, ay=feed.a * geo.ty + normal_accel * ny,
            tx=geo.tx, ty=geo.ty,
        )

    def contour_error_m(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        return self.path.distance_m(x_m, y_m)

    def describe(self) -> dict:
        feeds = sorted({float(f) for f in np.ravel(self.programmed_feed_m_s)})  # not np.unique: it imports numpy.ma
        return {
            "name": self.name,
            **self._parameters,
            "feed_m_s": feeds[0] if len(feeds) == 1 else feeds,
            "feed_achieved_m_s": self.achieved_feed_m_s(),
            "feed_capped_arcs": len(self.capped_segments),
            "accel_m_s2": self.accel_m_s2,
            "jerk_m_s3": self.jerk_m_s3,
            "accel_step_m_s2": self.accel_step_m_s2,
            "dwell_s": self.dwell_s,
            "closed": self.closed,
            "length_m": self.length_m,
            "segments": len(self.path.segments),
            "start_point_m": list(self.start_point_m),
            "motion_start_s": self.motion_start_s,
            "motion_end_s": self.motion_end_s,
            **({"spec": self.spec} if self.spec is not None else {}),
        }


def _round_up(value: float, digits: int = 3) -> float:
    """``value`` rounded up to ``digits`` significant digits (a value that is already round stays)."""
    scale = 10.0 ** (math.floor(math.log10(value)) - digits + 1)
    return math.ceil(value / scale * (1.0 - 1e-9)) * scale


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ConfigError(f"trajectory: {message}")


def _direction_sign(direction: str) -> float:
    d = str(direction).strip().lower()
    if d in ("ccw", "counterclockwise", "counter-clockwise", "+1", "1"):
        return 1.0
    if d in ("cw", "clockwise", "-1"):
        return -1.0
    raise ConfigError(f"trajectory: direction must be 'ccw' or 'cw', not {direction!r}")


# -- shapes -------------------------------------------------------------------------------------
def circle(radius_m: float = 0.02, centre_m: tuple[float, float] = (0.0, 0.0),
           feed_m_s: float = DEFAULT_FEED_M_S, start_angle_deg: float = 0.0,
           direction: str = "ccw", dwell_s: float = DEFAULT_DWELL_S,
           accel_m_s2: float = DEFAULT_ACCEL_M_S2, jerk_m_s3: float | None = DEFAULT_JERK_M_S3) -> PathTrajectory:
    """A full circle starting at polar angle ``start_angle_deg`` about ``centre_m``.

    Parameters are in SI units: radius and centre [m], feed [m/s], acceleration [m/s²], jerk
    [m/s³], dwell [s]; ``direction`` is ``"ccw"`` or ``"cw"``.
    """
    check_length("radius_m", radius_m)
    check_point("centre_m", centre_m, ("cx", "cy"))
    check_angle("start_angle_deg", start_angle_deg)
    sign = _direction_sign(direction)
    arc = Arc(tuple(map(float, centre_m)), float(radius_m), math.radians(start_angle_deg),
              sign * 2 * math.pi)
    params = {"kind": "circle", "radius_m": float(radius_m), "centre_m": list(map(float, centre_m)),
              "start_angle_deg": float(start_angle_deg), "direction": "ccw" if sign > 0 else "cw"}
    return PathTrajectory(ContourPath([arc], closed=True), feed_m_s, accel_m_s2, jerk_m_s3,
                          dwell_s, name="circle", parameters=params)


def canonical_circle() -> PathTrajectory:
    """docs/reference.md's circle: R 20 mm about (0, 0), 50 mm/s, CCW from (R, 0), 0.2 s dwell, 1 m/s²."""
    return circle(radius_m=0.02, centre_m=(0.0, 0.0), feed_m_s=0.05, start_angle_deg=0.0,
                  direction="ccw", dwell_s=0.2, accel_m_s2=1.0, jerk_m_s3=None)


def line(length_m: float = 0.05, angle_deg: float = 0.0, start_m: tuple[float, float] = (0.0, 0.0),
         end_m: tuple[float, float] | None = None, feed_m_s: float = DEFAULT_FEED_M_S,
         dwell_s: float = DEFAULT_DWELL_S, accel_m_s2: float = DEFAULT_ACCEL_M_S2,
         jerk_m_s3: float | None = DEFAULT_JERK_M_S3) -> PathTrajectory:
    """A straight line from ``start_m``: ``length_m`` at ``angle_deg``, or to ``end_m`` if given [m]."""
    start = check_point("start_m", start_m, ("x0", "y0"))
    if end_m is None:
        check_length("length_m", length_m)
        check_angle("angle_deg", angle_deg)
        a = math.radians(angle_deg)
        end = (start[0] + length_m * math.cos(a), start[1] + length_m * math.sin(a))
    else:
        end = check_point("end_m", end_m, ("x1", "y1"))
        _require(math.dist(start, end) > 0, "the line's end must differ from its start")
        check_length(f"length_m of the line from {start} to {end}", math.dist(start, end))
    params = {"kind": "line", "start_m": list(start), "end_m": list(end),
              "angle_deg": math.degrees(math.atan2(end[1] - start[1], end[0] - start[0]))}
    return PathTrajectory(ContourPath([Line(start, end)]), feed_m_s, accel_m_s2, jerk_m_s3,
                          dwell_s, name="line", parameters=params)


def rectangle(width_m: float = 0.04, height_m: float = 0.04,
              centre_m: tuple[float, float] = (0.0, 0.0), direction: str = "ccw",
              feed_m_s: float = DEFAULT_FEED_M_S, dwell_s: float = DEFAULT_DWELL_S,
              accel_m_s2: float = DEFAULT_ACCEL_M_S2,
              jerk_m_s3: float | None = DEFAULT_JERK_M_S3) -> PathTrajectory:
    """A rectangle with sharp corners (exact stops), from its lower-left corner [m]."""
    check_length("width_m", width_m)
    check_length("height_m", height_m)
    cx, cy = check_point("centre_m", centre_m, ("cx", "cy"))
    w, h = width_m / 2, height_m / 2
    corners = [(cx - w, cy - h), (cx + w, cy - h), (cx + w, cy + h), (cx - w, cy + h)]
    if _direction_sign(direction) < 0:
        corners = [corners[0]] + corners[:0:-1]
    params = {"kind": "rectangle", "width_m": float(width_m), "height_m": float(height_m),
              "centre_m": [cx, cy], "direction": str(direction).lower()}
    return _polygon(corners, feed_m_s, dwell_s, accel_m_s2, jerk_m_s3, "rectangle", params)


def square(side_m: float = 0.04, **kwargs) -> PathTrajectory:
    """A square with sharp corners; see :func:`rectangle` for the other parameters."""
    check_length("side_m", side_m)
    traj = rectangle(width_m=side_m, height_m=side_m, **kwargs)
    traj.name = "square"
    traj._parameters.update(kind="square", side_m=float(side_m))
    return traj


def star(points: int = 5, outer_radius_m: float = 0.02, inner_radius_m: float = 0.008,
         centre_m: tuple[float, float] = (0.0, 0.0), rotation_deg: float = 90.0,
         feed_m_s: float = DEFAULT_FEED_M_S, dwell_s: float = DEFAULT_DWELL_S,
         accel_m_s2: float = DEFAULT_ACCEL_M_S2, jerk_m_s3: float | None = DEFAULT_JERK_M_S3) -> PathTrajectory:
    """A star polygon (``2 * points`` corners, all exact stops), from the tip at ``rotation_deg``."""
    check_count("points", points, *STAR_POINTS_RANGE)
    check_length("outer_radius_m", outer_radius_m)
    check_length("inner_radius_m", inner_radius_m)
    _require(inner_radius_m < outer_radius_m, f"need inner_radius_m ({inner_radius_m!r}) < "
                                              f"outer_radius_m ({outer_radius_m!r})")
    check_angle("rotation_deg", rotation_deg)
    cx, cy = check_point("centre_m", centre_m, ("cx", "cy"))
    n = 2 * int(points)
    vertices = []
    for k in range(n):
        r = outer_radius_m if k % 2 == 0 else inner_radius_m
        a = math.radians(rotation_deg) + 2 * math.pi * k / n
        vertices.append((cx + r * math.cos(a), cy + r * math.sin(a)))
    params = {"kind": "star", "points": int(points), "outer_radius_m": float(outer_radius_m),
              "inner_radius_m": float(inner_radius_m), "centre_m": [cx, cy],
              "rotation_deg": float(rotation_deg)}
    return _polygon(vertices, feed_m_s, dwell_s, accel_m_s2, jerk_m_s3, "star", params)


def figure_eight(radius_m: float = 0.01, centre_m: tuple[float, float] = (0.0, 0.0),
                 feed_m_s: float = DEFAULT_FEED_M_S, dwell_s: float = DEFAULT_DWELL_S,
                 accel_m_s2: float = DEFAULT_ACCEL_M_S2,
                 jerk_m_s3: float | None = DEFAULT_JERK_M_S3) -> PathTrajectory:
    """A figure eight of two tangent circles of ``radius_m`` either side of ``centre_m``.

    It starts at the crossing point heading in -y, goes counter-clockwise round the right lobe,
    then clockwise round the left one; the tangent is continuous everywhere (the curvature
    changes sign at the crossing), so the path is travelled round without stopping.
    """
    check_length("radius_m", radius_m)
    cx, cy = check_point("centre_m", centre_m, ("cx", "cy"))
    right = Arc((cx + radius_m, cy), float(radius_m), math.pi, 2 * math.pi)
    left = Arc((cx - radius_m, cy), float(radius_m), 0.0, -2 * math.pi)
    params = {"kind": "eight", "radius_m": float(radius_m), "centre_m": [cx, cy]}
    return PathTrajectory(ContourPath([right, left], closed=True), feed_m_s, accel_m_s2,
                          jerk_m_s3, dwell_s, name="eight", parameters=params)


def polyline(points_m, closed: bool | None = None, feed_m_s: float = DEFAULT_FEED_M_S,
             dwell_s: float = DEFAULT_DWELL_S, accel_m_s2: float = DEFAULT_ACCEL_M_S2,
             jerk_m_s3: float | None = DEFAULT_JERK_M_S3, name: str = "polyline") -> PathTrajectory:
    """Straight segments through ``points_m`` (an N x 2 array [m]), exact stop at every corner.

    ``closed=None`` closes the path when the last point equals the first; ``closed=True``
    appends the closing segment if needed. Repeated consecutive points are dropped.
    """
    pts = np.asarray(points_m, dtype=float)
    _require(pts.ndim == 2 and pts.shape[1] == 2, "points must be an N x 2 array of x, y [m]")
    bad = first_bad_coordinate(pts)
    if bad is not None:
        row, column = bad
        value = float(pts[row, column])
        raise ConfigError(f"trajectory: point {row + 1} has {'xy'[column]} = {value!r}; "
                          f"allowed: finite coordinates within ±{COORDINATE_LIMIT_M:g} m")
    keep = np.concatenate(([True], np.any(np.abs(np.diff(pts, axis=0)) > 1e-12, axis=1)))
    pts = pts[keep]
    _require(len(pts) >= 2, "a polyline needs at least two distinct points")
    ends_at_start = bool(np.hypot(*(pts[-1] - pts[0])) <= 1e-12)
    if closed is None:
        closed = ends_at_start and len(pts) >= 4
    if closed and not ends_at_start:
        pts = np.vstack((pts, pts[:1]))
    _require(not closed or len(pts) >= 4, "a closed polyline needs at least three corners")
    vertices = [tuple(p) for p in pts]
    params = {"kind": "polyline", "points": len(vertices)}
    segments = [Line(a, b) for a, b in zip(vertices[:-1], vertices[1:])]
    return PathTrajectory(ContourPath(segments, closed=closed), feed_m_s, accel_m_s2, jerk_m_s3,
                          dwell_s, name=name, parameters=params)


def from_csv(path, closed: bool | None = None, **kwargs) -> PathTrajectory:
    """A polyline read from a CSV file of points in metres.

    The file has two columns ``x, y`` [m] (more columns are ignored); a first line that is not
    numeric is taken as a header, and then columns named ``x`` and ``y`` are used if present.
    Other keyword arguments go to :func:`polyline`.
    """
    from pathlib import Path

    file = Path(path)
    problem = not_a_regular_file(file)
    if problem:
        raise ConfigError(f"trajectory: CSV file {str(file)!r} {problem}")
    if not file.is_file():
        raise ConfigError(f"trajectory: CSV file {str(file)!r} not found")
    lines = file.read_text().splitlines()
    rows = [(number, ln) for number, ln in enumerate(lines, start=1)
            if ln.strip() and not ln.lstrip().startswith("#")]
    _require(bool(rows), f"{file}: no points")
    columns = (0, 1)
    first = [c.strip().lower() for c in rows[0][1].split(",")]
    try:
        [float(c) for c in first[:2]]
    except ValueError:
        if "x" in first and "y" in first:
            columns = (first.index("x"), first.index("y"))
        rows = rows[1:]
    pts = [_csv_point(file, number, row, columns) for number, row in rows]
    traj = polyline(pts, closed=closed, name="csv", **kwargs)
    traj._parameters.update(kind="csv", file=str(file))
    return traj


def _csv_point(file, number: int, row: str, columns: tuple[int, int]) -> list[float]:
    """The point ``[x, y]`` [m] on line ``number`` of a CSV file, finite and within range."""
    where = f"trajectory: {file} line {number} ({row.strip()!r})"
    try:
        cells = row.split(",")
        point = [float(cells[columns[0]]), float(cells[columns[1]])]
    except (ValueError, IndexError) as exc:
        raise ConfigError(f"{where}: every row needs numeric x, y in metres ({exc})") from exc
    if first_bad_coordinate(np.array([point])) is not None:
        raise ConfigError(f"{where}: x, y must be finite coordinates within "
                          f"±{COORDINATE_LIMIT_M:g} m")
    return point


def _polygon(vertices, feed_m_s, dwell_s, accel_m_s2, jerk_m_s3, name, params) -> PathTrajectory:
    closed_vertices = list(vertices) + [vertices[0]]
    segments: list[Segment] = [Line(a, b) for a, b in zip(closed_vertices[:-1], closed_vertices[1:])]
    return PathTrajectory(ContourPath(segments, closed=True), feed_m_s, accel_m_s2, jerk_m_s3,
                          dwell_s, name=name, parameters=params)
