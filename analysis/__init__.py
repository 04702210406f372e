"""Statistics of sampled force networks: the observables of Snoeijer et al.,
Phys. Rev. Lett. 96, 098001 (2006), doi:10.1103/PhysRevLett.96.098001.

Every public function returns tidy :class:`pandas.DataFrame` tables (one row
per point; a column per quantity and ``<quantity>_stderr`` for its error; the
parameters N, z, tau, seed when known).

Modules
-------
angular       P_phi(f), P(f), fbar(phi), Fourier series and the stress identity, b2 fit, the 2/3 bound, the fabric tensor
fabric_bound  the truncated-series bound on q/p for an anisotropic fabric and Coulomb friction
force_space_size  L(tau) from the sampler's mean squared distance over a tau sweep
ellipse       the ellipse law (L/L_m)^2 + (tau/tau_m)^2 = 1
tau_sweep     the tables of one packing's tau sweep (L with the ellipse fit, z_eff, b_2)
paper_scalings  L_m ~ sqrt(N(z-4)), tau_m ~ 2(z-4)/z across z; the spread of tau_m over packings
coordination  z_eff(tau) from the Threshold observable
packing_average  the mean over packings with its two-level error, the error bar a figure draws
two_level        the two-level (between-packing and sampling) estimator: REML, Q-profile, HKSJ
finite_size   sd(tau_m) against N, N -> infinity, z_c
convergence   error against run time, the 1/sqrt(t) law
plotting      plot_x(df, ax=None) -> Axes helpers (matplotlib imported lazily)
"""

from .angular import (SecondOrderBound, angle_bin_centres, angle_bin_edges, angle_bin_offset, angle_labels,
                      b2_sweep, fabric_moments, fabric_tensor, fbar_binned, fbar_truncated, fit_b2, force_edges,
                      fourier_basis, fourier_coefficients, fourier_names, limit_curve,
                      min_over_phi, p_f, p_phi_f, second_order_bound, tau_bound_given_b2,
                      stress_fourier_identity, force_length_covariance)
from .fabric_bound import (FabricBound, fabric_bound, fabric_bound_aligned, fabric_bound_surface,
                           untruncated_bound)
from .convergence import convergence_table, fit_sqrt_law, pool_chunks
from .coordination import (DEFAULT_THRESHOLD, DEFAULT_THRESHOLDS, threshold_name,
                           threshold_observables, z_eff, z_eff_from_counts, z_eff_from_forces,
                           z_eff_sensitivity, z_eff_sweep)
from .ellipse import EllipseFit, ellipse_L, fit_ellipse
from .packing_average import combine_estimates, mean_rows, packing_mean, packing_mean_wide
from .two_level import TwoLevel, two_level
from .plotting import plot_network
from .angular import to_arviz
from .finite_size import EXTRAPOLATIONS, extrapolate, fit_z_c, power_law
from .errors import AnalysisError, AnalysisWarning, FitError, InvalidInputError
from .paper_scalings import (SPREAD_VALUES, Z_C, L_m_prediction, fit_proportional, fit_scalings,
                             scaling_table, tau_m_prediction, tau_m_spread, tau_m_spread_fit)
from .tau_sweep import size_and_fit, sweep_tables, z_eff_table
from .force_space_size import approach_exponent, default_taus, local_slopes, size_from_l2, size_row, size_sweep
from .friction import (fbar_table, friction_observables, friction_summary, network_histograms,
                       network_typicality, p_fn_table)
from .tails import (TailDesign, design_tail, ensemble_tail, fit_tail, local_exponent, lp_candidates, overlap_check,
                    pps_probabilities, proxy_log_size, proxy_order, tail_depth)

__all__ = [
    "SecondOrderBound", "angle_bin_centres", "angle_bin_edges", "angle_bin_offset", "angle_labels", "b2_sweep",
    "fabric_moments", "fabric_tensor", "fbar_binned", "fbar_truncated", "fit_b2", "force_edges", "fourier_basis",
    "fourier_coefficients", "fourier_names", "limit_curve", "min_over_phi", "p_f", "p_phi_f",
    "second_order_bound", "tau_bound_given_b2", "stress_fourier_identity", "force_length_covariance",
    "FabricBound", "fabric_bound", "fabric_bound_aligned", "fabric_bound_surface", "untruncated_bound",
    "convergence_table", "fit_sqrt_law", "pool_chunks",
    "DEFAULT_THRESHOLD", "DEFAULT_THRESHOLDS", "threshold_name", "threshold_observables",
    "z_eff", "z_eff_from_counts", "z_eff_from_forces", "z_eff_sensitivity", "z_eff_sweep",
    "EllipseFit", "ellipse_L", "fit_ellipse",
    "combine_estimates", "mean_rows", "packing_mean", "packing_mean_wide",
    "TwoLevel", "two_level", "plot_network", "to_arviz",
    "EXTRAPOLATIONS", "extrapolate", "fit_z_c", "power_law",
    "AnalysisError", "AnalysisWarning", "FitError", "InvalidInputError",
    "Z_C", "L_m_prediction", "fit_proportional", "fit_scalings", "scaling_table",
    "tau_m_prediction", "SPREAD_VALUES", "tau_m_spread", "tau_m_spread_fit",
    "size_and_fit", "sweep_tables", "z_eff_table",
    "approach_exponent", "default_taus", "local_slopes", "size_from_l2", "size_row", "size_sweep",
    "fbar_table", "friction_observables", "friction_summary", "p_fn_table", "network_histograms",
    "network_typicality",
    "TailDesign", "design_tail", "ensemble_tail", "fit_tail", "overlap_check", "pps_probabilities",
    "proxy_log_size", "tail_depth", "local_exponent", "lp_candidates", "proxy_order",
]

from yielding import __version__  # noqa: E402  (one version for the distribution's four packages)
