"""``cosim sweep``: a grid or seeded Monte-Carlo study over parameters, in parallel.

Points run on a local process pool (one worker per core by default) or on a Dask cluster
(``--scheduler ADDRESS``). Swept names: ``plant.NAME``, ``controller.NAME``, ``nominal.NAME`` (a plant
parameter or constant plant input, a controller parameter, a nominal-model value), ``J_scale`` and
``B_scale`` (the plant's J and B of both axes as multiples of the nominal model), ``feed`` [m/s] and
``scenario``.
"""

from cosim.studies.sweep.study import describe_base, sweep
from cosim.studies.sweep.points import (
                                        Distribution,
                                        apply_point,
                                        grid_points,
                                        monte_carlo_points,
                                        parse_axis,
                                        parse_distribution,
)
from cosim.studies.sweep.pool import METRICS, run_points
from cosim.studies.sweep.table import plot_sweep, write_table

__all__ = ["describe_base", "sweep", "Distribution", "apply_point", "grid_points", "monte_carlo_points", "parse_axis",
           "parse_distribution", "METRICS", "run_points", "plot_sweep", "write_table"]
