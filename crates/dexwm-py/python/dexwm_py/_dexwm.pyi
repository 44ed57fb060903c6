"""Type stubs of the compiled extension (checked by mypy in the test suite)."""

from os import PathLike
from types import TracebackType
from typing import Any, Literal, Mapping, Sequence, TypedDict, final

import numpy as np
import numpy.typing as npt

__version__: str

StrPath = str | PathLike[str]
FloatArray = npt.NDArray[np.float32] | npt.NDArray[np.float64]

class DexwmError(Exception): ...
class DataError(DexwmError): ...
class KinematicsError(DexwmError): ...

class EpisodeHeader(TypedDict):
    index: int
    steps: int
    hand: str
    task: Literal["pushing", "reshaping"]
    domain: Literal["sim", "real"]
    joint_names: list[str]
    n_hand: int
    n_object: int
    object_correspondence: bool
    step_dt: float
    seed: int
    params: Any

class _EpisodeArraysBase(TypedDict):
    hand: npt.NDArray[np.float32]
    object: npt.NDArray[np.float32]
    q: npt.NDArray[np.float32]
    u: npt.NDArray[np.float32]
    particle_action: npt.NDArray[np.float32]

class EpisodeArrays(_EpisodeArraysBase, total=False):
    object_pose: npt.NDArray[np.float32]

@final
class Dataset:
    def __new__(cls, path: StrPath) -> Dataset: ...
    @property
    def path(self) -> str: ...
    @property
    def episodes(self) -> list[EpisodeHeader]: ...
    @property
    def recovery(self) -> str | None: ...
    @property
    def attachments(self) -> dict[str, bytes]: ...
    def __len__(self) -> int: ...
    def episode(self, index: int) -> EpisodeArrays: ...
    def steps(self, index: int, start: int, stop: int) -> EpisodeArrays: ...

@final
class DatasetWriter:
    def __new__(cls, path: StrPath) -> DatasetWriter: ...
    def begin_episode(
        self,
        *,
        hand: str,
        task: Literal["pushing", "reshaping"],
        domain: Literal["sim", "real"],
        joint_names: Sequence[str],
        n_hand: int,
        n_object: int,
        object_correspondence: bool,
        step_dt: float,
        seed: int = 0,
        params: Mapping[str, Any] | None = None,
    ) -> int: ...
    def write_step(
        self,
        hand: FloatArray,
        object: FloatArray,
        q: FloatArray,
        u: FloatArray,
        particle_action: FloatArray,
        object_pose: FloatArray | None = None,
    ) -> None: ...
    def end_episode(self) -> int: ...
    def attach(self, name: str, media_type: str, data: bytes) -> None: ...
    def finish(self) -> int: ...
    def __enter__(self) -> DatasetWriter: ...
    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> bool: ...

def read_ply(path: StrPath) -> tuple[npt.NDArray[np.float32], dict[str, npt.NDArray[np.float32]]]: ...
def write_ply(
    path: StrPath,
    points: FloatArray,
    properties: Mapping[str, FloatArray] | None = None,
    *,
    ascii: bool = False,
) -> None: ...

def builtin_hands() -> list[str]: ...
def farthest_point_sampling(points: FloatArray, k: int, start: int = 0) -> npt.NDArray[np.int64]: ...

@final
class ParticleSet:
    def __len__(self) -> int: ...
    @property
    def links(self) -> npt.NDArray[np.int64]: ...
    @property
    def local_points(self) -> npt.NDArray[np.float64]: ...

JointArray = FloatArray | Sequence[float]

@final
class Hand:
    @staticmethod
    def builtin(name: str) -> Hand: ...
    @staticmethod
    def from_urdf(urdf: StrPath, spec: StrPath | None = None, package_paths: Sequence[StrPath] = ...) -> Hand: ...
    @property
    def name(self) -> str: ...
    @property
    def dof(self) -> int: ...
    @property
    def mount_dof(self) -> int: ...
    @property
    def joint_names(self) -> list[str]: ...
    @property
    def lower(self) -> npt.NDArray[np.float64]: ...
    @property
    def upper(self) -> npt.NDArray[np.float64]: ...
    @property
    def spec_toml(self) -> str: ...
    @property
    def urdf(self) -> str: ...
    @property
    def link_names(self) -> list[str]: ...
    @property
    def urdf_joint_names(self) -> list[str]: ...
    def rest_q(self) -> npt.NDArray[np.float64]: ...
    def sample_particles(self, n: int | None = None) -> ParticleSet: ...
    def particles(self, particles: ParticleSet, q: JointArray) -> npt.NDArray[np.float32]: ...
    def particle_action(self, particles: ParticleSet, q: JointArray, u: JointArray) -> npt.NDArray[np.float32]: ...
    def link_poses(self, q: JointArray) -> npt.NDArray[np.float64]: ...
