"""``cosim tune``: the controller designed for the identified plant, to stated margins, and proved in simulation.

:mod:`.model` (the identified model and the measured frequency response of each axis), :mod:`.margins` (gain,
phase and modulus margins of a preset's loop on either), :mod:`.design` (the candidate designs and the one
chosen), :mod:`.proof` (the chosen design against the preset's defaults on the plant itself), :mod:`.report`
(``tuned.toml``, ``tuned.json``, plots), :mod:`.tunedfile` (reading ``tuned.toml`` back for ``--tuned``).
"""
