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

class EpisodeArrays(TypedDict):
    hand: npt.NDArray[np.float32]
    object: npt.NDArray[np.float32]
    q: npt.NDArray[np.float32]
    u: npt.NDArray[np.float32]
    particle_action: npt.NDArray[np.float32]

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
