"""The paper's plants (and two more) as FMUs, built from C source on first use and cached.

One description per model (below) is the single source of its variables: the
FMI 2.0 and FMI 3.0 ``modelDescription.xml`` and the C header ``variables.h``
(offsets, value references, start values) are all generated from it, and the
C sources in ``plant_models/fmu/`` implement the FMI API once for every model.

Models:

* ``nonlinear_plant``: Nonlinear 1 / Nonlinear 2 / switching (discrete time,
  co-simulation; one ``doStep`` is one sample).  Parameters ``before`` and
  ``after`` hold ``[c, a, b, g, q]``, ``switch_step`` the first step with ``after``.
* ``tank``: a continuous-time nonlinear tank, ``A dh/dt = k_in u - k_out sqrt(h)``,
  co-simulation (RK4 substeps) and model exchange.
* ``faulty``: a test plant that fails at ``fail_step`` (error, discard, NaN or a
  segfault, by ``fail_mode``).

FMI 3 FMUs declare ``before``, ``after`` and the faulty plant's ``u`` as arrays;
FMI 2 FMUs name their elements ``before[0]`` ... (structured naming).

Build them all with ``esn-fmu build-fmus`` (or :func:`build_fmu`); the cache
lives in ``$ESN_FMU_CACHE`` or ``~/.cache/esn-fmu/fmus`` and is keyed by a hash
of the sources, the description and the compiler command.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from xml.sax.saxutils import quoteattr

__all__ = ["FmuVariable", "FmuModel", "MODELS", "build_fmu", "cache_dir", "FmuBuildError", "platform_folder"]

logger = logging.getLogger(__name__)

SOURCE_DIR = Path(__file__).resolve().parent / "fmu"


class FmuBuildError(RuntimeError):
    """The C compiler (or the packaging) failed; the message has the compiler output."""


@dataclass(frozen=True)
class FmuVariable:
    """One Float64 variable (an array if ``start`` is a tuple)."""

    name: str
    causality: str  # input, output, parameter, local
    start: float | tuple[float, ...]
    variability: str = "continuous"  # continuous, fixed, tunable
    description: str = ""
    initial: str | None = None
    derivative_of: str | None = None
    state: bool = False

    @property
    def size(self) -> int:
        return len(self.start) if isinstance(self.start, tuple) else 1

    @property
    def settable(self) -> bool:
        return self.causality in ("input", "parameter")


@dataclass(frozen=True)
class FmuModel:
    name: str
    description: str
    source: str
    variables: tuple[FmuVariable, ...]
    model_exchange: bool = False
    step_size: float = 1.0
    scalarise_fmi3: tuple[str, ...] = field(default=())
    event_indicators: tuple[str, ...] = ()
    """Local variables holding the event indicators (their number is the FMU's numberOfEventIndicators)."""

    def offsets(self) -> dict[str, int]:
        out, offset = {}, 0
        for v in self.variables:
            out[v.name] = offset
            offset += v.size
        return out


def _tank_variables(*extra: FmuVariable) -> tuple[FmuVariable, ...]:
    """The variables every tank shares (input, level, its derivative, area, gains, CS substeps)."""
    return (
        FmuVariable("u", "input", 0.0, description="inflow command"),
        FmuVariable("y", "output", 0.0, initial="calculated", description="level"),
        FmuVariable("h", "local", 0.0, initial="exact", state=True, description="level (state)"),
        FmuVariable("der(h)", "local", 0.0, derivative_of="h", description="d level / dt"),
        FmuVariable("area", "parameter", 1.0, variability="fixed", description="cross-section A"),
        FmuVariable("k_in", "parameter", 1.0, variability="tunable", description="inflow gain"),
        FmuVariable("k_out", "parameter", 0.5, variability="tunable", description="outflow coefficient"),
        *extra,
    )


def _substeps(default: float) -> FmuVariable:
    return FmuVariable("substeps", "parameter", default, variability="fixed",
                       description="RK4 steps per communication step (co-simulation)")


NONLINEAR_1 = (2.0, 4.0, 5.0, 7.0, 8.0)
NONLINEAR_2 = (1.0, 8.0, 7.0, 9.0, 3.0)

MODELS: dict[str, FmuModel] = {m.name: m for m in (
    FmuModel(
        name="nonlinear_plant",
        description="The paper's plants: c y[k+1]^3 = y[k]^a/(b + y[k-1]^6) + (g tanh u[k])^q, one sample per doStep",
        source="nonlinear_plant.c",
        variables=(
            FmuVariable("u", "input", 0.0, description="applied input u_bar"),
            FmuVariable("y", "output", 0.0, initial="exact", description="plant output y[k]"),
            FmuVariable("before", "parameter", NONLINEAR_1, variability="fixed",
                        description="[c, a, b, g, q] before switch_step (Nonlinear 1)"),
            FmuVariable("after", "parameter", NONLINEAR_2, variability="fixed",
                        description="[c, a, b, g, q] from switch_step on (Nonlinear 2)"),
            FmuVariable("switch_step", "parameter", 1e18, variability="fixed",
                        description="first step with the 'after' coefficients (never by default)"),
            FmuVariable("y_prev", "local", 0.0, initial="exact", description="y[k-1]"),
        ),
    ),
    FmuModel(
        name="tank",
        description="Nonlinear tank: area dh/dt = k_in u - k_out sqrt(h), y = h",
        source="tank.c",
        model_exchange=True,
        step_size=0.1,
        variables=_tank_variables(_substeps(10.0)),
    ),
    FmuModel(
        name="overflow_tank",
        description="Tank with an overflow weir (state events): A dh/dt = k_in u - k_out sqrt(h) - "
                    "overflowing k_weir (h - h_weir)",
        source="overflow_tank.c",
        model_exchange=True,
        step_size=0.1,
        event_indicators=("z",),
        variables=_tank_variables(
            FmuVariable("h_weir", "parameter", 0.8, variability="fixed", description="weir crest level"),
            FmuVariable("k_weir", "parameter", 5.0, variability="fixed", description="weir discharge gain"),
            FmuVariable("overflow", "local", 0.0, initial="calculated", description="flow over the weir"),
            FmuVariable("overflowing", "local", 0.0, variability="discrete", initial="exact",
                        description="1 while the level is above the weir (changes at state events)"),
            FmuVariable("z", "local", 0.0, initial="calculated", description="event indicator h - h_weir"),
            _substeps(20.0),
        ),
    ),
    FmuModel(
        name="flush_tank",
        description="Flush tank (events reset the state): A dh/dt = k_in u - k_out sqrt(h); "
                    "h := h_reset when h reaches h_flush",
        source="flush_tank.c",
        model_exchange=True,
        step_size=0.1,
        event_indicators=("z",),
        variables=_tank_variables(
            FmuVariable("h_flush", "parameter", 1.2, variability="fixed", description="level that starts a flush"),
            FmuVariable("h_reset", "parameter", 0.2, variability="fixed", description="level after a flush"),
            FmuVariable("step_events", "parameter", 0.0, variability="fixed",
                        description="1: ask for event mode after every integrator step"),
            FmuVariable("max_flushes", "parameter", -1.0, variability="fixed",
                        description="ask to terminate at the flush after this many (never if negative)"),
            FmuVariable("flushes", "local", 0.0, variability="discrete", initial="exact",
                        description="flushes so far"),
            FmuVariable("z", "local", 0.0, initial="calculated", description="event indicator h_flush - h"),
            _substeps(20.0),
        ),
    ),
    FmuModel(
        name="scheduled_tank",
        description="Tank with a scheduled outflow valve (time events): A dh/dt = k_in u - k_out v sqrt(h), "
                    "v switches between 1 and throttle every period",
        source="scheduled_tank.c",
        model_exchange=True,
        step_size=0.1,
        variables=_tank_variables(
            FmuVariable("period", "parameter", 5.0, variability="fixed", description="time between valve switches"),
            FmuVariable("throttle", "parameter", 0.3, variability="fixed", description="valve opening when throttled"),
            FmuVariable("valve", "local", 1.0, variability="discrete", initial="exact",
                        description="valve opening (changes at time events)"),
            _substeps(20.0),
        ),
    ),
    FmuModel(
        name="faulty",
        description="Test plant y[k+1] = a y[k] + u[0] + u[1] that fails at fail_step",
        source="faulty.c",
        variables=(
            FmuVariable("u", "input", (0.0, 0.0), description="two inputs, added"),
            FmuVariable("y", "output", 0.0, initial="exact"),
            FmuVariable("a", "parameter", 0.5, variability="tunable"),
            FmuVariable("fail_step", "parameter", -1.0, variability="fixed",
                        description="step at which to fail (never if negative)"),
            FmuVariable("fail_mode", "parameter", 1.0, variability="fixed",
                        description="1 error, 2 discard, 3 NaN output, 4 segfault"),
            FmuVariable("fail_seed", "parameter", -1.0, variability="fixed",
                        description="only the instance named ..._seed<fail_seed> fails (all if negative)"),
        ),
    ),
)}


def platform_folder(fmi_version: int) -> str:
    """The ``binaries/`` sub-folder for this machine (FMI 2 and FMI 3 name them differently)."""
    machine = os.uname().machine if hasattr(os, "uname") else "x86_64"
    if sys.platform.startswith("linux"):
        return ("linux64" if machine in ("x86_64", "aarch64") else "linux32") if fmi_version == 2 else f"{machine}-linux"
    if sys.platform == "darwin":
        return "darwin64" if fmi_version == 2 else f"{machine}-darwin"
    return "win64" if fmi_version == 2 else "x86_64-windows"


def _elements(model: FmuModel, fmi_version: int) -> list[tuple[str, FmuVariable, int, int]]:
    """``(name, variable, value reference, offset)`` per FMI variable; FMI 2 expands arrays."""
    offsets = model.offsets()
    out = []
    vr = 0
    for v in model.variables:
        if v.size == 1 or fmi_version == 3:
            out.append((v.name, v, vr, offsets[v.name]))
            vr += 1
        else:
            for i in range(v.size):
                out.append((f"{v.name}[{i}]", v, vr, offsets[v.name] + i))
                vr += 1
    return out


def _c_name(name: str) -> str:
    return name.replace("(", "_").replace(")", "").replace("[", "_").replace("]", "")


def _fmt(x: float) -> str:
    return repr(float(x))


def variables_header(model: FmuModel, fmi_version: int, guid: str) -> str:
    """The generated ``variables.h``: offsets, start values and the value-reference table."""
    offsets = model.offsets()
    n_reals = sum(v.size for v in model.variables)
    lines = [f"/* generated by plant_models.fmus for {model.name}, FMI {fmi_version}.0: do not edit */",
             "#include <stddef.h>", '#include "model.h"']
    for v in model.variables:
        lines.append(f"#define OFF_{_c_name(v.name)} {offsets[v.name]}")
    starts = []
    for v in model.variables:
        starts.extend(v.start if isinstance(v.start, tuple) else (v.start,))
    lines.append(f"const size_t N_REALS = {n_reals};")
    lines.append(f"const size_t N_EVENT_INDICATORS = {len(model.event_indicators)};")
    lines.append(f'const char *MODEL_GUID = "{guid}";')
    lines.append("const double START_VALUES[] = {" + ", ".join(_fmt(s) for s in starts) + "};")
    rows = []
    for name, v, vr, offset in _elements(model, fmi_version):
        count = v.size if fmi_version == 3 else 1
        rows.append(f"    {{{vr}u, {offset}, {count}, {int(v.settable)}}}, /* {name} */")
    lines.append("const VariableInfo VARIABLES[] = {\n" + "\n".join(rows) + "\n};")
    time_vr = len(rows) if fmi_version == 3 else 0xFFFFFFFF
    lines.append(f"const unsigned int TIME_VR = {time_vr}u; /* FMI 3's independent variable */")
    lines.append(f"const size_t N_VARIABLES = {len(rows)};")
    return "\n".join(lines) + "\n"


def _attributes(name: str, v: FmuVariable, vr: int) -> str:
    """The attributes every variable element has, in both FMI versions."""
    attrs = f'name={quoteattr(name)} valueReference="{vr}" causality="{v.causality}" variability="{v.variability}"'
    if v.initial:
        attrs += f' initial="{v.initial}"'
    if v.description:
        attrs += f" description={quoteattr(v.description)}"
    return attrs


def _calculated_output(v: FmuVariable) -> bool:
    return v.causality == "output" and v.initial == "calculated"


def _has_start(v: FmuVariable) -> bool:
    """Derivatives and calculated variables have no start value."""
    return v.derivative_of is None and v.initial != "calculated"


def _header(model: FmuModel, fmi_version: int, guid: str) -> list[str]:
    """The root element's opening tag and the interface elements, for FMI 2.0 or 3.0."""
    ident = model.name
    token = f'guid="{guid}"' if fmi_version == 2 else f'instantiationToken="{guid}"'
    extra = f' numberOfEventIndicators="{len(model.event_indicators)}"' if fmi_version == 2 else ""
    me_extra = ' canGetAndSetFMUstate="false"' if fmi_version == 2 else ' needsCompletedIntegratorStep="true"'
    cs_extra = ' canGetAndSetFMUstate="false"' if fmi_version == 2 else ' hasEventMode="false"'
    lines = [f'<fmiModelDescription fmiVersion="{fmi_version}.0" modelName="{ident}" {token} '
             f'description={quoteattr(model.description)} generationTool="esn-fmu" '
             f'variableNamingConvention="structured"{extra}>']
    if model.model_exchange:
        lines.append(f'  <ModelExchange modelIdentifier="{ident}"{me_extra}/>')
    lines.append(f'  <CoSimulation modelIdentifier="{ident}" canHandleVariableCommunicationStepSize="true" '
                 f'canBeInstantiatedOnlyOncePerProcess="false"{cs_extra}/>')
    return lines


def model_description(model: FmuModel, fmi_version: int, guid: str) -> str:
    """The ``modelDescription.xml`` of ``model`` for FMI 2.0 or 3.0."""
    elems = _elements(model, fmi_version)
    name_to_vr = {name: vr for name, _, vr, _ in elems}
    if fmi_version == 2:
        variables = []
        index = {}
        for i, (name, v, vr, _) in enumerate(elems, start=1):
            index[name] = i
            attrs = _attributes(name, v, vr)
            start = v.start if not isinstance(v.start, tuple) else v.start[int(name.split("[")[1][:-1])]
            if v.derivative_of:
                real = f'<Real derivative="{index[v.derivative_of]}"/>'
            elif not _has_start(v):
                real = "<Real/>"
            else:
                real = f'<Real start="{_fmt(start)}"/>'
            variables.append(f"    <ScalarVariable {attrs}>{real}</ScalarVariable>")
        outputs = [index[n] for n, v, _, _ in elems if v.causality == "output"]
        derivs = [index[n] for n, v, _, _ in elems if v.derivative_of]
        initial = sorted([index[n] for n, v, _, _ in elems if _calculated_output(v)] + derivs)
        structure = ["  <ModelStructure>", "    <Outputs>"] + [f'      <Unknown index="{i}"/>' for i in outputs] + ["    </Outputs>"]
        if derivs:
            structure += ["    <Derivatives>"] + [f'      <Unknown index="{i}"/>' for i in derivs] + ["    </Derivatives>"]
        if initial:
            structure += ["    <InitialUnknowns>"] + [f'      <Unknown index="{i}"/>' for i in initial] + ["    </InitialUnknowns>"]
        structure.append("  </ModelStructure>")
    else:
        variables = []
        for name, v, vr, _ in elems:
            attrs = _attributes(name, v, vr)
            if v.derivative_of:
                attrs += f' derivative="{name_to_vr[v.derivative_of]}"'
            elif _has_start(v):
                start = " ".join(_fmt(s) for s in v.start) if isinstance(v.start, tuple) else _fmt(v.start)
                attrs += f' start="{start}"'
            dims = f'<Dimension start="{v.size}"/>' if v.size > 1 else ""
            variables.append(f"    <Float64 {attrs}>{dims}</Float64>" if dims else f"    <Float64 {attrs}/>")
        variables.append(f'    <Float64 name="time" valueReference="{len(elems)}" causality="independent" '
                         'variability="continuous" description="simulation time"/>')
        outputs = [vr for _, v, vr, _ in elems if v.causality == "output"]
        derivs = [vr for _, v, vr, _ in elems if v.derivative_of]
        initial = [vr for _, v, vr, _ in elems if _calculated_output(v)] + derivs
        structure = ["  <ModelStructure>"]
        structure += [f'    <Output valueReference="{vr}"/>' for vr in outputs]
        structure += [f'    <ContinuousStateDerivative valueReference="{vr}"/>' for vr in derivs]
        structure += [f'    <InitialUnknown valueReference="{vr}"/>' for vr in sorted(initial)]
        structure += [f'    <EventIndicator valueReference="{name_to_vr[n]}"/>' for n in model.event_indicators]
        structure.append("  </ModelStructure>")
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        *_header(model, fmi_version, guid),
        f'  <DefaultExperiment startTime="0.0" stepSize="{_fmt(model.step_size)}"/>',
        "  <ModelVariables>",
        *variables,
        "  </ModelVariables>",
        *structure,
        "</fmiModelDescription>",
        "",
    ])


def cache_dir() -> Path:
    """Where built FMUs are cached: ``$ESN_FMU_CACHE`` or ``~/.cache/esn-fmu/fmus``."""
    return Path(os.environ.get("ESN_FMU_CACHE", Path.home() / ".cache" / "esn-fmu" / "fmus"))


def _headers_dir() -> Path:
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"


def _compiler() -> list[str]:
    cc = os.environ.get("CC") or shutil.which("cc") or shutil.which("gcc")
    if not cc:
        raise FmuBuildError("no C compiler found (set CC, or install gcc)")
    return [cc]


def build_fmu(name: str, fmi_version: int = 2, *, out: str | os.PathLike[str] | None = None,
              force: bool = False) -> Path:
    """Build (or take from the cache) the FMU of model ``name`` for FMI ``fmi_version`` (2 or 3).

    Returns the path of the ``.fmu`` file (in the cache unless ``out`` names a directory).
    """
    if name not in MODELS:
        raise KeyError(f"unknown FMU model {name!r}: choose one of {', '.join(MODELS)}")
    if fmi_version not in (2, 3):
        raise ValueError(f"fmi_version={fmi_version!r}: choose 2 or 3")
    model = MODELS[name]
    sources = [SOURCE_DIR / "framework" / "model.h", SOURCE_DIR / "framework" / "common.c",
               SOURCE_DIR / "framework" / f"fmi{fmi_version}_plant.c", SOURCE_DIR / "models" / model.source]
    cmd = _compiler() + ["-shared", "-fPIC", "-O2", "-std=c99", "-Wall", "-Werror=implicit-function-declaration",
                       "-Wno-format-security"]
    digest = hashlib.sha256()
    generator = Path(__file__).read_bytes()  # the XML and header generation below
    for part in [*(p.read_bytes() for p in sources), generator, repr(model).encode(), " ".join(cmd).encode()]:
        digest.update(part)
    key = digest.hexdigest()[:16]
    guid = "{" + str(uuid.UUID(key * 2)) + "}"
    target_dir = Path(out) if out is not None else cache_dir() / key
    target = target_dir / f"{name}-fmi{fmi_version}.fmu"
    if target.is_file() and not force:
        return target
    target_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="esn-fmu-build-") as tmp:
        tmp_path = Path(tmp)
        (tmp_path / "variables.h").write_text(variables_header(model, fmi_version, guid))
        binary_dir = tmp_path / "fmu" / "binaries" / platform_folder(fmi_version)
        binary_dir.mkdir(parents=True)
        library = binary_dir / f"{name}{'.dylib' if sys.platform == 'darwin' else '.so'}"
        compile_cmd = cmd + [f"-I{tmp_path}", f"-I{SOURCE_DIR / 'framework'}", f"-I{_headers_dir()}",
                             str(sources[1]), str(sources[2]), str(sources[3]), "-o", str(library), "-lm"]
        result = subprocess.run(compile_cmd, capture_output=True, text=True)
        if result.returncode != 0:
            raise FmuBuildError(f"compiling the {name} FMU failed:\n{' '.join(compile_cmd)}\n{result.stderr}")
        (tmp_path / "fmu" / "modelDescription.xml").write_text(model_description(model, fmi_version, guid))
        for src in sources:
            dest = tmp_path / "fmu" / "sources" / src.name
            dest.parent.mkdir(exist_ok=True)
            shutil.copy(src, dest)
        (tmp_path / "fmu" / "sources" / "variables.h").write_text(variables_header(model, fmi_version, guid))
        partial = target.with_name(f".{target.name}.{os.getpid()}.tmp")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as zf:
            for file in sorted((tmp_path / "fmu").rglob("*")):
                if file.is_file():
                    zf.write(file, file.relative_to(tmp_path / "fmu").as_posix())
        os.replace(partial, target)
    logger.info("built %s", target)
    return target
