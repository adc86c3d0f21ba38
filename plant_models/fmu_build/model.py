"""What an FMU of the framework is: its variables (:class:`FmuVariable`) and its model
(:class:`FmuModel`: the C source, the variables, the capabilities), and the C files it compiles
(:func:`model_sources`). The one description a model's ``modelDescription.xml`` and
``variables.h`` are generated from (:mod:`.description`) and its binary built from
(:mod:`.build`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "SOURCE_DIR",
    "FmuBuildError",
    "TYPE_CODES",
    "FmuVariable",
    "FmuModel",
    "model_sources",
    "c_sources",
]

SOURCE_DIR = Path(__file__).resolve().parent.parent / "fmu"
"""The C sources: ``framework/`` (each FMI version's API over ``model.h``) and the models'."""


class FmuBuildError(RuntimeError):
    """The C compiler (or the packaging) failed; the message has the compiler output."""


TYPE_CODES = {"Float64": 0, "Float32": 1, "Int32": 2, "Boolean": 3, "Enumeration": 4, "String": 5}
"""The C framework's VT_... codes (model.h) of each variable type."""


@dataclass(frozen=True)
class FmuVariable:
    """One variable: ``Float64`` unless ``type`` says otherwise (an array if ``start`` is a tuple).

    ``type`` is one of :data:`TYPE_CODES`; ``Float32`` is ``Real`` in FMI 1 and 2, ``Int32``
    is ``Integer``; an ``Enumeration`` names its ``items`` (values 1, 2, ...).
    """

    name: str
    causality: str  # input, output, parameter, local
    start: float | int | bool | str | tuple[float, ...]
    variability: str = "continuous"  # continuous, discrete, fixed, tunable
    description: str = ""
    initial: str | None = None
    derivative_of: str | None = None
    state: bool = False
    type: str = "Float64"
    items: tuple[str, ...] = ()
    min: float | None = None
    max: float | None = None
    unit: str | None = None
    nominal: float | None = None
    finite: bool = False
    """The FMU refuses a value that is not a finite number (the exported controller's
    measurements: a NaN sensor reading is an error, not a NaN input)."""

    @property
    def size(self) -> int:
        return len(self.start) if isinstance(self.start, tuple) else 1

    @property
    def settable(self) -> bool:
        return self.causality in ("input", "parameter")

    @property
    def set_code(self) -> str:
        """Who may set it, and when, as the framework's ``SET_*`` (model.h)."""
        if self.causality == "input":
            return "SET_INPUT"
        if self.causality == "parameter":
            return "SET_FIXED" if self.variability == "fixed" else "SET_TUNABLE"
        return "SET_NEVER"


@dataclass(frozen=True)
class FmuModel:
    name: str
    description: str
    source: str
    variables: tuple[FmuVariable, ...]
    model_exchange: bool = False
    step_size: float = 1.0
    event_indicators: tuple[str, ...] = ()
    """Local variables holding the event indicators (their number is the FMU's
    numberOfEventIndicators)."""
    stop_time: float | None = None
    """The DefaultExperiment's stopTime (omitted if ``None``)."""
    folder: str | Path = "models"
    """Where ``source`` lives under ``plant_models/fmu/`` (``zoo`` for the plant zoo), or an
    absolute path (a model built by another package, as esn-fmu's exported controller)."""
    extra_sources: tuple[str, ...] = ()
    """More C files of the model in ``folder``, compiled with ``source``."""
    lifecycle: bool = False
    """The model implements ``model_instantiate``, ``model_restart`` and ``model_free``
    (``model.h``); otherwise the generated ``variables.h`` defines them as doing nothing."""
    internal_reals: int = 0
    """Doubles of the model's own storage after its variables in ``r[]`` (zero at every reset,
    then ``model_restart``'s; saved with the FMU state)."""
    can_get_and_set_state: bool = False
    """Declare FMI's get/set and (de)serialize FMU state (the framework implements them for every
    model without String variables)."""
    variable_step: bool = True
    """``canHandleVariableCommunicationStepSize``."""

    def offsets(self) -> dict[str, int]:
        out, offset = {}, 0
        for v in self.variables:
            out[v.name] = offset
            offset += v.size
        return out


def model_sources(model: FmuModel, fmi_version: int) -> list[Path]:
    """The framework's and the model's files (headers the models share: tank.h, zoo.h)."""
    folder = SOURCE_DIR / model.folder
    own = [folder / model.source, *(folder / f for f in model.extra_sources)]
    return [
        SOURCE_DIR / "framework" / "model.h",
        SOURCE_DIR / "framework" / "common.c",
        SOURCE_DIR / "framework" / "sha256.h",
        SOURCE_DIR / "framework" / "sha256.c",
        SOURCE_DIR / "framework" / f"fmi{fmi_version}_plant.c",
        *own,
        *sorted(folder.glob("*.h")),
    ]


def c_sources(model: FmuModel, fmi_version: int) -> list[str]:
    """The C files an FMU of ``model`` compiles (in its ``sources/``): the framework's shared
    helpers, its FMI version's API, the model's own files."""
    return [p.name for p in model_sources(model, fmi_version) if p.suffix == ".c"]
