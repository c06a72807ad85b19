# Type stubs of the package (the runtime is __init__.py; the test suite
# checks that both name the same parameters).
import dataclasses
import os
import threading
from collections.abc import Mapping
from typing import Any, Callable, Optional, Sequence, Tuple, Union

import pandas as pd

__version__: str
__all__: list[str]

Config = Union[str, os.PathLike[str], Mapping[str, Any]]
Progress = Union[bool, Callable[[int, int], Any]]
Stop = Union[None, Callable[[], Any], threading.Event]

class ConfigError(ValueError):
    key: Optional[str]
    file: str
    value: Any
    def __init__(self, message: str, key: str = ..., file: str = ..., value: Any = ...) -> None: ...

class RunError(RuntimeError): ...
class Stopped(RuntimeError): ...
class GearlubeWarning(UserWarning): ...

@dataclasses.dataclass
class Orbit:
    dte: float
    rate: float
    period: int
    converged: bool
    residual: float
    iterations: int
    multipliers: Tuple[complex, complex]
    stable: bool
    kind: str
    floquet_exponent: float
    trace: pd.DataFrame
    manifest: dict[str, Any]

def load_config(path: Union[str, os.PathLike[str]]) -> dict[str, Any]: ...
def grid(
    config: Config,
    *,
    backend: str = "auto",
    adapter: Optional[str] = None,
    starts: Optional[int] = None,
    all_starts: bool = False,
    progress: Progress = True,
    stop: Stop = None,
) -> pd.DataFrame: ...
def sweep(
    config: Config,
    *,
    backend: str = "auto",
    adapter: Optional[str] = None,
    progress: Progress = True,
    stop: Stop = None,
) -> Tuple[pd.DataFrame, pd.DataFrame]: ...
def trace(
    config: Config,
    speed: float,
    *,
    branch: Optional[str] = None,
    cycles: int = 20,
    progress: Progress = True,
    stop: Stop = None,
) -> pd.DataFrame: ...
def basins(
    config: Config,
    speed: float,
    *,
    resolution: int = 64,
    backend: str = "auto",
    adapter: Optional[str] = None,
    progress: Progress = True,
    stop: Stop = None,
) -> pd.DataFrame: ...
def orbit(
    config: Config,
    speed: float,
    *,
    start: Optional[Tuple[float, float]] = None,
    period: Optional[int] = None,
    backend: str = "auto",
    adapter: Optional[str] = None,
    stop: Stop = None,
) -> Orbit: ...
def branches(
    config: Config,
    *,
    backend: str = "auto",
    adapter: Optional[str] = None,
    progress: Progress = True,
    stop: Stop = None,
) -> Tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]: ...
def check(
    config: Config, samples: int = 8, *, adapter: Optional[str] = None, stop: Stop = None
) -> pd.DataFrame: ...
def devices() -> pd.DataFrame: ...
def bench(
    *,
    models: Sequence[str] = ("DNF", "MWF"),
    instances: Sequence[int] = (16384, 131072),
    samples: int = 2000,
    backend: str = "auto",
    precisions: Sequence[str] = ("f32", "f64"),
    repeat: int = 3,
    adapter: Optional[str] = None,
    stop: Stop = None,
) -> pd.DataFrame: ...
