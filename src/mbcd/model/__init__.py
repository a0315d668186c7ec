"""Robot descriptions and their parameters (paper eqs. 1-3). Imports no other mbcd layer."""
from .parameters import (
    PARAMETER_NAMES,
    PARAMETERS_PER_JOINT,
    StandardParameters,
    parameter_labels,
    pseudo_inertia,
    pseudo_inertia_basis,
    rigid_body_block,
    from_pinocchio_inertia,
    to_pinocchio_inertia,
)
from .robot import Robot

__all__ = [
    "Robot",
    "StandardParameters",
    "PARAMETER_NAMES",
    "PARAMETERS_PER_JOINT",
    "parameter_labels",
    "pseudo_inertia",
    "pseudo_inertia_basis",
    "rigid_body_block",
    "to_pinocchio_inertia",
    "from_pinocchio_inertia",
]
