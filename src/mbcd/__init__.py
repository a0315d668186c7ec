"""mbcd: model-based collision detection for robot arms.

The package follows the paper's roadmap (Mamedov and Mikhel 2020): identify the dynamic
model (:mod:`mbcd.identification`), estimate disturbance torques (:mod:`mbcd.observers`),
and detect collisions (:mod:`mbcd.detection`). Per-sample algorithms live in the C++ core
(:mod:`mbcd._core`).
"""
from .errors import FitError, InputError, MbcdError, MissingDependencyError, ModelError

__version__ = "0.1.0"

__all__ = ["MbcdError", "InputError", "ModelError", "FitError", "MissingDependencyError", "__version__"]
