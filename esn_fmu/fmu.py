"""FMU plants: any FMI 2.0 / 3.0 FMU behind the plant protocol, through fmpy's low-level API.

:func:`open_fmu` checks and extracts an archive once (refusing unsafe archives)
and reads its model description; :class:`FmuPlant` holds one FMU instance per
seed, all stepped in lockstep, and looks like any other plant
(``reset(*, seeds)``, ``step(u_bar)``, ``close()``).

* Co-simulation: one ``doStep`` of the communication step ``h`` per sample;
  the communication time is ``t_k = t_0 + k h``, never accumulated.
* Model exchange: fmpy's CVode solver integrates each instance from ``t_k`` to
  ``t_{k+1}`` with the input held (the solver is re-initialised at every
  communication point, where the input may jump).  Errors raised inside the
  solver's callbacks are recorded and re-raised after the step, instead of
  being swallowed by ctypes.
* Variables are mapped by name, FMI 3 array elements as ``u[0]`` (0-based);
  parameters and start values are set by name, arrays as a sequence.
* Per-step overhead: value references are resolved once and the input and
  output buffers are preallocated ctypes arrays; the hot calls go straight to
  the library's functions.
* FMU log messages go to the ``esn_fmu.fmu`` logger.
"""

from __future__ import annotations

import difflib
import logging
import math
import os
import re
import shutil
import tempfile
import zipfile
from ctypes import POINTER, byref, c_bool, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any, Mapping, Sequence

import numpy as np

from .errors import ConfigError, FMUError

__all__ = [
    "FmuArchive",
    "FmuConfigError",
    "FmuPlant",
    "FmuPlantConfig",
    "open_fmu",
    "describe_fmu",
    "ARCHIVE_LIMITS",
]

logger = logging.getLogger(__name__)

ARCHIVE_LIMITS = {"files": 10_000, "bytes": 2 * 1024**3, "ratio": 200}
"""Refuse archives with more entries or more uncompressed bytes than this, or an entry above
10 MB uncompressed whose compression ratio (uncompressed / compressed) is higher (binaries and
tables compress 2-20:1; a bomb of zeros about 1000:1)."""


class FmuConfigError(FMUError, ConfigError):
    """The FMU or its mapping cannot be used (bad archive, unknown variable, ...): bad input."""


# ---------------------------------------------------------------------------------------------
# the archive


def _platform_folders(fmi_version: int) -> tuple[str, ...]:
    from plant_models.fmus import platform_folder

    return (platform_folder(fmi_version),)


def _check_archive(path: Path) -> list[zipfile.ZipInfo]:
    if not path.exists():
        raise FmuConfigError(f"FMU {str(path)!r} does not exist")
    if not path.is_file() or not zipfile.is_zipfile(path):
        raise FmuConfigError(f"{str(path)!r} is not an FMU: not a zip archive")
    with zipfile.ZipFile(path) as zf:
        infos = zf.infolist()
    if len(infos) > ARCHIVE_LIMITS["files"]:
        raise FmuConfigError(f"FMU {path.name}: {len(infos)} entries, more than the limit of "
                             f"{ARCHIVE_LIMITS['files']} (refusing a possible zip bomb)")
    total = sum(i.file_size for i in infos)
    if total > ARCHIVE_LIMITS["bytes"]:
        raise FmuConfigError(f"FMU {path.name}: {total} bytes uncompressed, more than the limit of "
                             f"{ARCHIVE_LIMITS['bytes']} (refusing a possible zip bomb)")
    for info in infos:
        ratio = info.file_size / max(info.compress_size, 1)
        if info.file_size > 10 * 1024**2 and ratio > ARCHIVE_LIMITS["ratio"]:
            raise FmuConfigError(f"FMU {path.name}: entry {info.filename!r} has a compression ratio of "
                                 f"{ratio:.0f}:1, above {ARCHIVE_LIMITS['ratio']}:1 (refusing a possible zip bomb)")
    for info in infos:
        name = info.filename
        pure = PurePosixPath(name.replace("\\", "/"))
        if pure.is_absolute() or ".." in pure.parts or re.match(r"^[A-Za-z]:", name):
            raise FmuConfigError(f"FMU {path.name}: entry {name!r} would be extracted outside the FMU directory")
        if (info.external_attr >> 16) & 0o170000 == 0o120000:
            raise FmuConfigError(f"FMU {path.name}: entry {name!r} is a symbolic link")
    if "modelDescription.xml" not in {i.filename for i in infos}:
        raise FmuConfigError(f"{str(path)!r} is not an FMU: it has no modelDescription.xml")
    return infos


def _check_xml(path: Path) -> None:
    with zipfile.ZipFile(path) as zf:
        head = zf.read("modelDescription.xml")
    if re.search(rb"<!DOCTYPE|<!ENTITY", head, re.IGNORECASE):
        raise FmuConfigError(f"FMU {path.name}: modelDescription.xml declares a DOCTYPE or entities, "
                             "which FMI does not use (refusing entity expansion)")


@dataclass
class FmuArchive:
    """An FMU checked, extracted once and its model description read once.

    Use :func:`open_fmu`; :meth:`close` removes the extracted files.
    """

    path: Path
    directory: Path
    model_description: Any
    fmi_version: int
    variables: dict[str, Any]
    _owned: bool = True

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def interfaces(self) -> tuple[str, ...]:
        md = self.model_description
        return tuple(n for n, x in (("co-simulation", md.coSimulation), ("model exchange", md.modelExchange))
                     if x is not None)

    def close(self) -> None:
        if self._owned and self.directory.exists():
            shutil.rmtree(self.directory, ignore_errors=True)

    def __enter__(self) -> "FmuArchive":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_fmu(path: str | os.PathLike[str]) -> FmuArchive:
    """Check, extract and read an FMU; refuse it with a clear :class:`FmuConfigError` if unusable.

    Refused: a missing file; not a zip; no ``modelDescription.xml``; entries that
    would land outside the extraction directory or are links; more entries or
    bytes than :data:`ARCHIVE_LIMITS` (zip bombs); a model description with a
    DOCTYPE or entities; FMI versions other than 2.0 and 3.0; neither
    co-simulation nor model exchange; no binary for this platform.
    """
    from fmpy import read_model_description

    path = Path(path)
    infos = _check_archive(path)
    _check_xml(path)
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises plain exceptions for malformed XML
        raise FmuConfigError(f"FMU {path.name}: modelDescription.xml cannot be read: {exc}") from exc
    version = {"2.0": 2, "3.0": 3}.get(str(md.fmiVersion))
    if version is None:
        raise FmuConfigError(f"FMU {path.name}: FMI version {md.fmiVersion} is not supported (2.0 and 3.0 are)")
    if md.coSimulation is None and md.modelExchange is None:
        raise FmuConfigError(f"FMU {path.name} offers neither co-simulation nor model exchange")
    names = {i.filename for i in infos}
    wanted = []
    for interface in (md.coSimulation, md.modelExchange):
        if interface is None:
            continue
        for folder in _platform_folders(version):
            for ext in (".so", ".dylib", ".dll"):
                wanted.append(f"binaries/{folder}/{interface.modelIdentifier}{ext}")
    if not any(w in names for w in wanted):
        present = sorted({n.split("/")[1] for n in names if n.startswith("binaries/") and n.count("/") >= 2})
        raise FmuConfigError(
            f"FMU {path.name} has no binary for this platform ({_platform_folders(version)[0]}); "
            f"it has binaries for {present or 'no platform'}")
    directory = Path(tempfile.mkdtemp(prefix=f"esn-fmu-{path.stem}-"))
    try:
        with zipfile.ZipFile(path) as zf:
            zf.extractall(directory)
    except Exception as exc:
        shutil.rmtree(directory, ignore_errors=True)
        raise FmuConfigError(f"FMU {path.name} cannot be extracted: {exc}") from exc
    variables = {v.name: v for v in md.modelVariables}
    return FmuArchive(path=path, directory=directory, model_description=md, fmi_version=version, variables=variables)


def describe_fmu(path: str | os.PathLike[str]) -> str:
    """What ``esn-fmu inspect`` prints: FMI version, interfaces and every variable."""
    with open_fmu(path) as archive:
        md = archive.model_description
        lines = [f"{archive.name}: FMI {md.fmiVersion}, model {md.modelName!r}",
                 f"  interfaces: {', '.join(archive.interfaces)}"]
        if md.description:
            lines.append(f"  description: {md.description}")
        de = md.defaultExperiment
        if de is not None and de.stepSize is not None:
            lines.append(f"  default step size: {de.stepSize}")
        for interface in (md.coSimulation, md.modelExchange):
            if interface is not None and interface.canBeInstantiatedOnlyOncePerProcess:
                lines.append("  can be instantiated only once per process")
                break
        groups = {"input": "inputs", "output": "outputs", "parameter": "parameters"}
        for causality, title in groups.items():
            rows = [v for v in md.modelVariables if v.causality == causality]
            lines.append(f"  {title} ({len(rows)}):")
            for v in rows:
                shape = f"[{','.join(map(str, v.shape))}]" if v.shape else ""
                lines.append(f"    {v.name + shape:16s} {v.type:8s} causality={v.causality} "
                             f"variability={v.variability} start={v.start}"
                             + (f"  ({v.description})" if v.description else ""))
        others = [v for v in md.modelVariables if v.causality not in groups]
        if others:
            lines.append(f"  other variables ({len(others)}): " + ", ".join(f"{v.name} ({v.causality})" for v in others))
        return "\n".join(lines)


# ---------------------------------------------------------------------------------------------
# variable mapping

_ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")
_FLOAT_TYPES = ("Real", "Float64")


@dataclass(frozen=True)
class _Mapped:
    """A variable (or one element of an FMI 3 array) resolved to its value reference."""

    name: str
    variable: Any
    value_reference: int
    size: int
    element: int | None


def _resolve(archive: FmuArchive, name: str, role: str) -> _Mapped:
    var = archive.variables.get(name)
    if var is not None:
        size = int(np.prod(var.shape)) if var.shape else 1
        return _Mapped(name, var, var.valueReference, size, None)
    match = _ELEMENT.match(name)
    if match and match["base"] in archive.variables:
        var = archive.variables[match["base"]]
        size = int(np.prod(var.shape)) if var.shape else 1
        index = int(match["index"])
        if not var.shape:
            raise FmuConfigError(f"FMU {archive.name}: {role} {name!r}: {match['base']!r} is not an array")
        if index >= size:
            raise FmuConfigError(f"FMU {archive.name}: {role} {name!r}: index {index} is out of range "
                                 f"(array of {size}, indices are 0-based)")
        return _Mapped(name, var, var.valueReference, size, index)
    lowered = {n.lower(): n for n in archive.variables}
    close = [lowered[n] for n in difflib.get_close_matches(name.lower(), list(lowered), n=5, cutoff=0.5)]
    hint = f"; close matches: {', '.join(close)}" if close else ""
    raise FmuConfigError(f"FMU {archive.name} has no variable {name!r} for the {role}{hint}")


def _require(archive: FmuArchive, mapped: _Mapped, role: str, causalities: Sequence[str]) -> None:
    v = mapped.variable
    if v.type not in _FLOAT_TYPES:
        raise FmuConfigError(f"FMU {archive.name}: the {role} {mapped.name!r} has type {v.type}; "
                             f"esn-fmu maps {'/'.join(_FLOAT_TYPES)} variables only")
    if v.causality not in causalities:
        options = [n for n, x in archive.variables.items() if x.causality in causalities and x.type in _FLOAT_TYPES]
        raise FmuConfigError(f"FMU {archive.name}: the {role} {mapped.name!r} has causality {v.causality!r}; "
                             f"it must be {' or '.join(causalities)} (candidates: {', '.join(options) or 'none'})")


def _settable(archive: FmuArchive, mapped: _Mapped) -> None:
    v = mapped.variable
    if v.type not in _FLOAT_TYPES:
        raise FmuConfigError(f"FMU {archive.name}: parameter {mapped.name!r} has type {v.type}; "
                             f"esn-fmu sets {'/'.join(_FLOAT_TYPES)} values only")
    if v.variability == "constant" or v.causality in ("calculatedParameter", "independent") or (
            v.causality in ("output", "local") and v.initial not in ("exact", "approx")):
        raise FmuConfigError(f"FMU {archive.name}: {mapped.name!r} (causality {v.causality}, variability "
                             f"{v.variability}, initial {v.initial}) cannot be set; parameters, inputs and "
                             "variables with an exact or approximate start value can")


# ---------------------------------------------------------------------------------------------
# the plant


@dataclass(frozen=True, slots=True, kw_only=True)
class FmuPlantConfig:
    """How the controller drives an FMU.

    Parameters
    ----------
    path
        The ``.fmu`` file.
    input, output
        Names of the FMU variables that receive ``ū`` and give ``y`` (FMI 3
        array elements as ``u[0]``).
    step_size
        Communication step ``h`` (model time units per controller sample).
    parameters
        Parameters and start values set by name before initialisation: a float,
        or a sequence for an array.
    interface
        ``"auto"`` (co-simulation if offered, else model exchange), ``"cs"`` or ``"me"``.
    input_scale, input_offset, output_scale, output_offset
        ``u_fmu = input_scale * ū + input_offset`` and ``y = output_scale * y_fmu + output_offset``,
        for FMUs whose units differ from the controller's range.
    start_time
        ``t_0``; the communication times are ``t_0 + k h``.
    tolerance
        Relative tolerance of the model-exchange solver.
    """

    path: Path
    input: str = "u"
    output: str = "y"
    step_size: float = 1.0
    parameters: tuple[tuple[str, float | tuple[float, ...]], ...] = ()
    interface: str = "auto"
    input_scale: float = 1.0
    input_offset: float = 0.0
    output_scale: float = 1.0
    output_offset: float = 0.0
    start_time: float = 0.0
    tolerance: float = 1e-8

    def __post_init__(self) -> None:
        object.__setattr__(self, "path", Path(self.path))
        if isinstance(self.parameters, Mapping):
            object.__setattr__(self, "parameters", tuple(self.parameters.items()))
        object.__setattr__(self, "parameters", tuple(
            (str(k), tuple(float(x) for x in v) if isinstance(v, (list, tuple, np.ndarray)) else float(v))
            for k, v in self.parameters))
        if not (math.isfinite(self.step_size) and self.step_size > 0):
            raise ConfigError(f"FMU step size h={self.step_size!r} is not allowed: must be a finite number > 0")
        if self.interface not in ("auto", "cs", "me"):
            raise ConfigError(f"FMU interface={self.interface!r}: choose auto, cs or me")
        for name in ("input_scale", "input_offset", "output_scale", "output_offset", "start_time", "tolerance"):
            if not math.isfinite(getattr(self, name)):
                raise ConfigError(f"FMU {name}={getattr(self, name)!r}: must be finite")
        if self.output_scale == 0 or self.input_scale == 0:
            raise ConfigError("FMU input_scale and output_scale must not be 0")

    def to_dict(self) -> dict[str, Any]:
        return {
            "path": str(self.path), "input": self.input, "output": self.output, "step_size": self.step_size,
            "parameters": {k: list(v) if isinstance(v, tuple) else v for k, v in self.parameters},
            "interface": self.interface, "input_scale": self.input_scale, "input_offset": self.input_offset,
            "output_scale": self.output_scale, "output_offset": self.output_offset,
            "start_time": self.start_time, "tolerance": self.tolerance,
        }


_STATUS = ("ok", "warning", "discard", "error", "fatal", "pending")
_LEVELS = (logging.DEBUG, logging.WARNING, logging.WARNING, logging.ERROR, logging.CRITICAL, logging.INFO)


class _NoInput:
    """fmpy's solver asks its input object to apply itself; the plant has set the input already."""

    def apply(self, time: float, **_: Any) -> None:
        pass


class FmuPlant:
    """One FMU instance per seed, stepped in lockstep, behind the plant protocol.

    Examples
    --------
    >>> from plant_models.fmus import build_fmu
    >>> plant = FmuPlant(FmuPlantConfig(path=build_fmu("nonlinear_plant", 2)))
    >>> plant.reset(seeds=np.arange(2))
    array([0., 0.])
    >>> plant.step(np.array([0.155, 0.0])).round(3)
    array([0.966, 0.   ])
    >>> plant.close()
    """

    step_counter: Any = None
    """A ``multiprocessing.Value`` set to the step about to run, so an isolating parent can name it."""

    def __init__(self, config: FmuPlantConfig, archive: FmuArchive | None = None) -> None:
        self.config = config
        self._own_archive = archive is None
        self.archive = archive if archive is not None else open_fmu(config.path)
        try:
            self._setup()
        except BaseException:
            self.close()
            raise

    # -- set-up, once per plant -------------------------------------------------------------

    def _setup(self) -> None:
        a, cfg = self.archive, self.config
        md = a.model_description
        if cfg.interface == "cs" and md.coSimulation is None:
            raise FmuConfigError(f"FMU {a.name} offers no co-simulation (interfaces: {', '.join(a.interfaces)})")
        if cfg.interface == "me" and md.modelExchange is None:
            raise FmuConfigError(f"FMU {a.name} offers no model exchange (interfaces: {', '.join(a.interfaces)})")
        self.model_exchange = cfg.interface == "me" or (cfg.interface == "auto" and md.coSimulation is None)
        self._interface = md.modelExchange if self.model_exchange else md.coSimulation
        self.input = _resolve(a, cfg.input, "input")
        _require(a, self.input, "input", ("input",))
        self.output = _resolve(a, cfg.output, "output")
        _require(a, self.output, "output", ("output",))
        self.parameters = []
        for name, value in cfg.parameters:
            mapped = _resolve(a, name, "parameter")
            _settable(a, mapped)
            values = np.atleast_1d(np.asarray(value, dtype=np.float64))
            expected = 1 if mapped.element is not None else mapped.size
            if values.size != expected:
                raise FmuConfigError(f"FMU {a.name}: parameter {name!r} takes {expected} value(s), got {values.size}")
            self.parameters.append((mapped, values))
        self._load_library()
        self._in_buf = (c_double * self.input.size)(*self._start_values(self.input))
        self._out_buf = (c_double * self.output.size)()
        self._in_vr = (c_uint * 1)(self.input.value_reference)
        self._out_vr = (c_uint * 1)(self.output.value_reference)
        self._in_index = self.input.element or 0
        self._out_index = self.output.element or 0
        self._instances: list[c_void_p] = []
        self._solvers: list[Any] = []
        self._k = 0
        self._nx = md.numberOfContinuousStates if self.model_exchange else 0
        self._nz = md.numberOfEventIndicators if self.model_exchange else 0
        self._callback_error: BaseException | None = None

    def _start_values(self, mapped: _Mapped) -> list[float]:
        start = mapped.variable.start
        if start is None:
            return [0.0] * mapped.size
        values = [float(x) for x in str(start).split()]
        return values if len(values) == mapped.size else [values[0]] * mapped.size

    def _load_library(self) -> None:
        from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
        from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE
        from fmpy import calloc, free

        a = self.archive
        ident = self._interface.modelIdentifier
        kwargs = dict(unzipDirectory=str(a.directory), modelIdentifier=ident, instanceName=a.path.stem)
        md = a.model_description
        try:
            if a.fmi_version == 2:
                cls = FMU2Model if self.model_exchange else FMU2Slave
                self.lib = cls(guid=md.guid, **kwargs)
                callbacks = fmi2CallbackFunctions()
                callbacks.logger = fmi2CallbackLoggerTYPE(self._log_fmi2)
                callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
                callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
                self._callbacks = callbacks
                self._set = self.lib.dll.fmi2SetReal
                self._get = self.lib.dll.fmi2GetReal
                for f in (self._set, self._get):
                    f.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double)]
                    f.restype = c_int
                if not self.model_exchange:
                    self._do_step = self.lib.dll.fmi2DoStep
                    self._do_step.argtypes = [c_void_p, c_double, c_double, c_int]
                    self._do_step.restype = c_int
            else:
                from fmpy.fmi3 import FMU3Model, FMU3Slave, fmi3LogMessageCallback

                cls = FMU3Model if self.model_exchange else FMU3Slave
                self.lib = cls(guid=md.guid, **kwargs)
                self._callbacks = fmi3LogMessageCallback(self._log_fmi3)
                self._set = self.lib.dll.fmi3SetFloat64
                self._get = self.lib.dll.fmi3GetFloat64
                for f in (self._set, self._get):
                    f.argtypes = [c_void_p, POINTER(c_uint), c_size_t, POINTER(c_double), c_size_t]
                    f.restype = c_int
                if not self.model_exchange:
                    self._do_step = self.lib.dll.fmi3DoStep
                    self._do_step.argtypes = [c_void_p, c_double, c_double, c_bool, POINTER(c_bool),
                                              POINTER(c_bool), POINTER(c_bool), POINTER(c_double)]
                    self._do_step.restype = c_int
                    self._flags = (c_bool(), c_bool(), c_bool(), c_double())
        except FmuConfigError:
            raise
        except Exception as exc:
            raise FmuConfigError(f"FMU {a.name}: its binary cannot be loaded: {exc}") from exc

    def _log_fmi2(self, env: Any, instance: bytes | None, status: int, category: bytes | None,
                  message: bytes | None) -> None:
        self._log(instance, status, category, message)

    def _log_fmi3(self, env: Any, status: int, category: bytes | None, message: bytes | None) -> None:
        self._log(None, status, category, message)

    def _log(self, instance: bytes | None, status: int, category: bytes | None, message: bytes | None) -> None:
        text = (message or b"").decode("utf-8", "replace")
        cat = (category or b"").decode("utf-8", "replace")
        who = (instance or b"").decode("utf-8", "replace") or self.archive.name
        level = _LEVELS[status] if 0 <= status < len(_LEVELS) else logging.ERROR
        logger.log(level, "%s [%s] %s: %s", who, _STATUS[status] if 0 <= status < 6 else status, cat, text)

    # -- the protocol -------------------------------------------------------------------------

    def _fail(self, what: str, seed: int | None = None, exc: BaseException | None = None) -> FMUError:
        t = self.config.start_time + self._k * self.config.step_size
        where = f" (seed {seed})" if seed is not None else ""
        detail = f": {exc}" if exc is not None else ""
        return FMUError(f"FMU {self.archive.name}: {what} at step {self._k}, t = {t:g}{where}{detail}")

    def reset(self, *, seeds: np.ndarray) -> np.ndarray:
        """Free any previous instances and start one instance per seed at rest (``t_0``)."""
        self._free_instances()
        self.check_batch_size(len(seeds))
        self._k = 0
        for i, seed in enumerate(seeds):
            try:
                self._instances.append(self._instantiate(f"{self.archive.path.stem}_seed{int(seed)}"))
                self._initialise(self._instances[-1])
            except FMUError:
                raise
            except Exception as exc:
                raise self._fail("initialisation failed", int(seed), exc) from exc
        self._seeds = np.asarray(seeds)
        if self.model_exchange:
            self._solvers = [self._make_solver(c) for c in self._instances]
        return self._read_outputs()

    def check_batch_size(self, n: int) -> None:
        """Refuse ``n > 1`` instances of an FMU that can be instantiated only once per process."""
        if self._interface.canBeInstantiatedOnlyOncePerProcess and n > 1:
            raise FmuConfigError(
                f"FMU {self.archive.name} can be instantiated only once per process, but {n} seeds need "
                f"{n} instances: run one seed per process (--isolate with --chunk-size 1)")

    def _instantiate(self, name: str) -> c_void_p:
        a, lib = self.archive, self.lib
        resources = (a.directory / "resources").as_uri()
        if a.fmi_version == 2:
            from fmpy.fmi2 import fmi2CoSimulation, fmi2ModelExchange

            kind = fmi2ModelExchange if self.model_exchange else fmi2CoSimulation
            comp = lib.fmi2Instantiate(name.encode(), kind, a.model_description.guid.encode(), resources.encode(),
                                       byref(self._callbacks), 0, 0)
        else:
            path = str(a.directory / "resources").encode()
            token = a.model_description.instantiationToken.encode()
            if self.model_exchange:
                comp = lib.fmi3InstantiateModelExchange(name.encode(), token, path, False, False, None,
                                                        self._callbacks)
            else:
                from fmpy.fmi3 import fmi3IntermediateUpdateCallback

                comp = lib.fmi3InstantiateCoSimulation(name.encode(), token, path, False, False, False, False,
                                                       None, 0, None, self._callbacks,
                                                       fmi3IntermediateUpdateCallback())
        if not comp:
            raise FmuConfigError(f"FMU {a.name}: instantiation failed (see the log for the FMU's message)")
        return comp

    def _initialise(self, comp: c_void_p) -> None:
        lib, v3 = self.lib, self.archive.fmi_version == 3
        t0 = self.config.start_time
        if v3:
            lib.fmi3EnterInitializationMode(comp, False, 0.0, t0, False, 0.0)
        else:
            lib.fmi2SetupExperiment(comp, 0, 0.0, t0, 0, 0.0)
            lib.fmi2EnterInitializationMode(comp)
        for mapped, values in self.parameters:
            if mapped.element is not None:
                buf = self._read(comp, mapped)
                buf[mapped.element] = values[0]
                values = np.asarray(buf)
            self._write(comp, mapped.value_reference, values, f"setting {mapped.name!r}")
        self._write_input(comp, self.config.input_offset)
        if v3:
            lib.fmi3ExitInitializationMode(comp)
        else:
            lib.fmi2ExitInitializationMode(comp)
        if self.model_exchange:
            self._settle_events(comp)
            if v3:
                lib.fmi3EnterContinuousTimeMode(comp)
            else:
                lib.fmi2EnterContinuousTimeMode(comp)

    def _settle_events(self, comp: c_void_p) -> None:
        lib = self.lib
        if self.archive.fmi_version == 2:
            from fmpy.fmi2 import fmi2EventInfo

            info = fmi2EventInfo()
            info.newDiscreteStatesNeeded = 1
            while info.newDiscreteStatesNeeded:
                lib.fmi2NewDiscreteStates(comp, byref(info))
                if info.terminateSimulation:
                    raise self._fail("the FMU asked to terminate during initialisation")
        else:
            flags = [c_bool(True)] + [c_bool() for _ in range(4)]
            next_time = c_double()
            while flags[0].value:
                lib.fmi3UpdateDiscreteStates(comp, *(byref(f) for f in flags), byref(next_time))
                if flags[1].value:
                    raise self._fail("the FMU asked to terminate during initialisation")

    def _read(self, comp: c_void_p, mapped: _Mapped) -> list[float]:
        buf = (c_double * mapped.size)()
        vr = (c_uint * 1)(mapped.value_reference)
        status = self._get(comp, vr, 1, buf, mapped.size) if self.archive.fmi_version == 3 else \
            self._get(comp, vr, 1, buf)
        if status > 1:
            raise self._fail(f"reading {mapped.name!r} returned {_STATUS[min(status, 5)]}")
        return list(buf)

    def _write(self, comp: c_void_p, vr: int, values: np.ndarray, what: str) -> None:
        buf = (c_double * values.size)(*values.tolist())
        ref = (c_uint * 1)(vr)
        status = self._set(comp, ref, 1, buf, values.size) if self.archive.fmi_version == 3 else \
            self._set(comp, ref, 1, buf)
        if status > 1:
            raise FmuConfigError(f"FMU {self.archive.name}: {what} returned {_STATUS[min(status, 5)]}: the "
                                 "value cannot be set (see the log for the FMU's message)")

    def _write_input(self, comp: c_void_p, value: float) -> int:
        self._in_buf[self._in_index] = value
        if self.archive.fmi_version == 3:
            return self._set(comp, self._in_vr, 1, self._in_buf, self.input.size)
        return self._set(comp, self._in_vr, 1, self._in_buf)

    def _read_outputs(self) -> np.ndarray:
        out = np.empty(len(self._instances))
        v3 = self.archive.fmi_version == 3
        for i, comp in enumerate(self._instances):
            status = self._get(comp, self._out_vr, 1, self._out_buf, self.output.size) if v3 else \
                self._get(comp, self._out_vr, 1, self._out_buf)
            if status > 1:
                raise self._fail(f"reading the output {self.output.name!r} returned {_STATUS[min(status, 5)]}",
                                 int(self._seeds[i]))
            out[i] = self._out_buf[self._out_index]
        y = self.config.output_scale * out + self.config.output_offset
        bad = np.flatnonzero(~np.isfinite(y))
        if bad.size:
            raise self._fail(f"the output {self.output.name!r} is {y[bad[0]]}", int(self._seeds[bad[0]]))
        return y

    def step(self, u_bar: np.ndarray) -> np.ndarray:
        """Apply ``ū_k`` to every instance, advance one communication step, return ``y_{k+1}``."""
        cfg = self.config
        t = cfg.start_time + self._k * cfg.step_size
        t_next = cfg.start_time + (self._k + 1) * cfg.step_size
        u = cfg.input_scale * np.asarray(u_bar, dtype=np.float64) + cfg.input_offset
        if self.step_counter is not None:  # shared with a parent process that reports crashes
            self.step_counter.value = self._k
        if self.model_exchange:
            self._step_model_exchange(u, t, t_next)
        else:
            self._step_co_simulation(u, t, t_next - t)
        self._k += 1
        return self._read_outputs()

    def _step_co_simulation(self, u: np.ndarray, t: float, h: float) -> None:
        v3 = self.archive.fmi_version == 3
        do_step = self._do_step
        flags = [byref(f) for f in self._flags] if v3 else None
        for i, comp in enumerate(self._instances):
            status = self._write_input(comp, float(u[i]))
            if status > 1:
                raise self._fail(f"setting the input returned {_STATUS[min(status, 5)]}", int(self._seeds[i]))
            status = do_step(comp, t, h, True, *flags) if v3 else do_step(comp, t, h, 1)
            if status > 1:
                raise self._fail(f"doStep returned {_STATUS[min(status, 5)]}", int(self._seeds[i]))

    # -- model exchange ----------------------------------------------------------------------

    def _make_solver(self, comp: c_void_p) -> Any:
        from fmpy.sundials import CVodeSolver

        lib, v3 = self.lib, self.archive.fmi_version == 3

        def guarded(name: str):
            fn = getattr(lib, name)

            def call(*args):
                if self._callback_error is not None:
                    return
                try:
                    status = fn(comp, *args)
                except BaseException as exc:  # ctypes would swallow it: keep it for step() to raise
                    self._callback_error = exc
                else:
                    if isinstance(status, int) and status > 1:
                        self._callback_error = FMUError(f"{name} returned {_STATUS[min(status, 5)]}")
            return call

        prefix = "fmi3" if v3 else "fmi2"
        names = {"get_x": "GetContinuousStates", "set_x": "SetContinuousStates",
                 "get_dx": "GetContinuousStateDerivatives" if v3 else "GetDerivatives",
                 "get_z": "GetEventIndicators", "get_nominals": "GetNominalsOfContinuousStates",
                 "set_time": "SetTime"}
        callbacks = {key: guarded(prefix + name) for key, name in names.items()}
        return CVodeSolver(nx=self._nx, nz=self._nz, **callbacks, input=_NoInput(),
                           startTime=self.config.start_time, maxStep=self.config.step_size,
                           relativeTolerance=self.config.tolerance, maxNumSteps=100_000)

    def _step_model_exchange(self, u: np.ndarray, t: float, t_next: float) -> None:
        lib, v3 = self.lib, self.archive.fmi_version == 3
        for i, (comp, solver) in enumerate(zip(self._instances, self._solvers)):
            seed = int(self._seeds[i])
            if self._write_input(comp, float(u[i])) > 1:
                raise self._fail("setting the input failed", seed)
            try:
                solver.reset(t)  # the input may have jumped at t
                solver.step(t, t_next)
            except Exception as exc:
                error = self._callback_error or exc
                self._callback_error = None
                raise self._fail("the model-exchange solver failed", seed, error) from error
            if self._callback_error is not None:
                error, self._callback_error = self._callback_error, None
                raise self._fail("a model-exchange callback failed", seed, error) from error
            try:
                (lib.fmi3SetTime if v3 else lib.fmi2SetTime)(comp, t_next)
                if v3:
                    flags = (c_bool(), c_bool())
                    lib.fmi3CompletedIntegratorStep(comp, True, byref(flags[0]), byref(flags[1]))
                else:
                    from fmpy.fmi2 import fmi2Boolean

                    flags = (fmi2Boolean(), fmi2Boolean())
                    lib.fmi2CompletedIntegratorStep(comp, 1, byref(flags[0]), byref(flags[1]))
            except Exception as exc:
                raise self._fail("completing the integrator step failed", seed, exc) from exc
            if flags[0].value:
                raise self._fail("the FMU has events, which esn-fmu's model-exchange stepping does not handle",
                                 seed)

    # -- clean-up ----------------------------------------------------------------------------

    def _free_instances(self) -> None:
        self._solvers = []
        lib = getattr(self, "lib", None)
        v3 = self.archive.fmi_version == 3
        for comp in getattr(self, "_instances", []):
            try:
                (lib.fmi3Terminate if v3 else lib.fmi2Terminate)(comp)
            except Exception as exc:  # a failed instance may refuse to terminate; free it anyway
                logger.debug("terminate failed: %s", exc)
            try:
                (lib.fmi3FreeInstance if v3 else lib.fmi2FreeInstance)(comp)
            except Exception as exc:
                logger.debug("freeInstance failed: %s", exc)
        self._instances = []

    def close(self) -> None:
        """Free every instance, unload the library and (if this plant opened it) remove the extracted FMU."""
        if getattr(self, "archive", None) is None:
            return
        self._free_instances()
        lib = getattr(self, "lib", None)
        if lib is not None:
            try:
                lib.freeLibrary()
            except Exception as exc:
                logger.debug("freeLibrary failed: %s", exc)
            self.lib = None
        if self._own_archive:
            self.archive.close()
        self.archive = None

    def __repr__(self) -> str:
        name = self.archive.name if self.archive is not None else "closed"
        return f"FmuPlant({name!r}, input={self.config.input!r}, output={self.config.output!r})"
