"""gearjax: differentiable dynamics of cylindrical geared rotor systems in JAX.

Implements Yu, Mechefske & Timusk (2017), Mech. Mach. Theory 107:105-122:
Timoshenko shafts, lumped bearings, a 3D gear mesh with time-varying stiffness
and transmission-error and eccentricity excitations. SI units throughout.
"""

__version__ = "0.1.0"  # as in pyproject.toml; `gearjax --version` prefers the installed metadata

import jax

jax.config.update("jax_enable_x64", True)

from . import _cache  # noqa: E402

_cache.enable()  # compiled programs persist on disk: a second run loads them (docs/workflows.md)

from ._assembly import Matrices as Matrices  # noqa: E402
from ._assembly import assemble as assemble
from ._dynamics import acceleration as acceleration  # noqa: E402
from ._dynamics import mesh_state as mesh_state
from ._dynamics import reduce as reduce
from ._fit import FitResult as FitResult  # noqa: E402
from ._fit import fit as fit
from ._fit import read_measurement as read_measurement
from ._frf import FrequencyResponse as FrequencyResponse  # noqa: E402
from ._frf import UnbalanceResponse as UnbalanceResponse
from ._frf import frf as frf
from ._frf import unbalance_response as unbalance_response
from ._geometry import PairGeometry as PairGeometry  # noqa: E402
from ._geometry import gear_blank_inertia as gear_blank_inertia
from ._geometry import pair_geometry as pair_geometry
from ._grid import GridResult as GridResult  # noqa: E402
from ._grid import grid_sweep as grid_sweep
from ._grid import load_grid as load_grid
from ._mesh import averaged_structure_vector as averaged_structure_vector  # noqa: E402
from ._mesh import local_frame as local_frame
from ._mesh import pair_transform as pair_transform
from ._mesh import structure_vector as structure_vector
from ._mesh import structure_vector_local as structure_vector_local
from ._modal import CampbellResult as CampbellResult  # noqa: E402
from ._modal import ModalResult as ModalResult
from ._modal import campbell as campbell
from ._modal import modal as modal
from ._modal import natural_frequencies as natural_frequencies
from ._model import Bearing as Bearing
from ._model import Damping as Damping  # noqa: E402
from ._model import Disk as Disk
from ._model import GearPair as GearPair
from ._model import Shaft as Shaft
from ._model import System as System
from ._optimise import OptimisationResult as OptimisationResult  # noqa: E402
from ._optimise import optimise as optimise
from ._profiles import HarmonicProfile as HarmonicProfile  # noqa: E402
from ._profiles import ProfileTable as ProfileTable
from ._profiles import TipRelief as TipRelief
from ._response_curve import ResponseCurve as ResponseCurve  # noqa: E402
from ._response_curve import response_curve as response_curve
from ._sensitivity import Sensitivity as Sensitivity  # noqa: E402
from ._sensitivity import sensitivity as sensitivity
from ._shaft import timoshenko_element as timoshenko_element  # noqa: E402
from ._simulate import Response as Response  # noqa: E402
from ._simulate import Settings as Settings
from ._simulate import simulate as simulate
from ._stability import StabilityResult as StabilityResult  # noqa: E402
from ._stability import stability as stability
from ._ste import StaticTransmissionError as StaticTransmissionError  # noqa: E402
from ._ste import static_transmission_error as static_transmission_error
from ._steady import steady_state as steady_state  # noqa: E402
from ._study import Study as Study  # noqa: E402
from ._study import study as study
from ._sweep import SweepResult as SweepResult
from ._sweep import run_designs as run_designs
from ._sweep import sweep as sweep
from ._validation import IntegrationError as IntegrationError
from ._validation import ModelError as ModelError  # noqa: E402

FIGURES = ("campbell_figure", "frf_figure", "grid_figure", "mode_shape_figure", "response_curve_figure",
           "response_figure", "ste_figure", "sweep_figure", "unbalance_figure")
"""The figure functions (``gearjax._plot``), imported on first use."""


def __getattr__(name):
    # Figures import matplotlib, which most uses (and the CLI without --plot) do not need.
    if name in FIGURES:
        from . import _plot

        return getattr(_plot, name)
    raise AttributeError(f"module 'gearjax' has no attribute {name!r}")


from ._cases import case_text as case_text  # noqa: E402
from ._cases import list_cases as list_cases
from ._cases import load_model as load_model
from ._modelfile import model_from_toml as model_from_toml
from ._modelfile import model_to_toml as model_to_toml
from ._overrides import apply_overrides as apply_overrides
from ._overrides import override as override
from ._overrides import parameter as parameter
from ._overrides import parameter_getter as parameter_getter
from ._overrides import valid_parameter_names as valid_parameter_names
from ._overrides import without_mesh as without_mesh
