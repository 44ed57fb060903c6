"""dexwm_py: cross-embodiment particle world models for dexterous hands.

The same API as the Rust crates and the ``dexwm`` command, with numpy arrays
in and out. Errors derive from :class:`DexwmError`.
"""

from dexwm_py._dexwm import (
    DataError,
    Dataset,
    DatasetWriter,
    DexwmError,
    Hand,
    KinematicsError,
    ModelError,
    SimulationError,
    ParticleSet,
    WorldModel,
    __version__,
    builtin_hands,
    chamfer,
    collect,
    emd,
    farthest_point_sampling,
    get_num_threads,
    linear_sum_assignment,
    radius_graph,
    read_ply,
    set_num_threads,
    write_ply,
)

__all__ = [
    "DataError",
    "Dataset",
    "DatasetWriter",
    "DexwmError",
    "Hand",
    "KinematicsError",
    "ModelError",
    "SimulationError",
    "ParticleSet",
    "WorldModel",
    "__version__",
    "builtin_hands",
    "chamfer",
    "collect",
    "emd",
    "farthest_point_sampling",
    "get_num_threads",
    "linear_sum_assignment",
    "radius_graph",
    "read_ply",
    "set_num_threads",
    "write_ply",
]
