"""SSP systems (System Structure and Parameterization) as plant-file instances: :mod:`.reader`, :mod:`.system`."""
