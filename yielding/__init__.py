"""Physics of sheared force networks: packings, contacts, force spaces, yielding.

Modules, each importing only those above it:

packing       the Packing value (no files)
contacts      ContactNetwork: contacts, rattlers, the packing's own forces;
              networks from contacts you bring (walls: boundary grains)
generate      jammed bidisperse packings by FIRE minimisation
balance       force-balance matrix, stress rows, the force space F
interval_lp   the two LPs of a feasible stress interval: solve, re-solve, polish, classify
yield_stress  the exact feasible interval [tau_min, tau_max] (two LPs over F)
force_space   the force spaces F_tau at a given shear stress
slice         a 3D slice of F cut into the polygons F_tau, from tau_0 to tau_m
io            every file format: packings (npz, text, LAMMPS dumps, extxyz, CSV, x y r) and force networks
friction      Coulomb friction: the frictional force spaces and their LPs
dem           frictional packings from LAMMPS (the optional extra "dem"), with their DEM forces
"""

from .packing import Packing
from .generate import generate_packing
from .contacts import ContactNetwork, contact_network, contact_pairs
from .balance import force_balance_matrix, force_space_free_shear, stress_rows, stress_tensor
from .yield_stress import YieldStress, yield_stress
from .yield_surface import YieldSurface, deviator_direction, yield_surface
from .force_space import force_space, force_space_stress
from .slice import ForceSpaceSlice, force_space_slice
from .io import ForceNetworks, load_packing, read_networks, read_packing, write_networks, write_packing
from .friction import (FrictionalForceSpace, FrictionalYieldStress, FrictionDimension, friction_dimension,
                       frictional_force_space, frictional_stress_tensor, frictional_yield_stress,
                       tangential_balance_matrix, torque_balance_matrix)
from .dem import DEMPacking, dem_packing

__all__ = [
    "Packing",
    "load_packing",
    "generate_packing",
    "ContactNetwork",
    "contact_network",
    "contact_pairs",
    "force_balance_matrix",
    "stress_rows",
    "stress_tensor",
    "force_space",
    "force_space_free_shear",
    "force_space_stress",
    "force_space_slice",
    "ForceSpaceSlice",
    "yield_stress", "yield_surface", "YieldSurface", "deviator_direction",
    "YieldStress",
    "read_packing",
    "write_packing",
    "ForceNetworks",
    "write_networks",
    "read_networks",
    "FrictionalForceSpace",
    "FrictionalYieldStress",
    "FrictionDimension",
    "frictional_force_space",
    "frictional_yield_stress",
    "friction_dimension",
    "frictional_stress_tensor",
    "torque_balance_matrix",
    "tangential_balance_matrix",
    "DEMPacking",
    "dem_packing",
]

from polytope import __version__  # noqa: E402  (one version for the distribution's four packages)
