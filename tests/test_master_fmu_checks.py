"""Checks before a run: each broken FMU gets one clear message, raised as the right error, no traceback."""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest

from cosim.cli import main
from cosim.errors import FmuFileError, VariableError
from cosim.fmi import FmuArchive, FmuSlave

MD_TEMPLATE = """<?xml version="1.0" encoding="UTF-8"?>
<fmiModelDescription fmiVersion="{version}" modelName="m" guid="{{abc}}" numberOfEventIndicators="0">
  {interfaces}
  <ModelVariables>
    <ScalarVariable name="u" valueReference="0" causality="input" variability="continuous"><Real start="0"/></ScalarVariable>
    <ScalarVariable name="p" valueReference="1" causality="parameter" variability="fixed" initial="exact"><Real start="1"/></ScalarVariable>
    <ScalarVariable name="y" valueReference="2" causality="output" variability="continuous" initial="calculated"><Real/></ScalarVariable>
  </ModelVariables>
  <ModelStructure><Outputs><Unknown index="3"/></Outputs></ModelStructure>
</fmiModelDescription>
"""
CS = '<CoSimulation modelIdentifier="m" canHandleVariableCommunicationStepSize="true"/>'
ME = '<ModelExchange modelIdentifier="m"/>'


def make_fmu(path: Path, version="2.0", interfaces=CS, files=None, md=None) -> Path:
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("modelDescription.xml", md if md is not None else
                    MD_TEMPLATE.format(version=version, interfaces=interfaces))
        for name, data in (files or {}).items():
            zf.writestr(name, data)
    return path


def message_of(path: Path) -> str:
    with pytest.raises(FmuFileError) as info:
        FmuArchive(path)
    return str(info.value)


def test_missing_file(tmp_path):
    assert "does not exist" in message_of(tmp_path / "nope.fmu")


def test_not_a_zip(tmp_path):
    p = tmp_path / "plain.fmu"
    p.write_text("this is not an archive")
    assert "not a zip" in message_of(p)


def test_truncated_archive(tmp_path):
    good = make_fmu(tmp_path / "good.fmu", files={"binaries/linux64/m.so": b"\0" * 50000})
    data = good.read_bytes()
    cut = tmp_path / "cut.fmu"
    cut.write_bytes(data[: len(data) // 2])
    message = message_of(cut)
    assert "truncated" in message or "not a zip" in message


def test_corrupted_member_fails_crc(tmp_path):
    good = make_fmu(tmp_path / "good.fmu", files={"binaries/linux64/m.so": b"A" * 1000})
    data = bytearray(good.read_bytes())
    i = data.index(b"AAAA")
    data[i:i + 4] = b"BBBB"
    bad = tmp_path / "bad.fmu"
    bad.write_bytes(bytes(data))
    assert "CRC" in message_of(bad) or "damaged" in message_of(bad)


def test_no_model_description(tmp_path):
    p = tmp_path / "x.fmu"
    with zipfile.ZipFile(p, "w") as zf:
        zf.writestr("binaries/linux64/m.so", b"")
    assert "no modelDescription.xml" in message_of(p)


def test_broken_model_description(tmp_path):
    p = make_fmu(tmp_path / "x.fmu", md="<fmiModelDescription fmiVersion='2.0'><oops")
    assert "broken" in message_of(p)


def test_fmi1_is_refused(tmp_path):
    p = make_fmu(tmp_path / "x.fmu", version="1.0")
    assert "FMI 1.0" in message_of(p)


MD3 = ('<?xml version="1.0"?><fmiModelDescription fmiVersion="{version}" modelName="m" instantiationToken="{{x}}">'
       '{interfaces}<ModelVariables>'
       '<Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>'
       '<Float64 name="u" valueReference="1" causality="input" variability="continuous" start="0"/>'
       '<Float64 name="y" valueReference="2" causality="output" variability="continuous"/>{extra}'
       '</ModelVariables><ModelStructure><Output valueReference="2"/></ModelStructure></fmiModelDescription>')


def test_fmi3_without_a_binary_for_this_platform_names_the_fmi3_folder(tmp_path):
    p = make_fmu(tmp_path / "x.fmu", md=MD3.format(version="3.0", interfaces=CS, extra=""),
                 files={"binaries/linux64/m.so": b""})  # the FMI 2.0 folder name: wrong for FMI 3.0
    message = message_of(p)
    assert "no binary for this platform" in message and "binaries/x86_64-linux/m.so" in message


def test_fmi3_clocks_are_refused_naming_the_clock(tmp_path):
    clock = '<Clock name="tick" valueReference="3" causality="input" variability="discrete" intervalVariability="triggered"/>'
    p = make_fmu(tmp_path / "x.fmu", md=MD3.format(version="3.0", interfaces=CS, extra=clock),
                 files={"binaries/x86_64-linux/m.so": b""})
    message = message_of(p)
    assert "'tick'" in message and "Event Mode" in message


def test_fmi3_arrays_are_refused_naming_the_variable(tmp_path):
    array = ('<Float64 name="gains" valueReference="3" causality="input" variability="continuous" start="0 0 0">'
             '<Dimension start="3"/></Float64>')
    p = make_fmu(tmp_path / "x.fmu", md=MD3.format(version="3.0", interfaces=CS, extra=array),
                 files={"binaries/x86_64-linux/m.so": b""})
    archive = FmuArchive(p)
    assert archive.fmi_major == 3 and archive.variables["u"].type == "Real"
    with pytest.raises(VariableError, match=r"'gains' is an array \(3\)"):
        FmuSlave(archive, inputs=["u", "gains"])


def test_fmi4_is_refused(tmp_path):
    p = make_fmu(tmp_path / "x.fmu", md=MD3.format(version="4.0", interfaces=CS, extra=""))
    message = message_of(p)
    assert "FMI 4.0" in message and "3.0" in message and "2.0" in message


def test_model_exchange_only_runs_as_me_and_no_interface_is_refused(tmp_path):
    p = make_fmu(tmp_path / "x.fmu", interfaces=ME, files={"binaries/linux64/m.so": b""})
    with FmuArchive(p) as archive:
        assert archive.interface == "me" and not archive.run_problems
    with pytest.raises(FmuFileError, match="no Co-Simulation interface"):
        FmuArchive(p, interface="cs")
    none = make_fmu(tmp_path / "none.fmu", interfaces="", files={"binaries/linux64/m.so": b""})
    message = message_of(none)
    assert "no interface at all" in message and "Co-Simulation or Model Exchange" in message


def test_no_binary_but_sources(tmp_path):
    p = make_fmu(tmp_path / "x.fmu", files={"binaries/win64/m.dll": b"", "sources/model.c": "int x;"})
    message = message_of(p)
    assert "no binary for this platform" in message and "win64" in message and "compiled" in message


def test_no_binary_no_sources(tmp_path):
    p = make_fmu(tmp_path / "x.fmu", files={"binaries/darwin64/m.dylib": b""})
    message = message_of(p)
    assert "no binary" in message and "ships no sources" in message


@pytest.mark.parametrize("entry", ["../evil.txt", "/etc/evil", "binaries/../../evil"])
def test_entries_outside_the_folder_are_refused(tmp_path, entry):
    p = make_fmu(tmp_path / "x.fmu", files={entry: "x", "binaries/linux64/m.so": b""})
    assert "outside the extraction folder" in message_of(p)


def test_symbolic_link_entries_are_refused(tmp_path):
    p = make_fmu(tmp_path / "x.fmu", files={"binaries/linux64/m.so": b""})
    with zipfile.ZipFile(p, "a") as zf:
        info = zipfile.ZipInfo("resources/link")
        info.external_attr = (0o120777 << 16)
        zf.writestr(info, "/etc/passwd")
    assert "symbolic links" in message_of(p)


def test_unknown_variable_suggests_close_matches(tmp_path):
    p = make_fmu(tmp_path / "x.fmu", files={"binaries/linux64/m.so": b""})
    archive = FmuArchive(p)
    with pytest.raises(VariableError, match=r"no input named 'uu'.*Did you mean 'u'"):
        FmuSlave(archive, inputs=["uu"])


def test_writing_to_a_non_input_is_refused(tmp_path):
    p = make_fmu(tmp_path / "x.fmu", files={"binaries/linux64/m.so": b""})
    with pytest.raises(VariableError, match="not an input"):
        FmuSlave(FmuArchive(p), inputs=["y"])


def test_cli_reports_without_traceback(tmp_path, capsys):
    p = make_fmu(tmp_path / "x.fmu", interfaces="", files={"binaries/linux64/m.so": b""})
    code = main(["run", "--fmu", str(p), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == FmuFileError.exit_code
    assert err.startswith("cosim: error:") and "Traceback" not in err
    assert "no interface at all" in err


def test_extraction_folder_is_removed(tmp_path):
    p = make_fmu(tmp_path / "x.fmu", files={"binaries/linux64/m.so": b"", "resources/a.txt": "hello"})
    with FmuArchive(p) as archive:
        folder = archive.unzip_dir()
        assert (folder / "resources" / "a.txt").read_text() == "hello"
    assert not folder.exists()


@pytest.mark.parametrize("interfaces, files, stops, ask", [
    ("", {"binaries/linux64/m.so": b""}, "no interface at all", "Co-Simulation or Model Exchange FMU"),
    (CS, {"binaries/win64/m.dll": b""}, "no binary for this platform", "ask its vendor for a build"),
])
def test_info_and_template_describe_an_fmu_that_cannot_run(tmp_path, capsys, interfaces, files, stops, ask):
    p = make_fmu(tmp_path / "x.fmu", interfaces=interfaces, files=files)
    assert main(["info", "--fmu", str(p)]) == 0
    out = capsys.readouterr().out
    assert "cosim cannot run this FMU here" in out and stops in out and ask in out
    assert "u " in out and "parameter" in out  # the variables are listed all the same
    assert main(["plant", "--fmu", str(p), "--template", "--out", str(tmp_path / "p.toml")]) == 0
    assert stops in capsys.readouterr().err
    template = (tmp_path / "p.toml").read_text()
    assert "# cosim cannot run this FMU here" in template and "#   p = 1" in template
    assert main(["run", "--fmu", str(p), "--out", str(tmp_path / "never")]) == FmuFileError.exit_code
    assert stops in capsys.readouterr().err


def test_an_fmu_that_says_it_needs_its_tool_is_tried_with_a_warning(tmp_path, caplog, capsys):
    p = make_fmu(tmp_path / "x.fmu", interfaces=CS.replace("/>", ' needsExecutionTool="true"/>'),
                 files={"binaries/linux64/m.so": b""})
    with caplog.at_level("WARNING", logger="cosim.fmu"):
        archive = FmuArchive(p)
    assert not archive.run_problems and "needsExecutionTool=true" in caplog.text
    assert "start (or license) its modelling tool" in archive.instantiation_hint()
    assert main(["info", "--fmu", str(p)]) == 0
    out = capsys.readouterr().out
    assert "cannot run this FMU" not in out and "warning        it says needsExecutionTool=true" in out
