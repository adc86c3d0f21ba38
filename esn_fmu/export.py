"""The trained controller leaves esn-fmu: one seed's controller as an FMU (FMI 2.0 or 3.0
co-simulation) that any importer runs.

:func:`export_controller` takes a run's saved controller (``run=``, ``seed=``, ``step=``) or a
fresh one drawn exactly as seed ``seed`` of a config would be (``config=``), and writes an FMU
whose C model (``esn_fmu/controller_fmu/esn_controller.c``, on the FMU framework of
``plant_models/fmu/``) steps that controller once per sample period.  The learned state ships as
``resources/controller.bin``, its sha256 compiled into the binary and checked at instantiation.
What the FMU holds and how to connect it: ``docs/export.md``.
"""

from __future__ import annotations

import hashlib
import logging
import os
import re
import struct
import uuid
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .config import MimoPlantConfig, RunConfig
from .errors import ConfigError, EsnFmuError
from .methods import Method
from .scaling import IDENTITY, MAPS
from .signals import SISO, SignalLayout

__all__ = ["export_controller", "ExportError", "ControllerExport", "RESOURCE", "SOURCES"]

logger = logging.getLogger(__name__)

SOURCES = Path(__file__).resolve().parent / "controller_fmu"
"""The controller model's C sources (beside the plant framework's)."""
FORGETTING_MIN = 2.2250738585072014e-308
"""The exported forgetting factor's declared ``min``: the smallest normal double, FMI's inclusive
bound nearest the open one the RLS needs (0 < lambda)."""
RESOURCE = "controller.bin"
"""The learned state's file in the FMU's ``resources/``."""
_MAGIC = b"ESNCTRL2"
_VERSION = 2

# The C model's storage (r[N_START ..]), written once, here: controller_layout.h is generated from
# it (layout_header), and the resource (ControllerExport.resource) is written in its order.
_SCALARS = (
    "LEAK", "P_SCALE", "DIVERGED_AT", "K",  # saved in the resource, in this order
    "LAW", "FEEDFORWARD", "FEEDBACK", "LEARNS", "PREPARED", "S_RLS", "FRESH", "REPORTED", "HOLD",
)  # fmt: skip
"""The storage's scalars (``S_*`` in the C model)."""
_SAVED_SCALARS = 4
"""The first of :data:`_SCALARS` saved in the resource."""
_SAVED = (  # (the C model's name, its size, what the resource holds there), in storage order
    ("E_U_MIN", "ESN_M", "u_min"),
    ("E_U_MAX", "ESN_M", "u_max"),
    ("E_U_REST", "ESN_M", "u_rest"),
    ("E_IN_SCALE", "ESN_M", "input_scale"),
    ("E_IN_OFFSET", "ESN_M", "input_offset"),
    ("E_OUT_SCALE", "ESN_P", "output_scale"),
    ("E_OUT_OFFSET", "ESN_P", "output_offset"),
    ("E_U_F_PREV", "ESN_M", "u_f_prev"),
    ("E_G_P", "ESN_M * ESN_P", "G_P"),  # (m, p): input i's P term sees sum_j G_P[i, j] e_j
    ("E_G_D", "ESN_M * ESN_P", "G_D"),
    ("A_W_RT", "ESN_R * ESN_R", "W_rT"),
    ("A_W_INT", "ESN_P * ESN_DELTA * ESN_R", "W_inT"),  # output j's window meets rows j delta ..
    ("A_W", "ESN_M * ESN_R", "w_out"),  # one readout row per input
    ("A_P", "ESN_R * ESN_R", "P"),
    ("A_Q", "ESN_R", "q"),
    ("A_X_C", "ESN_R", "x_c"),
    ("A_X_L", "ESN_R", "x_l"),
    ("A_X_WASHED", "ESN_R", "x_washed"),
    ("A_Y_WINDOW", "ESN_P * ESN_DELTA", "y_window"),  # (p, delta)
    ("A_U_WINDOW", "ESN_M * ESN_DELTA", "u_window"),  # (m, delta)
)
_UNSAVED = (("E_U_F", "ESN_M"),)
"""After the saved values: this step's u^f per input."""


def _size(expression: str, r: int, delta: int, m: int, p: int) -> int:
    """A :data:`_SAVED` size for these dimensions (a product of the ``ESN_*`` names)."""
    value = 1
    for factor in expression.split(" * "):
        value *= {"ESN_R": r, "ESN_DELTA": delta, "ESN_M": m, "ESN_P": p}[factor]
    return value


def storage_layout() -> str:
    """The C model's storage layout (``S_*``, ``E_*``, ``A_*``, ``N_SAVED``, ``N_STORAGE``), for
    ``controller_layout.h``."""
    lines = ["enum { " + ", ".join(f"S_{name}" for name in _SCALARS) + ", N_SCALARS };"]
    lines.append(f"#define N_SAVED_SCALARS {_SAVED_SCALARS}")
    at = "(N_SCALARS)"
    for name, size, _ in _SAVED:
        lines.append(f"#define {name} {at}")
        at = f"({name} + {size})"
    lines.append(f"#define N_SAVED ({at} - N_SCALARS)")
    for name, size in _UNSAVED:
        lines.append(f"#define {name} {at}")
        at = f"({name} + {size})"
    lines.append(f"#define N_STORAGE {at}")
    return "\n".join(lines)


class ExportError(EsnFmuError, RuntimeError):
    """The controller FMU cannot be built here (no C compiler, or the compiler failed)."""


@dataclass(frozen=True)
class ControllerExport:
    """What an export is made of: the saved arrays of one seed, the maps between the plant's units
    and the controller's (one per element), the P-D law's gain matrices, and what the FMU declares
    (the plant's signals with their units and ranges, the sample period)."""

    method: Method
    arrays: Mapping[str, np.ndarray]
    leak_rate: float
    scaling: Mapping[str, np.ndarray]
    """``input_scale``, ``input_offset`` (one per input), ``output_scale``, ``output_offset``
    (one per output)."""
    gains: tuple[np.ndarray, np.ndarray]
    """``(G_P, G_D)``, each ``(m, p)`` (``[[1]]`` for the paper's loop)."""
    sample_period: float
    step: int
    seed: int
    layout: SignalLayout = SISO
    """The plant's inputs (the controller's outputs) and outputs, in the controller's order."""
    input_units: tuple[str, ...] = ("",)
    output_units: tuple[str, ...] = ("",)
    output_ranges: tuple[tuple[float | None, float | None], ...] = ((None, None),)
    source: str = ""

    @property
    def reservoir_size(self) -> int:
        return int(np.shape(self.arrays["x_c"])[-1])

    @property
    def tap_size(self) -> int:
        return int(np.shape(self.arrays["y_window"])[-1])

    def storage(self) -> int:
        """The doubles of ``esn_controller.c``'s storage (``N_STORAGE``, checked there)."""
        dims = self.reservoir_size, self.tap_size, self.layout.m, self.layout.p
        sizes = [size for _, size, _ in _SAVED] + [size for _, size in _UNSAVED]
        return len(_SCALARS) + sum(_size(size, *dims) for size in sizes)

    def resource(self) -> bytes:
        """``controller.bin``: the header, the saved scalars, the per-element values and the
        arrays, float64 little-endian."""
        law = self.method.spec.law
        a, sc = self.arrays, self.scaling
        head = struct.pack(
            "<8s10I",
            _MAGIC,
            _VERSION,
            self.reservoir_size,
            self.tap_size,
            self.layout.m,
            self.layout.p,
            law.code,
            int(law.feedforward),
            int(law.feedback),
            int(law.learns),
            0,
        )
        scalars = [
            self.leak_rate,
            _scalar(a["p_scale"]),
            float(_scalar(a["diverged_at"])),
            float(self.step),
        ]
        assert len(scalars) == _SAVED_SCALARS
        held = {**a, **sc, "G_P": self.gains[0], "G_D": self.gains[1]}
        dims = self.reservoir_size, self.tap_size, self.layout.m, self.layout.p
        values = [np.asarray(scalars)]
        for name, size, key in _SAVED:
            value = np.ascontiguousarray(held[key], dtype="<f8").reshape(-1)
            if value.size != _size(size, *dims):
                raise ExportError(
                    f"{key} has {value.size} values, the C model's {name} holds {size}"
                )
            values.append(value)
        return head + b"".join(v.tobytes() for v in values)

    def to_plant(self, u_bar: np.ndarray) -> np.ndarray:
        """Normalised inputs (one per input) in the plant's units."""
        return self.scaling["input_scale"] * u_bar + self.scaling["input_offset"]


def _maps(record: Mapping[str, Any], m: int, p: int) -> dict[str, np.ndarray]:
    """The affine maps of a scaling's record (``run.json``'s ``scaling``,
    :meth:`esn_fmu.scaling.Scaling.record`), one per element (``m`` inputs, ``p`` outputs); none
    recorded: the identity (the paper's built-in plants)."""
    identity = IDENTITY.record(0.0)
    return {
        k: np.broadcast_to(
            np.asarray(record.get(k, identity[k]), dtype=np.float64), m if "input" in k else p
        ).copy()
        for k in MAPS
    }


def _scalar(value: Any) -> float:
    return float(np.asarray(value).reshape(-1)[0])


def from_run(
    run: str | os.PathLike[str],
    seed: int,
    step: int | None = None,
    *,
    storage_options: Mapping[str, Any] | None = None,
) -> ControllerExport:
    """Seed ``seed``'s controller saved by ``run`` after ``step`` steps (``None``: its end)."""
    from .logs import read_controller, read_manifest

    from .logs import layout_of

    manifest = read_manifest(run, storage_options=storage_options)
    layout = layout_of(manifest)
    if "object" in (manifest["config"].get("plant") or {}):
        raise ConfigError(
            f"run {os.fspath(run)!r} ran a plant object (plant_factory=): its units and the maps "
            "into the controller's units are not in run.json, so its controller cannot be "
            "exported; export from a run of a built-in plant or an FMU"
        )
    config = RunConfig.from_dict(manifest["config"])
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
        raise ConfigError(f"seed={seed!r}: must be a seed (an integer) of the run")
    if int(seed) not in {int(s) for s in manifest["seeds"]}:
        seeds = manifest["seeds"]
        raise ConfigError(
            f"seed {seed} is not in the run {os.fspath(run)!r} (it has {len(seeds)} seeds, "
            f"{min(seeds)}..{max(seeds)})"
        )
    end = int(manifest.get("end_step", config.steps))
    if step is not None and (isinstance(step, bool) or not isinstance(step, (int, np.integer))):
        raise ConfigError(f"step={step!r}: must be a number of steps the run saved")
    if step is not None and not 0 < step <= end:
        raise ConfigError(f"step={step}: the run took {end} steps; give 1..{end}")
    saved = read_controller(run, int(seed), step, storage_options=storage_options)
    recorded = manifest.get("scaling")
    if recorded is None and isinstance(config.plant, MimoPlantConfig):
        recorded = _opened_scaling(config)  # not recorded: the run's, made again the same way
    return _describe(
        config,
        saved,
        _maps(recorded or {}, layout.m, layout.p),
        seed=int(seed),
        step=int(saved["step"]),
        sample_period=manifest.get("step_size"),
        source=f"run {os.fspath(run)} seed {seed} after {int(saved['step'])} steps",
    )


def _opened_scaling(config: RunConfig) -> dict[str, Any]:
    """The scaling record of ``config``'s plant opened as a run opens it (by the region its
    reference visits)."""
    from .plants import open_plant
    from .references import reference_region

    plant = open_plant(config.plant, region=reference_region(config))
    try:
        return plant.scaling().record(config.controller.noise_std)
    finally:
        plant.close()


def fresh(config: RunConfig, seed: int) -> ControllerExport:
    """Seed ``seed``'s controller as a run of ``config`` draws it before its first step (TESN's
    after its prior phase), on the plant commissioned as the run commissions it."""
    from .references import reference_region
    from .plants import open_plant
    from .simulation import Simulation

    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigError(f"seed={seed!r}: must be an integer >= 0")
    plant, period = None, None
    if config.fmu is not None and config.fmu.commissioning != "off":  # as a run commissions it
        from .commissioning import commission_run

        config = commission_run(config).config
    if config.fmu is not None:  # opened as a run opens it: scaled by the region the run visits
        plant = open_plant(config.fmu, region=reference_region(config))
        config = replace(config, plant=plant.config)
        period = plant.config.step_size
    sim = Simulation(config, [int(seed)], plant=plant)
    try:
        if config.method.spec.prior_phase:
            sim.prior_phase()
        arrays = {name: values[0] for name, values in sim.state.arrays().items()}
    finally:
        sim.loop.close()
    layout = config.signals()
    return _describe(
        config,
        arrays,
        _maps(sim.scaling.record(config.controller.noise_std), layout.m, layout.p),
        seed=int(seed),
        step=0,
        sample_period=period,
        source=f"a fresh controller, seed {seed} of the config",
    )


def _describe(
    config: RunConfig,
    arrays: Mapping[str, Any],
    maps: Mapping[str, float],
    *,
    seed: int,
    step: int,
    sample_period: float | None,
    source: str,
) -> ControllerExport:
    method = config.method
    if method.spec.law.open_loop:  # pragma: no cover - no method has an open-loop law
        raise ConfigError(f"method {method.value}: has neither an ESN nor a P-D part to export")
    if _scalar(arrays["diverged_at"]) >= 0:
        raise ConfigError(
            f"seed {seed} diverged at step {int(_scalar(arrays['diverged_at']))}: it has no "
            "controller to export (choose a seed that stayed finite: esn_fmu.read_seeds)"
        )
    layout = config.signals()
    inputs, outputs = layout.inputs, layout.outputs
    input_units, output_units = [""] * layout.m, [""] * layout.p
    output_ranges: list[tuple[float | None, float | None]] = [(None, None)] * layout.p
    fmu = config.fmu
    if fmu is not None:
        from .fmu import open_archive
        from .fmu.archive import declared_range
        from .fmu.variables import resolve

        if not Path(fmu.path).is_file():
            raise ConfigError(
                f"the run's FMU {os.fspath(fmu.path)!r} is not there: the exported controller "
                "declares the plant's units and ranges, read from it"
            )
        with open_archive(fmu.path) as archive:  # an FMU, or an SSP system's connectors

            def declared(name: str) -> dict[str, Any]:  # a variable, or an FMI 3 array's element
                return declared_range(resolve(archive, name, "signal").variable)

            input_units = [declared(n).get("unit", "") for n in inputs]
            output_units = [declared(n).get("unit", "") for n in outputs]
            output_ranges = [
                tuple(float(d[k]) if k in d else None for k in ("min", "max"))  # type: ignore[misc]
                for d in map(declared, outputs)
            ]
    elif isinstance(config.plant, MimoPlantConfig):
        from plant_models.mimo import mimo_model

        model = mimo_model(config.plant.name)
        input_units = [sig.unit for sig in model.inputs]
        output_units = [sig.unit for sig in model.outputs]
        output_ranges = [(sig.min, sig.max) for sig in model.outputs]
    gains = layout.feedback_gains(config.controller)
    if gains is None:
        gains = (np.ones((1, 1)), np.ones((1, 1)))
    period = 1.0 if sample_period is None else float(sample_period)
    return ControllerExport(
        method=method,
        arrays={k: np.asarray(v) for k, v in arrays.items()},
        leak_rate=float(config.controller.leak_rate),
        scaling=dict(maps),
        gains=(np.asarray(gains[0], dtype=np.float64), np.asarray(gains[1], dtype=np.float64)),
        sample_period=period,
        step=step,
        seed=seed,
        layout=layout,
        input_units=tuple(input_units),
        output_units=tuple(output_units),
        output_ranges=tuple(output_ranges),
        source=source,
    )


def signal_names(export: ControllerExport) -> dict[str, list[str]]:
    """The FMU's signal variables, per role, in the controller's order: ``y``, ``y_ref``,
    ``y_ref_preview`` (one per output), ``u``, ``u_f``, ``u_b`` (one per input).  The paper's
    loop has the names themselves; a plant with several inputs and outputs adds each element's
    variable name (``y_h1``, ``u_v2``; characters other than letters, digits and ``_`` as
    ``_``)."""

    def named(role: str, names: tuple[str, ...]) -> list[str]:
        if export.layout.is_siso:
            return [role]
        return [f"{role}_{re.sub(r'[^A-Za-z0-9_]', '_', name)}" for name in names]

    out = {role: named(role, export.layout.outputs) for role in ("y", "y_ref", "y_ref_preview")}
    out.update({role: named(role, export.layout.inputs) for role in ("u", "u_f", "u_b")})
    every = [name for names in out.values() for name in names]
    if len(set(every)) != len(every):
        raise ConfigError(
            f"the plant's variables {', '.join(export.layout.inputs + export.layout.outputs)} "
            "give the exported controller two variables of one name; rename one"
        )
    return out


def controller_model(export: ControllerExport):
    """The FMU's variables (:class:`plant_models.fmu_build.FmuModel`): the plant's units on the
    signals, the run's values on the parameters."""
    from plant_models.fmu_build import FmuModel, FmuVariable

    a, delta = export.arrays, export.tap_size
    names = signal_names(export)
    u_low, u_high = (
        export.to_plant(np.reshape(a[k], export.layout.m).astype(np.float64))
        for k in ("u_min", "u_max")
    )
    finite = lambda x: float(x) if x is not None and np.isfinite(x) else None  # noqa: E731
    spec = export.method.spec
    of_output = lambda j: (  # noqa: E731
        f" (of {export.layout.outputs[j]})" if not export.layout.is_siso else ""
    )
    of_input = lambda i: f" (of {export.layout.inputs[i]})" if not export.layout.is_siso else ""  # noqa: E731
    signals = []
    for j in range(export.layout.p):
        low, high = export.output_ranges[j]
        signal = dict(
            unit=export.output_units[j] or None, min=finite(low), max=finite(high), finite=True
        )  # a measurement or reference that is no number is refused, never passed on as NaN
        signals += [
            FmuVariable(
                names["y"][j],
                "input",
                0.0,
                description=f"the measured plant output y_k{of_output(j)}",
                **signal,
            ),
            FmuVariable(
                names["y_ref"][j],
                "input",
                0.0,
                description=f"the reference y^d_k{of_output(j)} (for the P-D law)",
                **signal,
            ),
            FmuVariable(
                names["y_ref_preview"][j],
                "input",
                (0.0,) * delta,
                description=f"the reference's preview y^d_(k+1) .. y^d_(k+{delta}){of_output(j)} "
                "(for the ESN-C)",
                **signal,
            ),
        ]
    outputs = []
    for i in range(export.layout.m):
        low, high = sorted((u_low[i], u_high[i]))  # a negative input scale turns the range round
        unit = export.input_units[i] or None
        outputs += [
            FmuVariable(
                names["u"][i],
                "output",
                0.0,
                initial="calculated",
                unit=unit,
                min=finite(low),
                max=finite(high),
                description="the input to apply, after the saturation (u_bar_k in the plant's "
                f"units){of_input(i)}",
            ),
            FmuVariable(
                names["u_f"][i],
                "output",
                0.0,
                initial="calculated",
                unit=unit,
                description="the ESN's feedforward u^f_k (in the plant's input units, as esn-fmu "
                f"logs it){of_input(i)}",
            ),
            FmuVariable(
                names["u_b"][i],
                "output",
                0.0,
                initial="calculated",
                unit=unit,
                description="the P-D feedback u^b_k (an increment in the plant's input units; 0 "
                f"without P-D){of_input(i)}",
            ),
        ]
    variables = (
        *signals,
        FmuVariable(
            "learning",
            "parameter",
            True,
            variability="tunable",
            type="Boolean",
            description="the RLS trains the readout at every step (false: a frozen readout)",
        ),
        *(
            FmuVariable(
                name,
                "parameter",
                _scalar(a[name]),
                variability="tunable",
                unit="1",
                min=0.0,  # as esn-fmu's ControllerConfig: a gain >= 0
                description=f"the P-D law's {label} (normalised units)",
            )
            for name, label in (("k_p", "K_P"), ("k_d", "K_D"))
        ),
        FmuVariable(
            "forgetting_factor",
            "parameter",
            _scalar(a["forgetting_factor"]),
            variability="tunable",
            unit="1",
            min=FORGETTING_MIN,
            max=1.0,
            description="the RLS's forgetting factor lambda (0 < lambda <= 1)",
        ),
        FmuVariable(
            "start_at_rest",
            "parameter",
            True,
            variability="fixed",
            type="Boolean",
            description="the plant starts at rest: the histories restart from the first "
            "measurement (false: they continue the saved ones)",
        ),
        FmuVariable(
            "sample_period",
            "local",
            export.sample_period,
            variability="constant",
            unit="s",
            min=0.0,
            description="the controller's sample period: the only communication step it takes",
        ),
        *outputs,
    )
    r = export.reservoir_size
    dims = "" if export.layout.is_siso else f", {export.layout.m} inputs, {export.layout.p} outputs"
    return FmuModel(
        name="esn_controller",
        description=f"esn-fmu {spec.label} controller (r={r}, delta={delta}{dims}): "
        f"{export.source}",
        source="esn_controller.c",
        variables=variables,
        step_size=export.sample_period,
        folder=SOURCES,
        lifecycle=True,
        internal_reals=export.storage(),
        can_get_and_set_state=True,
        variable_step=False,
    )


def layout_header(export: ControllerExport, model: Any, digest: str) -> str:
    """``controller_layout.h``: the controller's dimensions, where each element's signal variable
    is in the model's ``r[]``, and the state resource's name and digest."""
    offsets = model.offsets()
    names = signal_names(export)

    def table(macro: str, role: str) -> str:
        values = ", ".join(str(offsets[name]) for name in names[role])
        return f"static const int {macro}[{len(names[role])}] = {{{values}}};"

    return "\n".join(
        [
            "/* generated by esn_fmu.export: this controller's dimensions, signals and state */",
            f"#define ESN_R {export.reservoir_size}",
            f"#define ESN_DELTA {export.tap_size}",
            f"#define ESN_M {export.layout.m}",
            f"#define ESN_P {export.layout.p}",
            f'#define STATE_FILE "{RESOURCE}"',
            f'#define STATE_SHA256 "{digest}"',
            storage_layout(),
            table("OFF_Y", "y"),
            table("OFF_Y_REF", "y_ref"),
            table("OFF_PREVIEW", "y_ref_preview"),
            table("OFF_U", "u"),
            table("OFF_U_F", "u_f"),
            table("OFF_U_B", "u_b"),
            "",
        ]
    )


def export_controller(
    out: str | os.PathLike[str],
    *,
    run: str | os.PathLike[str] | None = None,
    seed: int,
    step: int | None = None,
    config: RunConfig | None = None,
    fmi_version: int = 3,
    overwrite: bool = False,
    storage_options: Mapping[str, Any] | None = None,
) -> Path:
    """Write seed ``seed``'s controller as a co-simulation FMU to ``out``; returns its path.

    From ``run``'s saved controller after ``step`` steps (the end by default), or, with
    ``config``, a fresh one drawn exactly as seed ``seed`` of that config would be. Bad input (no
    saved state, a seed or step the run does not have, an existing ``out`` without
    ``overwrite``) is a :class:`ConfigError` and nothing is written; no C compiler is an
    :class:`ExportError` saying what to install.

    Examples
    --------
    >>> import tempfile
    >>> from esn_fmu import RunConfig, run, export_controller
    >>> d = Path(tempfile.mkdtemp())
    >>> _ = run(RunConfig(method="esn+fb", steps=200), [3], d / "r")
    >>> fmu = export_controller(d / "controller.fmu", run=d / "r", seed=3)
    >>> fmu.name
    'controller.fmu'
    """
    if fmi_version not in (2, 3) or isinstance(fmi_version, bool):
        raise ConfigError(f"fmi_version={fmi_version!r}: choose 2 or 3")
    if (run is None) == (config is None):
        raise ConfigError(
            "give the controller to export: a run's saved one (run=, --from) or a config to draw "
            "a fresh one from (config=, --config), not both"
        )
    target = Path(out)
    if target.suffix.lower() != ".fmu":
        raise ConfigError(f"--out {os.fspath(out)!r}: an FMU's file name ends in .fmu")
    if target.is_dir():
        raise ConfigError(f"--out {os.fspath(out)!r} is a directory: name the .fmu file")
    if target.exists() and not overwrite:
        raise ConfigError(f"{os.fspath(out)!r} exists: give --overwrite to replace it")
    if not target.parent.is_dir():
        raise ConfigError(
            f"--out {os.fspath(out)!r}: the folder {os.fspath(target.parent)!r} does not exist"
        )
    if run is None and step is not None:
        raise ConfigError("step= (--step) picks a run's saved controller: give run= (--from)")
    export = (
        from_run(run, seed, step, storage_options=storage_options)
        if run is not None
        else fresh(config, seed)  # type: ignore[arg-type]
    )
    build(export, fmi_version, target)
    return target


def build(export: ControllerExport, fmi_version: int, target: Path) -> None:
    """Compile the controller FMU of ``export`` into ``target``."""
    from plant_models.fmu_build import FmuBuildError, build_model

    blob = export.resource()
    digest = hashlib.sha256(blob).hexdigest()
    guid = "{" + str(uuid.UUID(digest[:32])) + "}"
    model = controller_model(export)
    try:
        build_model(
            model,
            fmi_version,
            target,
            guid=guid,
            headers={"controller_layout.h": layout_header(export, model, digest)},
            resources={RESOURCE: blob},
            flags=("-O3",),
        )
    except FmuBuildError as exc:
        raise ExportError(str(exc)) from exc
    logger.info("exported %s (%s) to %s", export.method.spec.label, export.source, target)
