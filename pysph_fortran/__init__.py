"""pysph_fortran: a Fortran SPH solver with a Python interface.

Quick start::

    import pysph_fortran as sph

    case = sph.Case.from_file("cases/sod.nml")
    results = sph.run(case, out="sod.h5", progress=True)
    print(results.summary())

The compiled extension (``pysph_fortran._core``) is imported only when a
simulation is created or a case is checked, so :class:`Case`,
:class:`Results` and the plotting helpers work without it.
"""

from importlib.metadata import PackageNotFoundError, version as _version

try:
    # set once, in meson.build; meson-python gives it to the installed package
    __version__ = _version("pysph-fortran")
except PackageNotFoundError:  # a source tree that was never installed
    __version__ = "unknown"

from .errors import CaseError, PysphError, ResultsIOError, SimulationError
from .case import Case, describe_parameters, parameter_default
from .results import Results, write_xdmf
from .simulation import Simulation, run

__all__ = [
    "Case",
    "CaseError",
    "PysphError",
    "Results",
    "ResultsIOError",
    "Simulation",
    "SimulationError",
    "describe_parameters",
    "parameter_default",
    "run",
    "write_xdmf",
    "__version__",
]
