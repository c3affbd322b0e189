"""Pieces of plant files shared by the tests that write them."""

#: The documented canonical nominal model (docs/reference.md) as the ``[nominal]`` table of a plant file.
NOMINAL_TOML = """[nominal]
kind = "rotary"
J_x = 4.36e-4
J_y = 3.0e-4
B_x = 9.4e-3
B_y = 9.1e-3
K_x = 0.49
K_y = 0.49
lead_mm_per_rev = 10.0
"""
