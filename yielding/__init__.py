"""Physics of sheared force networks: packings, contacts, force spaces, yielding."""

from .packing import Packing, load_packing
from .generate import generate_packing
from .contacts import ContactNetwork, contact_network
from .force_space import (force_balance_matrix, force_space, force_space_free_shear,
                          force_space_stress, stress_rows, stress_tensor)
from .yield_stress import YieldStress, yield_stress

__all__ = [
    "Packing",
    "load_packing",
    "generate_packing",
    "ContactNetwork",
    "contact_network",
    "force_balance_matrix",
    "stress_rows",
    "stress_tensor",
    "force_space",
    "force_space_free_shear",
    "force_space_stress",
    "yield_stress",
    "YieldStress",
]
