"""An SSP system (System Structure and Parameterization 1.0): an ``.ssp`` archive checked,
extracted once and its ``SystemStructure.ssd`` read, as :mod:`.archive` does for an FMU.

:func:`open_ssp` refuses, each with a one-line :class:`~esn_fmu.errors.FmuConfigError` and
before anything is written: what :func:`.archive.check_zip` refuses of any archive (a zip bomb,
an entry outside the extraction directory, a link); an SSD with a DOCTYPE or entities, or one
SSP's schema (FMPy's copy, through lxml) does not validate; a nested system, a signal
dictionary, a parameter mapping (not supported: flatten the system); a component whose FMU is
not in the archive (each is then opened by :func:`.archive.open_fmu`, which refuses what it
refuses of an FMU); a connection naming an element or a connector the system does not have, or
a connector its FMU lacks or has with another causality; a connector fed twice; connected
variables that are not real-valued, or whose declared units differ with no transformation.

The components' stepping order is :func:`stepping_order`'s (Gauss-Seidel over the connection
graph; a loop is cut where the standard lets a fixed-step master cut it, and said).
"""

from __future__ import annotations

import copy
import logging
import math
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field, replace
from pathlib import Path, PurePosixPath
from typing import Any
from xml.etree import ElementTree

from ..digest import file_sha256
from ..errors import FmuConfigError
from ..tempfiles import owned_prefix
from .archive import FmuArchive, check_xml, check_zip, declared_range, open_fmu
from .variables import FLOAT_KINDS

__all__ = [
    "SSD",
    "Endpoint",
    "Link",
    "SspComponent",
    "SspArchive",
    "describe_ssp",
    "is_ssp",
    "open_ssp",
    "stepping_order",
    "with_system_experiment",
]

logger = logging.getLogger("esn_fmu.fmu")

SSD = "SystemStructure.ssd"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
KIND = "SSP"


def is_ssp(path: str | Path) -> bool:
    """Whether ``path`` names an SSP system: a ``.ssp`` file (what ``--fmu`` then reads as one)."""
    return Path(path).suffix.lower() == ".ssp"


@dataclass(frozen=True)
class Endpoint:
    """One end of a connection: a component's connector, or (``element`` None) the system's."""

    element: str | None
    connector: str

    @property
    def dotted(self) -> str:
        """``element.connector``, or the system connector's bare name."""
        return self.connector if self.element is None else f"{self.element}.{self.connector}"


@dataclass(frozen=True)
class Link:
    """A connection ``end = factor * start + offset`` (SSP's linear transformation; 1 and 0 for
    none)."""

    start: Endpoint
    end: Endpoint
    factor: float = 1.0
    offset: float = 0.0


@dataclass
class SspComponent:
    """A component: its name, its FMU opened (:class:`.archive.FmuArchive`), the connectors the
    SSD shows by kind, and the parameter values bound to it (``(variable, text)``)."""

    name: str
    source: str
    archive: FmuArchive
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    parameters: tuple[tuple[str, str], ...] = ()


@dataclass
class SspArchive:
    """An SSP checked and extracted, its system read (use :func:`open_ssp`; :meth:`close`
    removes the extracted files and closes the components' FMUs)."""

    path: Path
    directory: Path
    system: str
    inputs: tuple[str, ...]
    """The system's input connectors (what ``--input`` names)."""
    outputs: tuple[str, ...]
    """The system's output connectors (what ``--output`` names)."""
    units: dict[str, str]
    """A system connector's declared unit, by its name."""
    components: list[SspComponent]
    """In the system's stepping order (:func:`stepping_order`)."""
    links: list[Link]
    cut: list[Link]
    """The connections a loop is cut at: their value enters one step late."""
    start_time: float | None
    stop_time: float | None
    sha256: str
    variables: dict[str, Any] = field(default_factory=dict)
    """The system's connectors as variables (FMPy's ``ModelVariable``), each shown as the
    component connector it feeds or is fed by shows itself through the connection
    (:func:`_through`): what ``--input``/``--output`` name, their units, ranges and starts."""
    _owned: bool = field(default=True, repr=False)

    @property
    def name(self) -> str:
        return self.path.name

    def component(self, name: str) -> SspComponent:
        return next(c for c in self.components if c.name == name)

    def feeding(self, end: Endpoint) -> Link | None:
        """The connection into ``end`` (none if it is not connected)."""
        return next((link for link in self.links if link.end == end), None)

    def provenance(self, interface: str = "SSP system") -> dict[str, Any]:
        """What identifies the system in a run's manifest: the archive's file and sha256, how it
        is stepped, and each component's FMU provenance."""
        return {
            "file": self.path.name,
            "sha256": self.sha256,
            "system": self.system,
            "interface": interface,
            "components": {
                c.name: {"source": c.source, **c.archive.provenance("co-simulation")}
                for c in self.components
            },
        }

    def close(self) -> None:
        for c in self.components:
            c.archive.close()
        if self._owned and self.directory.exists():
            shutil.rmtree(self.directory, ignore_errors=True)

    def __enter__(self) -> "SspArchive":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# -- reading ---------------------------------------------------------------------------------


def _through(variable: Any, link: Link, name: str, unit: str | None, role: str) -> Any:
    """A copy of a component's ``variable`` as the system connector ``name`` shows it: its
    start, min, max and nominal mapped through ``link``'s transformation (``inverse``: from the
    component's units back to the system's, for an input the system feeds), its causality
    ``role``."""
    inverse = role == "input"
    shown = copy.copy(variable)
    shown.name, shown.causality = name, role
    f, o = link.factor, link.offset

    def mapped(x: Any) -> Any:
        if x is None or str(x) == "":
            return None
        value = (float(x) - o) / f if inverse else f * float(x) + o
        return repr(value)

    low, high = mapped(variable.min), mapped(variable.max)
    if f < 0:
        low, high = high, low
    shown.min, shown.max, shown.start = low, high, mapped(variable.start)
    shown.nominal = None if variable.nominal is None else repr(abs(f) * float(variable.nominal))
    identity = f == 1.0 and o == 0.0
    shown.unit = unit if unit else (variable.unit if identity else None)
    shown.declaredType = None if not identity else variable.declaredType
    return shown


def _validate(path: Path, text: bytes) -> None:
    """The SSD against SSP 1.0's schema (FMPy's copy of it, validated by lxml)."""
    from lxml import etree
    from fmpy.ssp.ssd import validate_tree

    try:
        root = etree.fromstring(text, etree.XMLParser(resolve_entities=False, no_network=True))
        validate_tree(root, "SystemStructureDescription.xsd")
    except Exception as exc:  # lxml's and fmpy's errors are plain exceptions
        first = str(exc).replace("Failed to validate SystemStructure.ssd:", "").strip()
        raise FmuConfigError(
            f"SSP {path.name}: {SSD} is not a valid SSP 1.0 system structure: "
            f"{first.splitlines()[0] if first else exc}"
        ) from None


def _connectors(element: ElementTree.Element) -> dict[str, tuple[str, str | None]]:
    """An element's connectors: kind and declared unit, by name."""
    out = {}
    for c in element.findall("ssd:Connectors/ssd:Connector", NS):
        real = c.find("ssc:Real", NS)
        out[c.get("name")] = (c.get("kind"), real.get("unit") if real is not None else None)
    return out


def _parameters(path: Path, zf: zipfile.ZipFile, element: ElementTree.Element) -> list[tuple]:
    """The parameter values an element's bindings give, as ``(name, text)``: inline
    ``ssv:ParameterSet`` and ``.ssv`` files named by ``source`` (relative to the archive's
    root), each name prefixed by the binding's ``prefix``."""
    values = []
    for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        if binding.find("ssd:ParameterMapping", NS) is not None:
            raise FmuConfigError(
                f"SSP {path.name}: parameter mappings (ssd:ParameterMapping) are not supported: "
                "name the parameters as the components do"
            )
        prefix = binding.get("prefix") or ""
        sets = binding.findall("ssd:ParameterValues/ssv:ParameterSet", NS)
        source = binding.get("source")
        if source is not None:
            member = PurePosixPath(source.removeprefix("./")).as_posix()
            if member not in zf.namelist():
                raise FmuConfigError(
                    f"SSP {path.name}: the parameter binding's source {source!r} is not in the "
                    "archive"
                )
            text = check_xml(path, member, KIND)
            sets.append(ElementTree.fromstring(text))
        for parameter_set in sets:
            for p in parameter_set.findall("ssv:Parameters/ssv:Parameter", NS):
                value = next(iter(p), None)
                if value is None or value.get("value") is None:
                    raise FmuConfigError(
                        f"SSP {path.name}: parameter {p.get('name')!r} has no value"
                    )
                values.append((prefix + p.get("name"), value.get("value")))
    return values


def _endpoint(connection: ElementTree.Element, side: str) -> Endpoint:
    return Endpoint(connection.get(f"{side}Element"), connection.get(f"{side}Connector"))


def _number(text: str | None, default: float) -> float:
    return default if text is None else float(text)


def open_ssp(path: str | Path) -> SspArchive:
    """Check, extract and read the SSP system at ``path``; refuse it with a clear
    :class:`~esn_fmu.errors.FmuConfigError` if unusable (the module's list)."""
    path = Path(path)
    infos = check_zip(path, KIND)
    if SSD not in {i.filename for i in infos}:
        raise FmuConfigError(f"{str(path)!r} is not an SSP: it has no {SSD}")
    text = check_xml(path, SSD, KIND)
    _validate(path, text)
    root = ElementTree.fromstring(text)
    system = root.find("ssd:System", NS)
    if system.find("ssd:Elements/ssd:System", NS) is not None:
        raise FmuConfigError(
            f"SSP {path.name}: nested systems are not supported: flatten the system so that "
            "every component is an element of the top-level one"
        )
    if system.find("ssd:SignalDictionaries", NS) is not None or system.find(
        "ssd:Elements/ssd:SignalDictionaryReference", NS
    ) is not None:  # fmt: skip
        raise FmuConfigError(
            f"SSP {path.name}: signal dictionaries are not supported: connect the components "
            "directly"
        )
    directory = Path(tempfile.mkdtemp(prefix=owned_prefix(path.stem)))
    components: list[SspComponent] = []
    try:
        with zipfile.ZipFile(path) as zf:
            zf.extractall(directory)
            bound = _parameters(path, zf, system)
            for c in system.findall("ssd:Elements/ssd:Component", NS):
                components.append(_component(path, zf, directory, c, bound))
        names = {c.name for c in components}
        for name, _ in bound:
            if name.split(".", 1)[0] not in names:
                raise FmuConfigError(
                    f"SSP {path.name}: the parameter binding names {name!r}, but the system has "
                    f"no component {name.split('.', 1)[0]!r} ({', '.join(sorted(names))})"
                )
        own = _connectors(system)
        links = _links(path, system, own, {c.name: c for c in components})
        order, cut = stepping_order(components, links)
        experiment = root.find("ssd:DefaultExperiment", NS)
        start = stop = None
        if experiment is not None:
            start = _number(experiment.get("startTime"), 0.0)
            stop = _number(experiment.get("stopTime"), math.nan)
            stop = None if math.isnan(stop) else stop
        shown = _shown(path, own, links, {c.name: c for c in components})
        return SspArchive(
            variables=shown,
            path=path,
            directory=directory,
            system=system.get("name"),
            inputs=tuple(n for n, (kind, _) in own.items() if kind == "input"),
            outputs=tuple(n for n, (kind, _) in own.items() if kind == "output"),
            units={n: unit for n, (_, unit) in own.items() if unit},
            components=order,
            links=links,
            cut=cut,
            start_time=start,
            stop_time=stop,
            sha256=file_sha256(path),
        )
    except BaseException:
        for c in components:
            c.archive.close()
        shutil.rmtree(directory, ignore_errors=True)
        raise


def _shown(
    path: Path,
    own: dict[str, tuple[str, str | None]],
    links: list[Link],
    components: dict[str, SspComponent],
) -> dict[str, Any]:
    """The system's connectors as variables (:attr:`SspArchive.variables`); one that is not
    connected is left out (naming it is then refused as an unknown variable)."""
    out = {}
    for name, (kind, unit) in own.items():
        here = Endpoint(None, name)
        if kind == "input":
            link = next((lk for lk in links if lk.start == here), None)
            inner = None if link is None else link.end
        else:
            link = next((lk for lk in links if lk.end == here), None)
            inner = None if link is None else link.start
        if inner is None:
            logger.info("SSP %s: the system connector %r is not connected", path.name, name)
            continue
        variable = components[inner.element].archive.variables[inner.connector]
        out[name] = _through(variable, link, name, unit, kind)
    return out


def _component(
    path: Path, zf: zipfile.ZipFile, directory: Path, element: ElementTree.Element, bound: list
) -> SspComponent:
    name, source = element.get("name"), element.get("source")
    kind = element.get("type") or "application/x-fmu-sharedlibrary"
    if kind != "application/x-fmu-sharedlibrary":
        raise FmuConfigError(
            f"SSP {path.name}: component {name!r} is of type {kind!r}: only FMUs "
            "(application/x-fmu-sharedlibrary) are supported"
        )
    member = PurePosixPath((source or "").removeprefix("./")).as_posix()
    if member not in zf.namelist():
        raise FmuConfigError(
            f"SSP {path.name}: component {name!r} names the FMU {source!r}, which is not in the "
            "archive"
        )
    archive = open_fmu(directory / member)
    try:
        connectors = _connectors(element)
        for connector, (role, _) in connectors.items():
            variable = archive.variables.get(connector)
            if variable is None:
                raise FmuConfigError(
                    f"SSP {path.name}: component {name!r} shows a connector {connector!r} that its "
                    f"FMU {member} does not have"
                )
            if role in ("input", "output") and variable.causality != role:
                raise FmuConfigError(
                    f"SSP {path.name}: connector {name}.{connector} is an {role} in the system "
                    f"but has causality {variable.causality!r} in its FMU"
                )
        own = tuple((n[len(name) + 1 :], v) for n, v in bound if n.startswith(f"{name}."))
        own += tuple(_parameters(path, zf, element))
        return SspComponent(
            name=name,
            source=member,
            archive=archive,
            inputs=tuple(n for n, (role, _) in connectors.items() if role == "input"),
            outputs=tuple(n for n, (role, _) in connectors.items() if role == "output"),
            parameters=own,
        )
    except BaseException:
        archive.close()
        raise


def _links(
    path: Path,
    system: ElementTree.Element,
    own: dict[str, tuple[str, str | None]],
    components: dict[str, SspComponent],
) -> list[Link]:
    """The connections, each end checked to exist with a direction that fits, each end fed once,
    the variables real-valued and their units equal or transformed."""

    def unit_and_role(end: Endpoint) -> tuple[str | None, str]:
        if end.element is None:
            if end.connector not in own:
                raise FmuConfigError(
                    f"SSP {path.name}: a connection names the system connector "
                    f"{end.connector!r}, which the system does not declare "
                    f"({', '.join(own) or 'none'})"
                )
            kind, unit = own[end.connector]
            return unit, {"input": "source", "output": "sink"}.get(kind, kind)
        component = components.get(end.element)
        if component is None:
            raise FmuConfigError(
                f"SSP {path.name}: a connection names the element {end.element!r}, which the "
                f"system does not have ({', '.join(components)})"
            )
        if end.connector not in (*component.inputs, *component.outputs):
            shown = ", ".join((*component.inputs, *component.outputs))
            raise FmuConfigError(
                f"SSP {path.name}: a connection names {end.dotted}, which is no input or output "
                f"connector of {end.element!r} ({shown})"
            )
        variable = component.archive.variables[end.connector]
        if variable.type not in FLOAT_KINDS:
            raise FmuConfigError(
                f"SSP {path.name}: {end.dotted} has type {variable.type}: only real-valued "
                "connections are supported"
            )
        role = "sink" if end.connector in component.inputs else "source"
        return variable.unit, role

    links, fed = [], set()
    for c in system.findall("ssd:Connections/ssd:Connection", NS):
        start, end = _endpoint(c, "start"), _endpoint(c, "end")
        (start_unit, start_role), (end_unit, end_role) = unit_and_role(start), unit_and_role(end)
        if start_role != "source" or end_role != "sink":
            raise FmuConfigError(
                f"SSP {path.name}: the connection {start.dotted} -> {end.dotted} does not run "
                "from an output (or a system input) to an input (or a system output)"
            )
        if end in fed:
            raise FmuConfigError(f"SSP {path.name}: {end.dotted} is fed by two connections")
        fed.add(end)
        t = c.find("ssc:LinearTransformation", NS)
        if t is None and c.find("ssc:UnitConversion", NS) is not None:
            raise FmuConfigError(
                f"SSP {path.name}: the connection {start.dotted} -> {end.dotted} converts units "
                "by name (ssc:UnitConversion), which is not supported: give a "
                "ssc:LinearTransformation"
            )
        if t is None and start_unit and end_unit and start_unit != end_unit:
            raise FmuConfigError(
                f"SSP {path.name}: the connection {start.dotted} -> {end.dotted} joins a "
                f"{start_unit!r} to a {end_unit!r} with no transformation: give a "
                "ssc:LinearTransformation"
            )
        factor = _number(t.get("factor"), 1.0) if t is not None else 1.0
        offset = _number(t.get("offset"), 0.0) if t is not None else 0.0
        links.append(Link(start, end, factor, offset))
    return links


def stepping_order(
    components: list[SspComponent], links: list[Link]
) -> tuple[list[SspComponent], list[Link]]:
    """The order the master steps the components in, and the connections a loop is cut at.

    Gauss-Seidel: a component is stepped after every component whose output it takes, so it
    takes the output of the same communication point (a topological order of the connection
    graph, ties in the SSD's order).  A loop of components has no such order: it is cut at the
    connection into the loop's component listed first in the SSD, whose value then enters one
    step late, as a fixed-step master without iteration must (each co-simulation output is the
    one after the component's last step, so every cycle has that step's delay to cut at)."""
    names = [c.name for c in components]
    edges = [
        link
        for link in links
        if link.start.element is not None and link.end.element is not None
        and link.start.element != link.end.element
    ]  # fmt: skip
    cut: list[Link] = []
    order: list[str] = []
    remaining = list(names)
    while remaining:
        ready = [
            n
            for n in remaining
            if not any(
                e.end.element == n and e.start.element in remaining and e not in cut for e in edges
            )
        ]
        if not ready:  # a loop: cut the connections into the first remaining component
            first = remaining[0]
            cut += [e for e in edges if e.end.element == first and e.start.element in remaining]
            continue
        order.append(ready[0])
        remaining.remove(ready[0])
    if cut:
        logger.info(
            "SSP: the loop is cut at %s (each value enters one step late)",
            ", ".join(f"{e.start.dotted} -> {e.end.dotted}" for e in cut),
        )
    by_name = {c.name: c for c in components}
    return [by_name[n] for n in order], cut


def with_system_experiment(cfg: Any, a: SspArchive) -> Any:
    """``cfg`` (an :class:`~esn_fmu.config.FmuPlantConfig` of the system ``a``) with the
    system's step size: given, else the components' DefaultExperiment step when they all
    declare one (the smallest, when they differ: ours, said in the log); its start time:
    given, else the SSD's DefaultExperiment's, else 0."""
    step = cfg.step_size
    if step is None:
        steps = []
        for c in a.components:
            de = c.archive.model_description.defaultExperiment
            text = getattr(de, "stepSize", None) if de is not None else None
            if text is not None:
                steps.append(float(text))
        if len(steps) != len(a.components) or not all(s > 0 for s in steps):
            raise FmuConfigError(
                f"SSP {a.name}: not every component declares a DefaultExperiment step size: "
                "give the system's communication step with --step-size (step_size= in "
                "Python)"
            )
        step = min(steps)
        if len(set(steps)) > 1:
            logger.info(
                "SSP %s: the components' steps differ (%s): the system steps at the smallest, %g",
                a.name,
                ", ".join(f"{s:g}" for s in steps),
                step,
            )
    start = cfg.start_time if cfg.start_time is not None else (a.start_time or 0.0)
    return replace(cfg, step_size=float(step), start_time=float(start))


def describe_ssp(path: str | Path) -> str:
    """What ``esn-fmu inspect`` prints of a system: its connectors as a run sees them, its
    components in stepping order, the connections and where a loop is cut."""
    with open_ssp(path) as a:
        lines = [
            f"{a.name}: SSP 1.0 system {a.system!r}, {len(a.components)} components",
            f"  sha256: {a.sha256}",
        ]
        if a.start_time is not None or a.stop_time is not None:
            lines.append(f"  default experiment: start {a.start_time}, stop {a.stop_time}")
        for role in ("input", "output"):
            names = [n for n, v in a.variables.items() if v.causality == role]
            lines.append(f"  system {role}s ({len(names)}):")
            for name in names:
                ranges = "".join(f" {k}={v}" for k, v in declared_range(a.variables[name]).items())
                lines.append(f"    {name:16s} start={a.variables[name].start}{ranges}")
        lines.append("  components, in stepping order (Gauss-Seidel):")
        for c in a.components:
            md = c.archive.model_description
            bound = "".join(f" {n}={v}" for n, v in c.parameters)
            lines.append(
                f"    {c.name:16s} {c.source} (FMI {md.fmiVersion}, "
                f"{', '.join(c.archive.interfaces)}; {md.generationTool or 'unknown tool'})"
                + (f" parameters:{bound}" if bound else "")
            )
        lines.append(f"  connections ({len(a.links)}):")
        for link in a.links:
            mapped = (
                ""
                if (link.factor, link.offset) == (1.0, 0.0)
                else f"  (x {link.factor:g} + {link.offset:g})"
            )
            late = "  (cut: one step late)" if link in a.cut else ""
            lines.append(f"    {link.start.dotted} -> {link.end.dotted}{mapped}{late}")
        return "\n".join(lines)
