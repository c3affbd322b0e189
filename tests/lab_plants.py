"""Test helper: plant files around LabAxis.fmu (tests/vendor_models/lab_axis.py), one instance per axis.

The X axis is the one under test (its parameters given per case); Y is a plain 20 kg axis. The plant
file's ``[nominal]`` is the prior the test states (only the force constant need be right).
"""

from __future__ import annotations

from pathlib import Path


def _inline(values: dict[str, float]) -> str:
    return "{ " + ", ".join(f"{k} = {v!r}" for k, v in values.items()) + " }"


def lab_plant_file(folder: Path, name: str, x_params: dict[str, float], *, force_constant_N_V: float = 100.0,
                   prior_mass_kg: float = 20.0, prior_damping_N_s_m: float = 100.0, u_max_V: float = 10.0,
                   motor_encoder: bool = False) -> Path:
    """Write ``folder/name.toml`` (LabAxis.fmu must be in ``folder``) and return its path."""
    k = force_constant_N_V
    lines = [
        "[plant]", f'name = "LabAxis test plant {name}"', 'order = ["x_axis", "y_axis"]', "",
        "[fmu.x_axis]", 'file = "LabAxis.fmu"', f"parameters = {_inline(x_params)}", "",
        "[fmu.y_axis]", 'file = "LabAxis.fmu"', "parameters = { m1 = 20.0, c1 = 100.0 }", "",
        "[nominal]", 'kind = "linear"', f"mass_x = {prior_mass_kg!r}", "mass_y = 20.0",
        f"damping_x = {prior_damping_N_s_m!r}", "damping_y = 100.0",
        f"force_constant_x = {k!r}", f"force_constant_y = {k!r}", f"u_max = {u_max_V!r}", "",
        "[signals]",
        f'u_x = {{ fmu = "x_axis", variable = "drive_force", gain = {k!r}, gain_unit = "N/V" }}',
        f'u_y = {{ fmu = "y_axis", variable = "drive_force", gain = {k!r}, gain_unit = "N/V" }}',
        'x = { fmu = "x_axis", variable = "table_position" }',
        'y = { fmu = "y_axis", variable = "table_position" }',
        'x0 = { fmu = "x_axis", variable = "start_position" }',
        'y0 = { fmu = "y_axis", variable = "start_position" }',
    ]
    if motor_encoder:
        lines.append('theta_x = { fmu = "x_axis", variable = "motor_position", scale = 1.0 }')
        lines.append('theta_y = { fmu = "y_axis", variable = "motor_position", scale = 1.0 }')
    path = folder / f"{name}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path
