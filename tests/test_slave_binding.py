"""The Python loop's per-row pointers are built once per bind, also for a caller that holds the class's bound
methods (the identification experiments do)."""

from __future__ import annotations

from pathlib import Path

from cosim.fmi.slave import FmuSlave
from cosim.master.runner import RunConfig, run

FMU = Path(__file__).resolve().parents[1] / "fmus" / "xytable.fmu"


def test_the_row_pointers_are_built_once_per_bind(monkeypatch):
    monkeypatch.setenv("COSIM_NATIVE", "0")
    built = []
    original = FmuSlave._python_io

    def counting(self):
        if "_io" not in self.__dict__:
            built.append(self)
        return original(self)

    monkeypatch.setattr(FmuSlave, "_python_io", counting)
    report = run(RunConfig(fmu=FMU, controller="p", out=None, plot=False, progress=False, stop_time_s=0.2))
    assert report.summary["loop"] == "python" and report.summary["steps"] == 200
    assert len(built) == 1


def test_calls_through_the_class_methods_reuse_the_pointers(monkeypatch):
    monkeypatch.setenv("COSIM_NATIVE", "0")
    calls = []
    original = FmuSlave._python_io

    def counting(self):
        calls.append("_io" in self.__dict__)
        return original(self)

    monkeypatch.setattr(FmuSlave, "_python_io", counting)
    import numpy as np

    from cosim.fmi.archive import FmuArchive

    with FmuArchive(FMU) as archive:
        slave = FmuSlave(archive, inputs=["u_x", "u_y"], outputs=["x", "y"])
        try:
            slave.start(0.0, 1.0, {})
            block = np.zeros((8, 4))
            slave.bind(block, 0, 2)
            read = FmuSlave.read_outputs  # a caller that kept the class's method
            for row in range(8):
                read(slave, row)
        finally:
            slave.close()
    assert calls[0] is False and all(calls[1:]) and len(calls) == 8
