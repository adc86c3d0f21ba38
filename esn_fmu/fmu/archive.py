"""The FMU archive: checked, extracted once, its model description read once.

:func:`open_fmu` refuses unsafe or unusable archives with a clear
:class:`~esn_fmu.errors.FmuConfigError` before anything runs; :func:`describe_fmu`
is what ``esn-fmu inspect`` prints.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any, Iterable

from plant_models.fmu_build import platform_folder

from ..digest import file_sha256
from ..errors import FmuConfigError
from ..tempfiles import owned_prefix
from .variables import _ELEMENT

__all__ = [
    "ARCHIVE_LIMITS",
    "FmuArchive",
    "open_fmu",
    "describe_fmu",
    "platform_folder",
    "VERSIONS",
]

ARCHIVE_LIMITS = {"files": 10_000, "bytes": 2 * 1024**3, "ratio": 200, "checked": 10 * 1024**2}
"""Refuse archives with more entries or more uncompressed bytes than this, or whose compression
ratio (uncompressed / compressed) is higher, for an entry or for the whole archive, once it is
above ``checked`` bytes uncompressed (binaries and tables compress 2-20:1; a bomb of zeros about
1000:1, and many entries each just under the limit add up)."""


# ---------------------------------------------------------------------------------------------
# the archive


VERSIONS = {"1.0": 1, "2.0": 2, "3.0": 3}
"""The FMI versions esn-fmu runs, by the ``fmiVersion`` attribute of the model description."""


def check_zip(path: Path, kind: str = "FMU") -> list[zipfile.ZipInfo]:
    """The entries of the zip archive ``path`` (an FMU, or an SSP ``kind``), refused with a clear
    :class:`FmuConfigError` if it is missing, not a zip, or could be a zip bomb
    (:data:`ARCHIVE_LIMITS`), or an entry would land outside the extraction directory or is a
    link."""
    if not path.exists():
        raise FmuConfigError(f"{kind} {str(path)!r} does not exist")
    if not path.is_file() or not zipfile.is_zipfile(path):
        raise FmuConfigError(f"{str(path)!r} is not an {kind}: not a zip archive")
    with zipfile.ZipFile(path) as zf:
        infos = zf.infolist()
    if len(infos) > ARCHIVE_LIMITS["files"]:
        raise FmuConfigError(
            f"{kind} {path.name}: {len(infos)} entries, more than the limit of "
            f"{ARCHIVE_LIMITS['files']} (refusing a possible zip bomb)"
        )
    total = sum(i.file_size for i in infos)
    if total > ARCHIVE_LIMITS["bytes"]:
        raise FmuConfigError(
            f"{kind} {path.name}: {total} bytes uncompressed, more than the limit of "
            f"{ARCHIVE_LIMITS['bytes']} (refusing a possible zip bomb)"
        )
    for info in infos:
        ratio = info.file_size / max(info.compress_size, 1)
        if info.file_size > ARCHIVE_LIMITS["checked"] and ratio > ARCHIVE_LIMITS["ratio"]:
            raise FmuConfigError(
                f"{kind} {path.name}: entry {info.filename!r} has a compression ratio of "
                f"{ratio:.0f}:1, above {ARCHIVE_LIMITS['ratio']}:1 (refusing a possible zip bomb)"
            )
    ratio = total / max(sum(i.compress_size for i in infos), 1)
    if total > ARCHIVE_LIMITS["checked"] and ratio > ARCHIVE_LIMITS["ratio"]:
        raise FmuConfigError(
            f"{kind} {path.name}: {total} bytes uncompressed in {len(infos)} entries, a "
            f"compression ratio of {ratio:.0f}:1 for the whole archive, above "
            f"{ARCHIVE_LIMITS['ratio']}:1 (refusing a possible zip bomb)"
        )
    for info in infos:
        name = info.filename
        pure = PurePosixPath(name.replace("\\", "/"))
        if pure.is_absolute() or ".." in pure.parts or re.match(r"^[A-Za-z]:", name):
            raise FmuConfigError(
                f"{kind} {path.name}: entry {name!r} would be extracted outside the {kind} "
                "directory"
            )
        if (info.external_attr >> 16) & 0o170000 == 0o120000:
            raise FmuConfigError(f"{kind} {path.name}: entry {name!r} is a symbolic link")
    return infos


def _check_archive(path: Path) -> list[zipfile.ZipInfo]:
    infos = check_zip(path)
    if "modelDescription.xml" not in {i.filename for i in infos}:
        hint = " (an SSP system: its SystemStructure.ssd is read by --fmu SYSTEM.ssp)"
        ssp = "SystemStructure.ssd" in {i.filename for i in infos} and path.suffix != ".ssp"
        raise FmuConfigError(
            f"{str(path)!r} is not an FMU: it has no modelDescription.xml{hint if ssp else ''}"
        )
    return infos


class _Refused(Exception):
    pass


def check_xml(path: Path, member: str = "modelDescription.xml", kind: str = "FMU") -> bytes:
    """Refuse an XML file ``member`` of the archive ``path`` with a DOCTYPE, an entity or an
    external reference, decided on the parsed document (expat reads any encoding, UTF-16
    included), before it is parsed for its content; its bytes."""
    import xml.parsers.expat

    with zipfile.ZipFile(path) as zf:
        text = zf.read(member)
    parser = xml.parsers.expat.ParserCreate()

    def refuse(*_args: object) -> None:
        raise _Refused()

    parser.StartDoctypeDeclHandler = refuse
    parser.EntityDeclHandler = refuse
    parser.UnparsedEntityDeclHandler = refuse
    parser.ExternalEntityRefHandler = refuse
    parser.SetParamEntityParsing(xml.parsers.expat.XML_PARAM_ENTITY_PARSING_NEVER)
    try:
        parser.Parse(text, True)
    except _Refused:
        raise FmuConfigError(
            f"{kind} {path.name}: {member} declares a DOCTYPE or entities, which "
            f"{'FMI' if kind == 'FMU' else kind} does not use (refusing entity expansion)"
        ) from None
    except xml.parsers.expat.ExpatError as exc:
        raise FmuConfigError(
            f"{kind} {path.name}: {member} is not well-formed XML: {exc}"
        ) from None
    return text


def _check_unique_names(path: Path, md: Any) -> None:
    """Refuse a model description that declares a variable name twice (which of them would be
    mapped?)."""
    seen: dict[str, int] = {}
    for v in md.modelVariables:
        seen[v.name] = seen.get(v.name, 0) + 1
    twice = sorted(name for name, n in seen.items() if n > 1)
    if twice:
        raise FmuConfigError(
            f"FMU {path.name}: modelDescription.xml declares the variable name(s) "
            f"{', '.join(repr(n) for n in twice[:5])} more than once; variable names must be "
            "unique (FMI), so esn-fmu cannot tell which one is meant"
        )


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
    sha256: str = ""
    _owned: bool = True

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def interfaces(self) -> tuple[str, ...]:
        md = self.model_description
        return tuple(
            n
            for n, x in (("co-simulation", md.coSimulation), ("model exchange", md.modelExchange))
            if x is not None
        )

    @property
    def token(self) -> str:
        """The GUID (FMI 1, 2) or instantiation token (FMI 3) the binary checks."""
        md = self.model_description
        return md.instantiationToken if self.fmi_version == 3 else md.guid

    def provenance(self, interface: str) -> dict[str, Any]:
        """What identifies this FMU in a run's manifest: file name, sha256, version, token, tool,
        interface."""
        md = self.model_description
        return {
            "file": self.path.name,
            "sha256": self.sha256,
            "fmi_version": str(md.fmiVersion),
            "token": self.token,
            "model_name": md.modelName,
            "generation_tool": md.generationTool,
            "interface": interface,
        }

    def close(self) -> None:
        if self._owned and self.directory.exists():
            shutil.rmtree(self.directory, ignore_errors=True)

    def __enter__(self) -> "FmuArchive":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class ParsedDescription:
    """An FMU's model description as the coordinator parsed it, cut to what a run's workers
    use (the variables the run names, every input and output, the interfaces, units and types),
    for the FMU file with ``sha256``.  A worker given one opens the FMU without parsing its
    ``modelDescription.xml`` again: a large Modelica export (300,000 variables, 47 MB) cost
    about 20 s and 1 GB in every process."""

    sha256: str
    model_description: Any


def parsed_description(archive: FmuArchive, names: Iterable[str]) -> ParsedDescription:
    """What a run's workers need of ``archive``'s model description: the variables ``names``
    names (an FMI 3 array element ``u[0]`` keeps its array ``u``), every input and output, and
    everything but the other variables (interfaces, default experiment, units, types, the
    state derivatives); the outputs and initial unknowns lists are cut to the variables kept."""
    import copy

    md = archive.model_description
    wanted = set()
    for name in names:
        wanted.add(name)
        match = _ELEMENT.match(name)
        if match:
            wanted.add(match["base"])
    kept = [
        v
        for v in md.modelVariables
        if v.name in wanted or v.causality in ("input", "output", "independent")
    ]
    ids = {id(v) for v in kept}
    trimmed = copy.copy(md)
    trimmed.modelVariables = kept
    trimmed.outputs = [u for u in md.outputs if id(u.variable) in ids]
    trimmed.initialUnknowns = [u for u in md.initialUnknowns if id(u.variable) in ids]
    return ParsedDescription(archive.sha256, trimmed)


def open_fmu(path: str | os.PathLike[str], parsed: ParsedDescription | None = None) -> FmuArchive:
    """Check, extract and read an FMU; refuse it with a clear :class:`FmuConfigError` if unusable.

    Refused: a missing file; not a zip; no ``modelDescription.xml``; entries that
    would land outside the extraction directory or are links; more entries or
    bytes than :data:`ARCHIVE_LIMITS` (zip bombs); a model description with a
    DOCTYPE or entities; FMI versions other than 1.0, 2.0 and 3.0; neither
    co-simulation nor model exchange; no binary for this platform.  With ``parsed`` (the
    coordinator's :class:`ParsedDescription` of this very file, by its sha256) the XML is not
    read again; of another file, it is read as without.
    """
    from fmpy import read_model_description

    path = Path(path)
    infos = _check_archive(path)
    sha256 = file_sha256(path)
    if parsed is not None and parsed.sha256 == sha256:
        md = parsed.model_description
    else:
        check_xml(path)
        try:
            md = read_model_description(str(path), validate=False)
        except Exception as exc:  # fmpy raises plain exceptions for malformed XML
            raise FmuConfigError(
                f"FMU {path.name}: modelDescription.xml cannot be read: {exc}"
            ) from exc
        _check_unique_names(path, md)
    version = VERSIONS.get(str(md.fmiVersion))
    if version is None:
        raise FmuConfigError(
            f"FMU {path.name}: FMI version {md.fmiVersion} is not supported "
            f"({', '.join(VERSIONS)} are)"
        )
    if md.coSimulation is None and md.modelExchange is None:
        raise FmuConfigError(f"FMU {path.name} offers neither co-simulation nor model exchange")
    names = {i.filename for i in infos}
    wanted = []
    for interface in (md.coSimulation, md.modelExchange):
        if interface is None:
            continue
        for ext in (".so", ".dylib", ".dll"):
            wanted.append(f"binaries/{platform_folder(version)}/{interface.modelIdentifier}{ext}")
    if not any(w in names for w in wanted):
        # folders that hold a file, not empty ones
        present = sorted(
            {
                n.split("/")[1]
                for n in names
                if n.startswith("binaries/") and n.count("/") >= 2 and not n.endswith("/")
            }
        )
        identifiers = sorted(
            {i.modelIdentifier for i in (md.coSimulation, md.modelExchange) if i is not None}
        )
        raise FmuConfigError(
            f"FMU {path.name} has no binary for this platform (binaries/{platform_folder(version)}/"
            f"{' or '.join(identifiers)}.so); it has binaries for {present or 'no platform'}"
        )
    directory = Path(tempfile.mkdtemp(prefix=owned_prefix(path.stem)))
    try:
        with zipfile.ZipFile(path) as zf:
            zf.extractall(directory)
    except Exception as exc:
        shutil.rmtree(directory, ignore_errors=True)
        raise FmuConfigError(f"FMU {path.name} cannot be extracted: {exc}") from exc
    variables = {v.name: v for v in md.modelVariables}
    return FmuArchive(
        path=path,
        directory=directory,
        model_description=md,
        fmi_version=version,
        variables=variables,
        sha256=sha256,
    )


RANGE_ATTRIBUTES = ("unit", "min", "max", "nominal")


def declared_range(variable: Any) -> dict[str, str]:
    """A variable's declared unit, min, max and nominal (its own, else its declared type's),
    those given."""
    out = {}
    for key in RANGE_ATTRIBUTES:
        value = getattr(variable, key, None)
        if value is None and getattr(variable, "declaredType", None) is not None:
            value = getattr(variable.declaredType, key, None)
        if value is not None and str(value) != "":
            out[key] = str(value)
    return out


def describe_fmu(path: str | os.PathLike[str]) -> str:
    """What ``esn-fmu inspect`` prints: FMI version, interfaces and every variable."""
    with open_fmu(path) as archive:
        md = archive.model_description
        lines = [
            f"{archive.name}: FMI {md.fmiVersion}, model {md.modelName!r}",
            f"  sha256: {archive.sha256}",
            f"  generated by: {md.generationTool or 'unknown'}",
            f"  interfaces: {', '.join(archive.interfaces)}",
        ]
        if md.description:
            lines.append(f"  description: {md.description}")
        de = md.defaultExperiment
        if de is not None and de.stepSize is not None:
            lines.append(f"  default step size: {de.stepSize}")
        if de is not None and de.startTime is not None:
            lines.append(f"  default start time: {de.startTime}")
        if md.modelExchange is not None:
            lines.append(
                f"  model exchange: {md.numberOfContinuousStates} continuous states, "
                f"{md.numberOfEventIndicators} event indicators"
            )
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
                ranges = "".join(f" {key}={value}" for key, value in declared_range(v).items())
                lines.append(
                    f"    {v.name + shape:16s} {v.type:8s} causality={v.causality} "
                    f"variability={v.variability} start={v.start}{ranges}"
                    + (f"  ({v.description})" if v.description else "")
                )
        others = [v for v in md.modelVariables if v.causality not in groups]
        if others:
            lines.append(
                f"  other variables ({len(others)}): "
                + ", ".join(f"{v.name} ({v.causality})" for v in others)
            )
        return "\n".join(lines)
