"""Analysis of chargedem runs: pure numpy/scipy/matplotlib, no compiled extension.

Submodules
----------
segregation
    Paper's segregation parameter S (Eq. 1), random-label baselines, ΔS.
profiles
    Height histograms of the two species, u_x(z), granular temperature, ⟨r_d⟩.
diffusion
    Multi-origin MSD of z and the paper's D_z = MSD/t (no factor 2).
fits
    Linear, quadratic and S = v/(a v² + b v + c) fits; optimum; scaled collapse.
chain
    Exact enumeration of the paper's 1D chain model (Fig. 4a).
plots
    Headless PNG figures, written atomically (matplotlib imported lazily).

Units are SI throughout ([m], [s], [kg], [J]); S and chain energies are
dimensionless (chain energies in k_e q²/a). References: Yoshimatsu, Araujo,
Shinbrot, Herrmann (2017), "Segregation of charged particles in shear induced
diffusion"; conventions in ``physics.md`` §7–§8.

Note: the function :func:`segregation` re-exported here shadows the submodule
of the same name as an attribute of this package. Import the module with
``import importlib; importlib.import_module("chargedem.analysis.segregation")``
or its names with ``from chargedem.analysis.segregation import ...``.
"""

from . import chain, diffusion, fits, plots, profiles  # noqa: F401  (submodules as attributes)
from .chain import (
    ChainOrdering,
    GroundStates,
    alternating_energy,
    chain_energy,
    chain_json,
    enumerate_chain,
    ground_states,
)
from .diffusion import DiffusionFit, diffusion_coefficient, msd
from .fits import (
    PAPER_COLLAPSE_2D,
    PAPER_COLLAPSE_3D,
    CollapsedModelFit,
    LinearFit,
    Optimum,
    QuadraticFit,
    ScaledCollapse,
    SegregationModelFit,
    fit_collapsed_segregation_model,
    fit_linear,
    fit_quadratic,
    fit_segregation_model,
    optimum,
    scaled_collapse,
    segregation_model,
)
from .plots import (
    plot_chain,
    plot_height_histograms,
    plot_s_and_energy,
    plot_segregation_timeseries,
    plot_velocity_profile,
)
from .profiles import (
    HeightHistograms,
    VelocityProfile,
    granular_temperature,
    height_histograms,
    nearest_neighbour_distance,
    nearest_neighbour_distances,
    velocity_profile,
)
from .segregation import (
    SegregationResult,
    expected_segregation_random,
    expected_segregation_shuffled,
    neighbour_counts,
    neighbour_pairs,
    segregation,
    segregation_analysis,
    segregation_from_counts,
    segregation_shuffled,
    segregation_unsquared,
    segregation_unsquared_from_counts,
)

__all__ = [
    # segregation
    "SegregationResult",
    "neighbour_pairs",
    "neighbour_counts",
    "segregation",
    "segregation_unsquared",
    "segregation_shuffled",
    "segregation_analysis",
    "segregation_from_counts",
    "segregation_unsquared_from_counts",
    "expected_segregation_random",
    "expected_segregation_shuffled",
    # profiles
    "HeightHistograms",
    "VelocityProfile",
    "height_histograms",
    "velocity_profile",
    "granular_temperature",
    "nearest_neighbour_distance",
    "nearest_neighbour_distances",
    # diffusion
    "DiffusionFit",
    "msd",
    "diffusion_coefficient",
    # fits
    "LinearFit",
    "QuadraticFit",
    "SegregationModelFit",
    "CollapsedModelFit",
    "Optimum",
    "ScaledCollapse",
    "PAPER_COLLAPSE_3D",
    "PAPER_COLLAPSE_2D",
    "fit_linear",
    "fit_quadratic",
    "segregation_model",
    "fit_segregation_model",
    "fit_collapsed_segregation_model",
    "optimum",
    "scaled_collapse",
    # chain
    "ChainOrdering",
    "GroundStates",
    "enumerate_chain",
    "ground_states",
    "alternating_energy",
    "chain_energy",
    "chain_json",
    # plots
    "plot_chain",
    "plot_height_histograms",
    "plot_velocity_profile",
    "plot_segregation_timeseries",
    "plot_s_and_energy",
]
