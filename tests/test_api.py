"""The Python API, used as its documentation shows (``import cosim`` and the names it exports, and the ``cosim``
command): runs equal to those of ``cosim run``, nothing written without ``out``, identification, the circular
test and sweeps from Python."""

from __future__ import annotations

import csv
import inspect
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

import cosim

ROOT = Path(__file__).resolve().parents[1]
FMU = ROOT / "fmus" / "xytable.fmu"
pytestmark = pytest.mark.skipif(not FMU.is_file(), reason="fmus/xytable.fmu not built")
#: Long enough for the motion after the start dwell (the error window), short enough for a test.
STOP_S = 0.4


class ProportionalWithFeedforward(cosim.Controller):
    """Position gain on each axis plus velocity feedforward through the nominal model (a user's controller)."""

    signal_names = ("e_x", "e_y")

    def __init__(self, sample_time_s, nominal, kp=2000.0):
        super().__init__(sample_time_s, nominal)
        self.kp = float(kp)

    def reset(self):
        pass

    def update(self, t_s, ref, meas):
        e_x, e_y = ref.x - meas.x, ref.y - meas.y
        u = []
        for axis, e, v in (("x", e_x, ref.vx), ("y", e_y, ref.vy)):
            model = getattr(self.nominal, axis)
            u.append(self.kp * e + model.B * v / model.lead_m_per_rad / model.K)
        return (*u, e_x, e_y)

    def parameters(self):
        return {"kp": self.kp}


def cosim_command(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    """The ``cosim`` command of this environment."""
    script = Path(sys.executable).with_name("cosim")
    command = [str(script)] if script.is_file() else [sys.executable, "-m", "cosim.cli"]
    return subprocess.run([*command, *args], cwd=cwd, capture_output=True, text=True, timeout=300)


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """A ``timeseries.csv``, read without cosim (quoted header, one float per value)."""
    with path.open(newline="") as fh:
        rows = list(csv.reader(fh))
    values = np.array([[float(v) for v in row] for row in rows[1:]])
    return {name: values[:, k] for k, name in enumerate(rows[0])}


def assert_same_timeseries(memory: dict[str, np.ndarray], on_disk: dict[str, np.ndarray]) -> None:
    assert list(memory) == list(on_disk)
    for name in on_disk:
        assert np.array_equal(memory[name], on_disk[name], equal_nan=True), name  # bit for bit


def start_value(name: str) -> float:
    """A parameter's start value in the FMU's modelDescription.xml, read without cosim."""
    with zipfile.ZipFile(FMU) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
    variable = next(v for v in root.iter("ScalarVariable") if v.get("name") == name)
    return float(next(iter(variable)).get("start"))


def test_a_preset_run_gives_the_arrays_of_cosim_run(tmp_path: Path) -> None:
    result = cosim.simulate(controller="ccc_dob", scenario="dc_disturbance", stop_time_s=STOP_S)
    assert result.ok and result.status == "completed" and result.exit_code == 0 and result.out is None
    done = cosim_command("run", "--controller", "ccc_dob", "--scenario", "dc_disturbance", "--stop-time",
                         str(STOP_S), "--no-plot", "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert_same_timeseries(dict(result.timeseries), read_csv(tmp_path / "run" / "timeseries.csv"))
    assert len(result.timeseries["time"]) == round(STOP_S / 1e-3) + 1
    import json

    on_disk = json.loads((tmp_path / "run" / "summary.json").read_text())
    for key in ("contour_error_mean_mm", "contour_error_max_mm", "tracking_error_max_mm", "steps", "columns",
                "controller", "nominal_model", "scenario", "parameters"):
        assert result.summary[key] == on_disk[key], key
    assert result.columns == list(result.timeseries)


def test_a_controller_class_gives_the_arrays_of_cosim_run_with_its_file(tmp_path: Path) -> None:
    result = cosim.simulate(controller=ProportionalWithFeedforward, controller_params={"kp": 1500.0},
                            trajectory="circle:radius=0.005", stop_time_s=STOP_S)
    assert result.ok, result.error
    assert result.summary["controller"]["parameters"] == {"kp": 1500.0}
    assert {"e_x", "e_y"} <= set(result.timeseries)
    # the recorded signals are the controller's own: e = reference - measurement, row by row
    ts = result.timeseries
    assert np.array_equal(ts["e_x"], ts["x_ref"] - ts["x"]) and np.array_equal(ts["e_y"], ts["y_ref"] - ts["y"])
    source = "import cosim\n\n\n" + inspect.getsource(ProportionalWithFeedforward)
    (tmp_path / "controller.py").write_text(source)
    done = cosim_command("run", "--controller", str(tmp_path / "controller.py"), "--controller-param", "kp=1500.0",
                         "--trajectory", "circle:radius=0.005", "--stop-time", str(STOP_S), "--no-plot",
                         "--out", str(tmp_path / "run"), cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert_same_timeseries(dict(result.timeseries), read_csv(tmp_path / "run" / "timeseries.csv"))


def test_a_run_with_out_gives_the_same_result_read_back(tmp_path: Path) -> None:
    in_memory = cosim.simulate(controller="p", stop_time_s=STOP_S)
    written = cosim.simulate(controller="p", stop_time_s=STOP_S, out=tmp_path / "run", plot=False)
    assert written.out == tmp_path / "run" and (written.out / "summary.json").is_file()
    assert_same_timeseries(dict(in_memory.timeseries), dict(written.timeseries))


def _listing(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*")}


def test_a_run_without_out_writes_nothing(tmp_path: Path, monkeypatch) -> None:
    work, temp = tmp_path / "work", tmp_path / "tmp"
    work.mkdir()
    temp.mkdir()
    (work / "kept.txt").write_text("a file of the user's")
    monkeypatch.chdir(work)
    monkeypatch.setenv("TMPDIR", str(temp))
    monkeypatch.setattr(tempfile, "tempdir", None)  # take TMPDIR again
    assert tempfile.gettempdir() == str(temp)
    before = (_listing(work), _listing(temp))
    result = cosim.simulate(fmu=FMU, controller="ccc", stop_time_s=STOP_S)
    assert result.ok and len(result.timeseries["time"]) > 1
    identified = cosim.identify(fmu=FMU, axes="x", params={"nonlinear": False})
    assert identified.out is None
    test = cosim.circular_test(controller="p", radius_m=0.005, feed_m_s=0.02, run_in_deg=60, directions="ccw",
                               params={"nonlinear": False})
    assert test.ok and test.out is None
    assert (_listing(work), _listing(temp)) == before


def test_result_tables_and_figures() -> None:
    result = cosim.simulate(stop_time_s=STOP_S)
    figures = result.plot()
    assert set(figures) == {"path", "tracking_error", "contour_error"}
    assert all(fig.axes for fig in figures.values())
    import matplotlib.pyplot as plt

    for fig in figures.values():
        plt.close(fig)
    try:
        import pandas  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match="pip install pandas"):
            result.to_pandas()
    else:
        frame = result.to_pandas()
        assert list(frame.columns) == result.columns[1:]
        assert np.array_equal(frame.index.to_numpy(), result.timeseries["time"])


def test_bad_input_raises_cosims_errors_with_their_exit_codes() -> None:
    with pytest.raises(cosim.errors.ConfigError) as caught:
        cosim.simulate(controller="no_such_preset", stop_time_s=STOP_S)
    assert caught.value.exit_code == 2 and "no_such_preset" in str(caught.value)
    with pytest.raises(cosim.errors.ConfigError, match="not a subclass of cosim.Controller"):
        cosim.simulate(controller=dict, stop_time_s=STOP_S)
    with pytest.raises(cosim.errors.ConfigError, match="either fmu or plant"):
        cosim.simulate(fmu=FMU, plant=ROOT / "plant.toml")
    with pytest.raises(cosim.errors.FmuFileError):
        cosim.simulate(fmu=ROOT / "missing.fmu")
    with pytest.raises(cosim.errors.ConfigError, match="missing.toml"):
        cosim.simulate(tuned=ROOT / "missing.toml", stop_time_s=STOP_S)


def test_identify_measures_the_fmus_inertia_and_damping(tmp_path: Path) -> None:
    identified = cosim.identify(fmu=FMU, axes="x", params={"nonlinear": False})
    J, B = start_value("J_x"), start_value("B_x")
    assert identified.nominal["J_x"] == pytest.approx(J, rel=0.02)
    assert identified.nominal["B_x"] == pytest.approx(B, rel=0.05)
    assert 0 < identified.uncertainty["J_x"] < 0.02 * J
    assert "K_x" not in identified.uncertainty and "J_y" not in identified.uncertainty  # given, not measured
    assert "coulomb_friction_x_N" in identified.mechanics
    assert set(identified.mechanics) - {k for k in identified.mechanics if k.startswith("viscous")} <= set(
        identified.uncertainty)  # every measured mechanics value comes with its uncertainty
    saved = identified.save(tmp_path)
    assert saved == tmp_path / "identified.toml"
    run = cosim.simulate(identified=saved, stop_time_s=STOP_S)
    assert run.summary["nominal_model"]["J_x"] == pytest.approx(identified.nominal["J_x"], rel=1e-5)
    assert identified.text.startswith("axis x:")


def test_the_circular_test_recovers_the_squareness_of_the_plant(tmp_path: Path) -> None:
    """`p` on the rigid plant with a squareness error of 200 µrad: the tool point reads 200 µm/m, the scales
    (ISO 230-4 Annex E) none; the same figures with and without an output folder."""
    options = dict(controller="p", params={"friction": False, "backlash": False, "compliance": False,
                                           "squareness_angle": 2e-4}, radius_m=0.01, run_in_deg=90.0)
    test = cosim.circular_test(**options)
    assert test.ok and test.exit_code == 0, test.error
    assert test.figures["squareness_um_per_m"] == pytest.approx(200.0, rel=0.1)
    assert abs(test.figures["feedback"]["squareness_um_per_m"]) < 2.0
    written = cosim.circular_test(**options, out=tmp_path / "ct", plot=False)
    assert (tmp_path / "ct" / "circular_test.json").is_file()
    numbers = {k for k, v in test.figures.items() if isinstance(v, float)}
    assert {"circular_deviation_cw_um", "squareness_um_per_m", "servo_mismatch_ms"} <= numbers
    for key in numbers:  # the runs read back from timeseries.csv give the figures of the runs kept in memory
        assert written.figures[key] == pytest.approx(test.figures[key], rel=1e-12, abs=1e-12, nan_ok=True), key
    figure = test.plot()
    assert figure.axes[0].name == "polar"
    assert "squareness" in test.table()
    import matplotlib.pyplot as plt

    plt.close(figure)


def test_a_sweep_gives_the_metrics_of_each_point_run_alone(tmp_path: Path) -> None:
    gains = [10.0, 30.0]
    table = cosim.sweep(grid={"controller.bandwidth_rad_s": gains}, controller="p", stop_time_s=STOP_S,
                        workers=1, out=tmp_path / "sweep")
    assert len(table) == 2 and table.ok and not table.failed
    assert list(table.columns["controller.bandwidth_rad_s"]) == gains
    for row, bandwidth in zip(table.rows, gains):
        alone = cosim.simulate(controller="p", controller_params={"bandwidth_rad_s": bandwidth}, stop_time_s=STOP_S)
        for metric in ("contour_error_mean_mm", "tracking_error_mean_mm", "steps"):
            assert row[metric] == alone.summary[metric], metric
    assert table.columns["tracking_error_mean_mm"][1] < table.columns["tracking_error_mean_mm"][0]  # lags less
    assert (tmp_path / "sweep" / "sweep.csv").is_file()
    with pytest.raises(cosim.errors.ConfigError, match="not both"):
        cosim.sweep(grid={"controller.bandwidth_rad_s": gains}, random={"controller.bandwidth_rad_s": "uniform:1:2"},
                    out=tmp_path / "x")


def test_the_package_exports_what_the_docs_name() -> None:
    for name in ("simulate", "Result", "identify", "Identified", "circular_test", "CircularTestResult", "sweep",
                 "SweepResult", "Controller", "Reference", "Measurement", "NominalPlant", "from_spec"):
        assert name in dir(cosim) and getattr(cosim, name) is not None
    with pytest.raises(AttributeError, match="no_such_name"):
        cosim.no_such_name  # noqa: B018
