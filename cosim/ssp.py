"""Systems as SSP 1.0 archives (System Structure and Parameterization, Modelica Association).

An ``.ssp`` file is a zip holding ``SystemStructure.ssd`` (components, their connectors and
start values, the connections, the default experiment) and the FMUs under ``resources/``.
Other tools (libcosim, OMSimulator, FMPy's GUI, ...) open it, so a system written for
``pipcosim run`` runs there without being wired again, and an SSP made in another tool runs
here.

Mapping of our system file (``cosim.system``):

* ``[simulation] step_size_s`` -> the Open Simulation Platform's annotation
  ``osp:FixedStepAlgorithm baseStepSize`` on ``ssd:DefaultExperiment`` (libcosim reads it);
  ``stop_time_s`` -> ``stopTime``.
* ``[components.X]`` -> ``ssd:Component name="X" source="resources/<file>.fmu"``, its start
  values -> an inline ``ssv:ParameterSet`` typed by the FMU's model description, its own step
  -> ``osp:StepSizeHint``; a connector for every variable that is connected or given a value;
  its ``interface`` -> SSP's ``implementation`` (``CoSimulation`` / ``ModelExchange``; none
  given: ``any``, the importing tool chooses); a model-exchange component's
  ``relative_tolerance``, any component's ``input_interpolation`` and the ``[groups]`` ->
  the pipcosim annotation.
* ``[[connections]]`` -> ``ssd:Connection``.
* What SSP has no element for (``[record]``, ``[metrics]``, ``algorithm``,
  ``real_time_factor``) travels in an annotation of type :data:`PIPCOSIM_ANNOTATION`, which
  other tools ignore, so an export read back is the same system.
  ``[[faults]]`` are this master's transforms, which no other tool would apply: a system with
  faults is refused rather than exported without them.

Reading accepts what this master can run: one flat system of FMU components, connections
without transformations, inline or ``.ssv`` parameter values, a start time of 0, and a step
size from the OSP annotation, the pipcosim one or the caller.
"""

from __future__ import annotations

import math
import os
import posixpath
import re
import shutil
import stat
import tempfile
import time
import urllib.parse
import zipfile
import zlib
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from cosim.errors import CosimRuntimeError, CosimValueError
from cosim.file_versions import file_crc32, file_sha256
from cosim.system import SystemConfig, empty_metrics, is_ssp_path, load_system, parse_system

try:
    import fcntl
except ImportError:  # pragma: no cover - not POSIX: no locks, leftovers are not removed
    fcntl = None

SSD_NS = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC_NS = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV_NS = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
PC_NS = "urn:pipcosim:ssp-annotations:1"
OSP_ANNOTATION = "com.opensimulationplatform"
PIPCOSIM_ANNOTATION = "org.pipcosim.system"
SSD_NAME = "SystemStructure.ssd"
FMU_TYPE = "application/x-fmu-sharedlibrary"
IMPLEMENTATIONS = {"co-simulation": "CoSimulation", "model-exchange": "ModelExchange"}
"""Our component ``interface`` -> SSP 1.0's ``ssd:Component implementation``."""
MAX_SSD_BYTES = 64 * 2**20
_NS = {"ssd": SSD_NS, "ssc": SSC_NS, "ssv": SSV_NS, "osp": OSP_NS, "pc": PC_NS}
for _prefix, _uri in _NS.items():
    ET.register_namespace(_prefix, _uri)


def _q(prefix: str, tag: str) -> str:
    return f"{{{_NS[prefix]}}}{tag}"


def _number_text(value: float) -> str:
    """Shortest text that reads back as the same double."""
    return repr(float(value))


# --------------------------------------------------------------------------- export


def export_ssp(system: SystemConfig | Path | str, out_path: Path | str) -> Path:
    """Write ``system`` and its FMUs as one SSP 1.0 archive.

    Parameters
    ----------
    system : SystemConfig or path of a system file
    out_path : Path or str
        The ``.ssp`` file to write (replaced atomically).

    Returns
    -------
    Path
        ``out_path``.

    Raises
    ------
    CosimValueError
        The system has ``[[faults]]``, or fails the master's checks against its FMUs.
    """
    from cosim.master import check_system, read_fmu_info

    if not isinstance(system, SystemConfig):
        system = load_system(system)
    if system.faults:
        raise CosimValueError(
            f"export-ssp: the system has {len(system.faults)} [[faults]], which are this "
            f"master's connection transforms and have no SSP form (another tool would run "
            f"the system without them); remove them to export")
    empty = empty_metrics(system)
    if empty:  # the archive would be refused when read, as a system file is
        raise CosimValueError(f"export-ssp: {empty[0]}")
    out_path = Path(out_path)
    if out_path.suffix.lower() != ".ssp":
        raise CosimValueError(f"export-ssp: the archive's name must end in .ssp, got "
                              f"{out_path.name!r}")
    infos = {c.name: read_fmu_info(c.fmu_path) for c in system.components}
    check_system(system, infos)  # names and start-value types, as a run would check them
    _check_exportable(system, infos)
    resources = _resource_names(system)
    ssd = _ssd_element(system, infos, resources)
    data = ET.tostring(ssd, encoding="utf-8", xml_declaration=True)
    validate_ssd(data)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_path.with_name(out_path.name + ".tmp")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr(SSD_NAME, data)
        for fmu, name in resources.items():
            z.write(fmu, name)
    tmp.replace(out_path)
    return out_path


def _check_exportable(system: SystemConfig, infos: Mapping[str, Any]) -> None:
    """Refuse what the archive could not carry faithfully.

    * Enumeration variables: their SSP form needs the enumeration's items, and libcosim
      reads none (as Integers they do not match the FMU's variable and libcosim refuses the
      archive).
    * Non-finite Real start values: no number an SSP reader takes.
    """
    used = _connectors(system)
    for comp in system.components:
        for name in used[comp.name]:
            v = infos[comp.name].variables[name]
            if v.enumeration:
                raise CosimValueError(
                    f"export-ssp: components.{comp.name}: {name!r} is an Enumeration, which "
                    f"this export does not write (libcosim reads no SSP enumeration either)")
        for name, value in comp.start.items():
            if isinstance(value, float) and not math.isfinite(value):
                raise CosimValueError(
                    f"export-ssp: components.{comp.name}.start.{name}: {value!r} is no value "
                    f"an SSP can carry (a finite number is needed)")
            if isinstance(value, str) and _XML_UNSAFE.search(value):
                raise CosimValueError(
                    f"export-ssp: components.{comp.name}.start.{name}: {value!r} holds a "
                    f"character that XML 1.0 cannot carry (a control character)")
        if _XML_UNSAFE.search(comp.name):
            raise CosimValueError(f"export-ssp: component name {comp.name!r} holds a "
                                  f"character that XML 1.0 cannot carry")


def _connectors(system: SystemConfig) -> dict[str, list[str]]:
    """Per component, the variables the archive names: those given a value, then those
    connected (each once, in that order)."""
    used: dict[str, list[str]] = {c.name: list(c.start) for c in system.components}
    for c in system.connections:
        for comp, var in ((c.source_component, c.source_variable),
                          (c.target_component, c.target_variable)):
            if var not in used[comp]:
                used[comp].append(var)
    return used


_XML_UNSAFE = re.compile("[\x00-\x08\x0b\x0c\x0e-\x1f\ud800-\udfff\ufffe\uffff]")
"""Characters no XML 1.0 document may contain."""


def _resource_names(system: SystemConfig) -> dict[Path, str]:
    """``resources/<file>.fmu`` per distinct FMU file (a suffix where two files share a name).

    The names are archive paths; the SSD's ``source`` holds them as URI references
    (:func:`_source_uri`).
    """
    names: dict[Path, str] = {}
    taken: set[str] = set()
    for comp in system.components:
        path = comp.fmu_path.resolve()
        if path in names:
            continue
        stem, name, i = path.stem, f"resources/{path.name}", 2
        while name in taken:
            name, i = f"resources/{stem}_{i}.fmu", i + 1
        names[path] = name
        taken.add(name)
    return names


def _source_uri(archive_path: str) -> str:
    """An archive path as the relative URI reference ``source`` is (``#`` -> ``%23``)."""
    return urllib.parse.quote(archive_path, safe="/")


def _ssd_element(system: SystemConfig, infos: Mapping[str, Any],
                 resources: Mapping[Path, str]) -> ET.Element:
    sim = system.simulation
    name = system.path.stem if system.path else "system"
    root = ET.Element(_q("ssd", "SystemStructureDescription"),
                      {"version": "1.0", "name": name, "generationTool": "pipcosim"})
    sys_el = ET.SubElement(root, _q("ssd", "System"), {"name": name})
    used = _connectors(system)
    elements = ET.SubElement(sys_el, _q("ssd", "Elements"))
    for comp in system.components:
        variables = infos[comp.name].variables
        attrs = {"name": comp.name, "type": FMU_TYPE,
                 "source": _source_uri(resources[comp.fmu_path.resolve()])}
        if comp.interface is not None:
            attrs["implementation"] = IMPLEMENTATIONS[comp.interface]
        el = ET.SubElement(elements, _q("ssd", "Component"), attrs)
        # the schema wants at least one connector in a Connectors element
        connectors = ET.SubElement(el, _q("ssd", "Connectors")) if used[comp.name] else None
        for var in used[comp.name]:
            v = variables[var]
            kind = v.causality if v.causality in ("input", "output", "parameter",
                                                  "calculatedParameter") else "inout"
            conn = ET.SubElement(connectors, _q("ssd", "Connector"), {"name": var, "kind": kind})
            ET.SubElement(conn, _q("ssc", v.type))
        if comp.start:
            bindings = ET.SubElement(el, _q("ssd", "ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
            values = ET.SubElement(binding, _q("ssd", "ParameterValues"))
            pset = ET.SubElement(values, _q("ssv", "ParameterSet"),
                                 {"version": "1.0", "name": f"{comp.name}_start"})
            params = ET.SubElement(pset, _q("ssv", "Parameters"))
            for var, value in comp.start.items():
                vtype = variables[var].type
                p = ET.SubElement(params, _q("ssv", "Parameter"), {"name": var})
                ET.SubElement(p, _q("ssv", vtype), {"value": _value_text(value, vtype)})
        if comp.step_multiple != 1:
            ann = ET.SubElement(ET.SubElement(el, _q("ssd", "Annotations")),
                                _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
            ET.SubElement(ann, _q("osp", "StepSizeHint"),
                          {"value": _number_text(comp.step_multiple * sim.step_ns / 1e9)})
    if system.connections:
        conns = ET.SubElement(sys_el, _q("ssd", "Connections"))
        for c in system.connections:
            ET.SubElement(conns, _q("ssd", "Connection"), {
                "startElement": c.source_component, "startConnector": c.source_variable,
                "endElement": c.target_component, "endConnector": c.target_variable})
    experiment = ET.SubElement(root, _q("ssd", "DefaultExperiment"),
                               {"startTime": "0.0", "stopTime": _number_text(sim.stop_time_s)})
    ann = ET.SubElement(ET.SubElement(experiment, _q("ssd", "Annotations")),
                        _q("ssc", "Annotation"), {"type": OSP_ANNOTATION})
    ET.SubElement(ET.SubElement(ann, _q("osp", "Algorithm")), _q("osp", "FixedStepAlgorithm"),
                  {"baseStepSize": _number_text(sim.step_size_s)})
    root_ann = ET.SubElement(ET.SubElement(root, _q("ssd", "Annotations")),
                             _q("ssc", "Annotation"), {"type": PIPCOSIM_ANNOTATION})
    extra = ET.SubElement(root_ann, _q("pc", "System"), _pipcosim_settings(system))
    if system.record.signals is not None or system.record.interval_multiple != 1:
        rec = ET.SubElement(extra, _q("pc", "Record"), {
            "interval_s": _number_text(system.record.interval_multiple * sim.step_ns / 1e9),
            "all_outputs": "true" if system.record.signals is None else "false"})
        for s in system.record.signals or ():
            ET.SubElement(rec, _q("pc", "Signal"), {"name": s})
    for m in system.metrics:
        attrs = {"name": m.name, "start_s": _number_text(m.start_s)}
        if hasattr(m, "reference"):
            attrs.update(kind="tracking", actual=m.actual, reference=m.reference)
        else:
            attrs.update(kind="latency", input=m.input, output=m.output,
                         threshold=_number_text(m.threshold))
        ET.SubElement(extra, _q("pc", "Metric"), attrs)
    for comp in system.components:
        attrs = {}
        if comp.relative_tolerance is not None:
            attrs["relative_tolerance"] = _number_text(comp.relative_tolerance)
        if comp.input_interpolation != "hold":
            attrs["input_interpolation"] = comp.input_interpolation
        if attrs:
            ET.SubElement(extra, _q("pc", "Integration"), {"component": comp.name, **attrs})
    for g in system.groups:
        attrs = {"name": g.name}
        if g.relative_tolerance is not None:
            attrs["relative_tolerance"] = _number_text(g.relative_tolerance)
        group = ET.SubElement(extra, _q("pc", "Group"), attrs)
        for m in g.components:
            ET.SubElement(group, _q("pc", "Member"), {"component": m})
    return root


def _pipcosim_settings(system: SystemConfig) -> dict[str, str]:
    sim = system.simulation
    out = {"algorithm": sim.algorithm}
    if sim.real_time_factor is not None:
        out["real_time_factor"] = _number_text(sim.real_time_factor)
    return out


def _value_text(value: Any, vtype: str) -> str:
    if vtype == "Boolean":
        return "true" if value else "false"
    if vtype == "Integer":
        return str(int(value))
    if vtype == "Real":
        return _number_text(value)
    return str(value)


def validate_ssd(data: bytes) -> None:
    """Check ``SystemStructure.ssd`` bytes against the SSP 1.0 schema (the copy fmpy ships).

    Raises
    ------
    CosimValueError
        With the schema's first messages.
    """
    from fmpy.ssp.ssd import validate_tree
    from lxml import etree

    refuse_dtd(data, SSD_NAME)
    try:
        root = etree.fromstring(data, etree.XMLParser(resolve_entities=False, no_network=True))
        validate_tree(root, "SystemStructureDescription.xsd")
    except Exception as exc:  # lxml syntax errors and fmpy's plain Exception alike
        raise CosimValueError(f"{SSD_NAME}: not a valid SSP 1.0 system structure: "
                              f"{str(exc).strip()[:600]}") from exc


def refuse_dtd(data: bytes, what: str) -> None:
    """Refuse XML with a document type declaration: SSP files need none, and its entities
    are how XML bombs expand a small file into gigabytes.

    Raises
    ------
    CosimValueError
    """
    if b"<!doctype" in data[:65536].lower() or b"<!entity" in data.lower():
        raise CosimValueError(f"{what}: XML with a DOCTYPE or ENTITY declaration is refused "
                              f"(SSP files have none)")


# --------------------------------------------------------------------------- import


is_ssp = is_ssp_path
"""Whether a path names an SSP (:func:`cosim.system.is_ssp_path`)."""


def load_ssp(path: Path | str, extract_dir: Path | str, step_size_s: float | None = None,
             stop_time_s: float | None = None) -> SystemConfig:
    """Read an SSP archive (or a folder holding ``SystemStructure.ssd``) as a system.

    Only what the system uses is extracted: the SSD, the components' FMUs and the ``.ssv``
    parameter files, each at most :data:`MAX_MEMBER_BYTES` and :data:`MAX_EXTRACTED_BYTES`
    in all.

    Parameters
    ----------
    path : Path or str
        The ``.ssp`` file or folder.
    extract_dir : Path or str
        Where the archive's files are extracted (the FMUs are run from there; keep it until
        the run is over). Files of the same names already there are replaced.
    step_size_s : float or None
        Base step; overrides the SSP's (required when the SSP gives none).
    stop_time_s : float or None
        Stop time; overrides the SSP's (required when the SSP gives none).

    Returns
    -------
    SystemConfig

    Raises
    ------
    CosimValueError
        The archive or its system structure is invalid, or uses what this master cannot run
        (the message says which element).
    """
    return _read_ssp(path, extract_dir, step_size_s, stop_time_s)[2]


def _read_ssp(path: Path | str, extract_dir: Path | str, step_size_s: float | None = None,
              stop_time_s: float | None = None, shown_path: Path | None = None,
              extracted: bool = False) -> tuple[dict[str, Any], Path, SystemConfig]:
    """:func:`load_ssp`'s work: the system document (as :func:`cosim.system.parse_system`
    reads it, FMU paths absolute), the folder it was read from, and the system.
    ``shown_path``: the path the system records and errors name (default ``path``).
    ``extracted``: the archive was extracted into ``extract_dir`` before (:class:`_Source`;
    :class:`_StaleEntry` if its files there are not the archive's)."""
    path = Path(path)
    shown = shown_path if shown_path is not None else path
    if not path.exists():
        raise FileNotFoundError(f"SSP not found: {shown}")
    with _Source(path, Path(extract_dir), extracted) as source:
        data = source.read_ssd()
        try:
            validate_ssd(data)
        except CosimValueError as exc:  # its message names SystemStructure.ssd: which one?
            raise CosimValueError(f"{shown}: {exc}") from exc
        root = ET.fromstring(data)
        try:
            doc, units, unit_defs = _system_document(root, source, step_size_s, stop_time_s)
            _convert_units(doc, units, unit_defs)
            system = parse_system(doc, base_dir=source.root, path=shown.resolve())
        except CosimValueError as exc:
            raise CosimValueError(f"{shown}: {SSD_NAME}: {exc}") from exc
        if source.archive is not None and not extracted:  # last: the folder is an SSP then
            (source.root / SSD_NAME).write_bytes(data)
    return doc, source.root, system


def ssp_cache_dir() -> Path:
    """Where :func:`cached_ssp_document` extracts archives: ``$PIPCOSIM_CACHE_DIR/ssp``, else
    ``$XDG_CACHE_HOME/pipcosim/ssp``, else ``~/.cache/pipcosim/ssp``."""
    root = os.environ.get("PIPCOSIM_CACHE_DIR")
    if not root:
        xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        root = str(Path(xdg) / "pipcosim")
    return Path(root) / "ssp"


def cached_ssp_document(path: Path | str) -> tuple[dict[str, Any], Path]:
    """An SSP's system document and the folder its FMUs are in, for commands that load a
    system by path more than once or in several processes (campaigns, their workers).

    An archive is extracted once per content, into ``ssp_cache_dir() / <SHA-256>``: into a
    temporary folder first, renamed when complete, so concurrent loaders never see a half
    extracted one and a finished one is never written again (its FMUs may be running). Each
    load reads the SSD from the archive and checks the files it names in the folder against
    the archive's sizes and CRC-32: an entry whose files were deleted or changed since is
    set aside and extracted again. A folder SSP is read where it is.

    Returns
    -------
    doc : dict
        As :func:`cosim.system.parse_system` reads it; FMU paths are absolute.
    base_dir : Path

    Raises
    ------
    CosimValueError
        The archive is not a valid SSP, or the cache folder can be changed by another user
        (:func:`_check_private`).
    CosimRuntimeError
        The entry is still damaged after it was extracted again (another process damaging
        it as fast).
    """
    path = Path(path)
    if path.is_dir():
        doc, base, _ = _read_ssp(path, path)
        return doc, base
    if not path.is_file():
        raise FileNotFoundError(f"SSP not found: {path}")
    cache = ssp_cache_dir()
    _check_private(cache)
    dest = cache / file_sha256(path)
    for _ in range(3):  # a damaged entry is replaced; another process may replace it too
        try:
            inode = dest.stat().st_ino
        except FileNotFoundError:
            inode = None
        if inode is not None:
            try:
                if (dest / SSD_NAME).is_file():  # written last: the entry is complete
                    doc, base, _ = _read_ssp(path, dest, shown_path=path, extracted=True)
                    return doc, base
            except _StaleEntry:
                pass
            _discard(dest, inode, cache)
        _extract(path, cache, dest)
    raise CosimRuntimeError(f"{path}: its cache entry {dest} is damaged again each time it "
                            f"is extracted; delete it")


def _check_private(cache: Path) -> None:
    """Make the cache folder ``cache`` and refuse it if another user could change it: its
    FMUs are run. It and its parent (the cache root, ours by name) must belong to this user
    or root; others must not write to it, nor to the parent unless that is sticky (as /tmp,
    where others cannot rename what is ours). Group write is allowed: with a group per user,
    the default of many systems, it is no other user.

    Raises
    ------
    CosimValueError
    """
    cache.mkdir(parents=True, exist_ok=True)
    if not hasattr(os, "getuid"):  # pragma: no cover - not POSIX: no owners to compare
        return
    for folder, sticky_ok in ((cache, False), (cache.parent, True)):
        st = folder.stat()
        if st.st_uid not in (os.getuid(), 0):
            why = f"belongs to user {st.st_uid}"
        elif st.st_mode & stat.S_IWOTH and not (sticky_ok and st.st_mode & stat.S_ISVTX):
            why = f"can be written by other users (mode {stat.filemode(st.st_mode)})"
        else:
            continue
        raise CosimValueError(
            f"SSP cache folder {folder} {why}: they could replace the FMUs a run executes; "
            f"set PIPCOSIM_CACHE_DIR to a folder of your own")


def _extract(path: Path, cache: Path, dest: Path) -> None:
    """Extract (and check) the archive ``path`` into a temporary folder of ``cache`` and
    rename that to ``dest``, unless another process got there first."""
    _remove_leftovers(cache)
    with _temporary_folder(cache, ".extracting-") as tmp:
        _read_ssp(path, tmp)
        try:
            os.rename(tmp, dest)
        except OSError:  # another process finished the same archive first
            pass


def _discard(entry: Path, inode: int, cache: Path) -> None:
    """Remove the damaged cache entry found as folder ``inode``: renamed first, so no loader
    reads it half removed. Left alone if another process has replaced it meanwhile."""
    with _temporary_folder(cache, ".discarded-") as aside:
        try:
            if entry.stat().st_ino == inode:
                os.rename(entry, aside / "entry")
        except FileNotFoundError:  # another process set it aside first
            pass


LEFTOVER_PREFIXES = (".extracting-", ".discarded-")
"""Names of the cache's temporary folders (:func:`_temporary_folder`)."""
LEFTOVER_AGE_S = 60.0
"""A temporary folder younger than this is never removed as a leftover: its loader may be
between creating it and locking it."""


@contextmanager
def _temporary_folder(cache: Path, prefix: str) -> Iterator[Path]:
    """A new folder in ``cache``, locked (``flock``) while its loader works in it and
    removed after. The kernel drops the lock of a killed process, so a folder nobody locks
    is a leftover that :func:`_remove_leftovers` may delete."""
    tmp = Path(tempfile.mkdtemp(prefix=prefix, dir=cache))
    fd = os.open(tmp, os.O_RDONLY)
    try:
        if fcntl is not None:
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield tmp
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        os.close(fd)


def _remove_leftovers(cache: Path) -> None:
    """Delete the temporary folders of loaders killed in ``cache``: unlocked and older than
    :data:`LEFTOVER_AGE_S` (each may hold a partial copy of a large archive)."""
    if fcntl is None:
        return
    now = time.time()
    for folder in cache.iterdir():
        if not folder.name.startswith(LEFTOVER_PREFIXES):
            continue
        try:
            if now - folder.lstat().st_mtime < LEFTOVER_AGE_S:
                continue
            fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY | os.O_NOFOLLOW)
        except OSError:  # gone meanwhile, or not a folder: not ours to remove
            continue
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:  # locked: its loader is working in it
            os.close(fd)
            continue
        try:
            shutil.rmtree(folder, ignore_errors=True)
        finally:
            os.close(fd)


class _StaleEntry(Exception):
    """A file of a cache entry is missing or differs from the archive's (a user deleted or
    edited it): the entry is extracted again. Not a :class:`CosimValueError`, which would be
    reported as a fault of the SSP."""


def _is_member_copy(local: Path, info: zipfile.ZipInfo) -> bool:
    """Whether ``local`` holds the bytes of archive member ``info`` (size and CRC-32)."""
    try:
        size = local.stat().st_size
    except FileNotFoundError:
        return False
    return size == info.file_size and file_crc32(local) == info.CRC


MAX_MEMBER_BYTES = 2**30
"""Largest file extracted from an SSP archive (an FMU, a parameter file)."""
MAX_EXTRACTED_BYTES = 4 * 2**30
"""Most bytes extracted from one SSP archive in all (the files its system names)."""
_COPY_BLOCK_BYTES = 1 << 20
MAX_ENTRIES = 10_000
"""Most entries an SSP archive may list."""


class _Source:
    """The files of an SSP: a folder as it is, or an archive whose members are extracted
    when the system names them (checked: no path outside the folder, bounded sizes).

    ``extracted``: the archive was extracted into ``extract_dir`` before (a cache entry,
    which may be in use): the members named are used there, not written again, if they are
    the archive's (size and CRC-32), else :class:`_StaleEntry`.
    """

    def __init__(self, path: Path, extract_dir: Path, extracted: bool = False) -> None:
        self.path = path
        self.extracted = extracted
        self.archive: zipfile.ZipFile | None = None
        if path.is_dir():
            if not (path / SSD_NAME).is_file():
                raise CosimValueError(f"{path}: a folder given as an SSP must hold {SSD_NAME}")
            self.root = path.resolve()
            return
        try:
            self.archive = zipfile.ZipFile(path)
        except zipfile.BadZipFile as exc:
            raise CosimValueError(f"{path}: not an SSP archive (not a zip file)") from exc
        infos = self.archive.infolist()
        if len(infos) > MAX_ENTRIES:
            raise CosimValueError(f"{path}: the archive lists {len(infos)} entries, more than "
                                  f"{MAX_ENTRIES}")
        for info in infos:
            if _unsafe(info.filename):
                raise CosimValueError(f"{path}: unsafe path in the archive: {info.filename!r}")
        self.members = {info.filename: info for info in infos}
        if SSD_NAME not in self.members:
            raise CosimValueError(f"{path}: the archive has no {SSD_NAME} at its root")
        if not extracted:
            extract_dir.mkdir(parents=True, exist_ok=True)
        self.root = extract_dir.resolve()
        self.extracted_bytes = 0
        self.written: dict[Path, str] = {}
        """Local file -> the member this load wrote there (what was there before is not
        this archive's, whatever its name)."""

    def __enter__(self) -> _Source:
        return self

    def __exit__(self, *exc: object) -> None:
        if self.archive is not None:
            self.archive.close()

    def read_ssd(self) -> bytes:
        if self.archive is None:
            ssd = self.root / SSD_NAME
            if ssd.stat().st_size > MAX_SSD_BYTES:
                raise CosimValueError(f"{ssd}: larger than {MAX_SSD_BYTES} bytes")
            return ssd.read_bytes()
        return self._read_member(SSD_NAME, MAX_SSD_BYTES)

    def file(self, reference: str, what: str) -> Path:
        """The local path of a file the SSD names by a relative URI reference (extracted)."""
        name = urllib.parse.unquote(reference)
        if "://" in reference or reference.startswith("file:") or _unsafe(name):
            raise CosimValueError(f"{what}: {reference!r} must be a relative path inside the "
                                  f"SSP (such as resources/model.fmu)")
        local = self.root / Path(*posixpath.normpath(name).split("/"))
        if self.archive is None:
            if not local.is_file():
                raise CosimValueError(f"{what}: {reference!r} is not in the SSP")
            return local
        if name not in self.members:
            raise CosimValueError(f"{what}: {reference!r} is not in the SSP archive")
        if self.extracted:
            if not _is_member_copy(local, self.members[name]):
                raise _StaleEntry(f"{local} is not {self.path}'s {name!r}")
            return local
        earlier = self.written.get(local)
        if earlier is None:
            local.parent.mkdir(parents=True, exist_ok=True)
            self._copy_member(name, local, what)
            self.written[local] = name
        elif earlier != name:  # two components may share one FMU, not one path
            raise CosimValueError(f"{what}: archive entries {name!r} and {earlier!r} are one "
                                  f"file when extracted")
        return local

    def _copy_member(self, name: str, local: Path, what: str) -> None:
        """Copy a member to ``local`` in blocks, no further than :data:`MAX_MEMBER_BYTES`
        and, with what this archive gave before, :data:`MAX_EXTRACTED_BYTES` (a zip bomb
        stops there). Written beside it and renamed: a file already at ``local`` is
        replaced whole or not at all. Errors name ``what`` (the caller names the archive)."""
        assert self.archive is not None
        written = 0
        try:
            src = self.archive.open(self.members[name])
        except (zipfile.BadZipFile, zlib.error, OSError, EOFError) as exc:
            raise CosimValueError(f"{what}: archive entry {name!r} is damaged: {exc}") from None
        fd, part = tempfile.mkstemp(prefix=".extracting-", dir=local.parent)
        try:
            with src, open(fd, "wb") as dst:
                while block := self._read_block(src, name, what):
                    written += len(block)
                    if written > MAX_MEMBER_BYTES:
                        raise CosimValueError(f"{what}: archive entry {name!r} is larger than "
                                              f"{MAX_MEMBER_BYTES} bytes")
                    if self.extracted_bytes + written > MAX_EXTRACTED_BYTES:
                        raise CosimValueError(f"{what}: the files the system names hold more "
                                              f"than {MAX_EXTRACTED_BYTES} bytes in all")
                    dst.write(block)
            os.replace(part, local)
        except BaseException:
            Path(part).unlink(missing_ok=True)
            raise
        self.extracted_bytes += written

    @staticmethod
    def _read_block(src: Any, name: str, what: str) -> bytes:
        try:
            return src.read(_COPY_BLOCK_BYTES)
        except (zipfile.BadZipFile, zlib.error, OSError, EOFError) as exc:
            raise CosimValueError(f"{what}: archive entry {name!r} is damaged: {exc}") from None

    def _read_member(self, name: str, limit: int) -> bytes:
        """A member's bytes, read no further than ``limit`` (a zip bomb stops there)."""
        assert self.archive is not None
        try:
            with self.archive.open(self.members[name]) as src:
                data = src.read(limit + 1)
        except (zipfile.BadZipFile, zlib.error, OSError, EOFError) as exc:
            raise CosimValueError(f"{self.path}: archive entry {name!r} is damaged: {exc}"
                                  ) from None
        if len(data) > limit:
            raise CosimValueError(f"{self.path}: archive entry {name!r} is larger than "
                                  f"{limit} bytes")
        return data


def _unsafe(name: str) -> bool:
    """A path that could land outside the folder it is extracted to, on any system."""
    parts = name.split("/")
    return (not name or name.startswith("/") or "\\" in name or ".." in parts
            or re.match(r"^[A-Za-z]:", name) is not None or "\0" in name)


def _system_document(root: ET.Element, source: _Source, step_size_s: float | None,
                     stop_time_s: float | None) -> tuple[dict[str, Any], dict[Any, Any],
                                                         dict[str, Any]]:
    """The system-file document (as :func:`cosim.system.parse_system` takes it) of an SSD,
    the unit each parameter value is given in, by (component, variable) (None: none given, so
    the variable's own), and the units the SSD and its parameter files define
    (:func:`_unit_definitions`)."""
    sys_el = root.find("ssd:System", _NS)
    assert sys_el is not None  # the schema requires it
    if sys_el.find("ssd:Elements/ssd:System", _NS) is not None:
        raise CosimValueError("nested ssd:System elements (subsystems) are not supported: "
                              "flatten the system into one")
    if sys_el.find("ssd:Elements/ssd:SignalDictionaryReference", _NS) is not None:
        raise CosimValueError("signal dictionaries are not supported")
    extra = root.find(f"ssd:Annotations/ssc:Annotation[@type='{PIPCOSIM_ANNOTATION}']/"
                      "pc:System", _NS)
    base_step = step_size_s if step_size_s is not None else _osp_base_step(root)
    if base_step is None:
        raise CosimValueError(
            "no step size: the SSP has no osp:FixedStepAlgorithm annotation on "
            "ssd:DefaultExperiment and no FixedStepMaster in the system's annotations; give "
            "one (pipcosim run --step-size S)")
    components: dict[str, Any] = {}
    units: dict[tuple[str, str], str | None] = {}
    unit_defs = _unit_definitions(root.find("ssd:Units", _NS), {}, "ssd:Units")
    for comp in sys_el.findall("ssd:Elements/ssd:Component", _NS):
        name = comp.get("name", "")
        what = f"component {name!r}"
        if name in components:
            raise CosimValueError(f"{what}: two components have this name")
        ctype = comp.get("type", FMU_TYPE)
        if ctype != FMU_TYPE:
            raise CosimValueError(f"{what}: type {ctype!r} is not supported (only FMUs, "
                                  f"{FMU_TYPE!r})")
        if comp.find("ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterMapping",
                     _NS) is not None:
            raise CosimValueError(f"{what}: parameter mappings (.ssm) are not supported")
        fmu = source.file(comp.get("source", ""), f"{what}: source")
        start: dict[str, Any] = {}
        for var, value, unit in _bound_values(comp, source, what, unit_defs):
            start[var] = value
            units[(name, var)] = unit  # the last binding's, None too: its value is in it
        table: dict[str, Any] = {"fmu": str(fmu), "start": start}
        implementation = comp.get("implementation", "any")
        if implementation != "any":
            interface = {v: k for k, v in IMPLEMENTATIONS.items()}.get(implementation)
            if interface is None:
                raise CosimValueError(f"{what}: implementation {implementation!r} is not "
                                      f"'any', {' or '.join(map(repr, IMPLEMENTATIONS.values()))}")
            table["interface"] = interface
        hint = comp.find(f"ssd:Annotations/ssc:Annotation[@type='{OSP_ANNOTATION}']/"
                         "osp:StepSizeHint", _NS)
        if hint is not None:
            table["step_size_s"] = _float_attr(hint, "value", f"{what}: osp:StepSizeHint")
        components[name] = table
    # the system's own bindings name their parameters "<component>.<variable>"
    for qualified, value, unit in _bound_values(sys_el, source, f"system {sys_el.get('name')!r}",
                                                unit_defs):
        comp_name, _, var = qualified.partition(".")
        if comp_name not in components or not var:
            raise CosimValueError(f"system parameter {qualified!r}: expected "
                                  f"'<component>.<variable>' of a component "
                                  f"({sorted(components)})")
        components[comp_name]["start"][var] = value
        units[(comp_name, var)] = unit
    connections = []
    for c in sys_el.findall("ssd:Connections/ssd:Connection", _NS):
        ends = [c.get(k) for k in ("startElement", "startConnector", "endElement",
                                   "endConnector")]
        if not ends[0] or not ends[2]:
            raise CosimValueError(f"connection {ends[1]} -> {ends[3]}: connections to the "
                                  f"system's own connectors are not supported")
        if len(c):
            kinds = sorted({child.tag.split('}')[-1] for child in c} - {"Annotations",
                                                                        "ConnectionGeometry"})
            if kinds:
                raise CosimValueError(f"connection {ends[0]}.{ends[1]} -> {ends[2]}."
                                      f"{ends[3]}: {kinds} are not supported (connections "
                                      f"copy values unchanged here)")
        if c.get("suppressUnitConversion") in ("true", "1"):
            raise CosimValueError(f"connection {ends[0]}.{ends[1]} -> {ends[2]}.{ends[3]}: "
                                  f"suppressUnitConversion is not supported (this master "
                                  f"converts between the FMUs' declared units)")
        connections.append({"from": f"{ends[0]}.{ends[1]}", "to": f"{ends[2]}.{ends[3]}"})
    experiment = root.find("ssd:DefaultExperiment", _NS)
    start_t = _float_attr(experiment, "startTime", "ssd:DefaultExperiment", 0.0)
    if start_t != 0.0:
        raise CosimValueError(f"ssd:DefaultExperiment startTime={start_t!r}: runs here start "
                              f"at 0")
    stop_t = (stop_time_s if stop_time_s is not None else
              _float_attr(experiment, "stopTime", "ssd:DefaultExperiment"))
    if stop_t is None:
        raise CosimValueError("no stop time: ssd:DefaultExperiment has no stopTime; give "
                              "one (pipcosim run --stop-time S)")
    simulation: dict[str, Any] = {"step_size_s": base_step, "stop_time_s": stop_t}
    doc: dict[str, Any] = {"simulation": simulation, "components": components,
                           "connections": connections}
    if extra is not None:
        _read_pipcosim_settings(extra, doc)
    return doc, units, unit_defs


def _osp_base_step(root: ET.Element) -> float | None:
    """The base step an SSP names: the Open Simulation Platform's ``osp:FixedStepAlgorithm``,
    else a ``FixedStepMaster stepSize`` in an annotation of the system (OMSimulator's
    ``ssd:SimulationInformation``, carried as a vendor annotation in SSP 1.0), else None."""
    algo = root.find(f"ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation"
                     f"[@type='{OSP_ANNOTATION}']/osp:Algorithm/osp:FixedStepAlgorithm", _NS)
    if algo is not None:
        return _float_attr(algo, "baseStepSize", "osp:FixedStepAlgorithm")
    for scope in (root.find("ssd:System/ssd:Annotations", _NS),
                  root.find("ssd:DefaultExperiment/ssd:Annotations", _NS)):
        for el in scope.iter() if scope is not None else ():
            if el.tag.rsplit("}", 1)[-1] == "FixedStepMaster" and el.get("stepSize"):
                return _float_attr(el, "stepSize", "FixedStepMaster")
    return None


def _float_attr(el: ET.Element | None, key: str, what: str,
                default: float | None = None) -> float | None:
    if el is None or el.get(key) is None:
        return default
    try:
        value = float(el.get(key, ""))
    except ValueError:
        raise CosimValueError(f"{what}: {key}={el.get(key)!r} is not a number") from None
    if not math.isfinite(value):
        raise CosimValueError(f"{what}: {key}={el.get(key)!r} is not finite")
    return value


def _bound_values(element: ET.Element, source: _Source, what: str, unit_defs: dict[str, Any]):
    """(name, value, unit) of every parameter an element's bindings give: inline parameter
    sets and ``.ssv`` files, each name with the binding's ``prefix`` prepended (SSP 1.0).
    The units a parameter set defines are added to ``unit_defs``."""
    for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", _NS):
        prefix = binding.get("prefix", "")
        reference = binding.get("source")
        if reference is not None:
            ssv = source.file(reference, f"{what}: parameter file")
            if ssv.stat().st_size > MAX_SSD_BYTES:
                raise CosimValueError(f"{what}: parameter file {reference!r} is larger than "
                                      f"{MAX_SSD_BYTES} bytes")
            ssv_data = ssv.read_bytes()
            refuse_dtd(ssv_data, reference)
            try:
                pset = ET.fromstring(ssv_data)
            except ET.ParseError as exc:
                raise CosimValueError(f"{what}: parameter file {reference!r} is not XML: "
                                      f"{exc}") from None
            if pset.tag != _q("ssv", "ParameterSet"):
                raise CosimValueError(f"{what}: {reference!r} is not an ssv:ParameterSet")
            sets = [pset]
        else:
            sets = binding.findall("ssd:ParameterValues/ssv:ParameterSet", _NS)
        for pset in sets:
            _unit_definitions(pset.find("ssv:Units", _NS), unit_defs,
                              f"{what}: parameter set {pset.get('name')!r}: ssv:Units")
            for p in pset.findall("ssv:Parameters/ssv:Parameter", _NS):
                name = prefix + p.get("name", "")
                value, unit = _parameter_value(p, f"{what}: parameter {name!r}")
                yield name, value, unit


def _unit_definitions(units_el: ET.Element | None, defs: dict[str, Any], what: str
                      ) -> dict[str, Any]:
    """Add the ``ssc:Unit`` definitions of an ``ssd:Units`` / ``ssv:Units`` element to
    ``defs``: name -> (SI exponents kg m s A K mol cd rad, factor, offset), as the master
    reads an FMU's ``<UnitDefinitions>``. A name defined twice differently is refused."""
    from cosim.master import _BASE_UNITS

    for unit in () if units_el is None else units_el.findall("ssc:Unit", _NS):
        name = unit.get("name", "")
        base = unit.find("ssc:BaseUnit", _NS)
        if base is None:
            continue  # the schema requires one; a unit without it converts nothing
        try:
            exps = tuple(int(base.get(k, "0")) for k in _BASE_UNITS)
        except ValueError:
            raise CosimValueError(f"{what}: unit {name!r}: exponents must be integers"
                                  ) from None
        factor = _float_attr(base, "factor", f"{what}: unit {name!r}", 1.0)
        if factor == 0.0:
            raise CosimValueError(f"{what}: unit {name!r}: factor 0 converts nothing")
        definition = (exps, factor, _float_attr(base, "offset", f"{what}: unit {name!r}", 0.0))
        if defs.setdefault(name, definition) != definition:
            raise CosimValueError(f"{what}: unit {name!r} is defined twice, differently")
    return defs


def _convert_units(doc: dict[str, Any], units: Mapping[tuple[str, str], str | None],
                   unit_defs: Mapping[str, Any]) -> None:
    """Convert every parameter value given in another unit than its FMU variable's into the
    variable's unit, in ``doc``: ``value_SI = factor * value + offset`` on both sides, the
    units defined by the SSP (``ssd:Units``, ``ssv:Units``) or, for a name it does not
    define, by the FMU's ``<UnitDefinitions>``.

    Raises
    ------
    CosimValueError
        The variable is not a Real, has no unit, or the units are undefined, defined
        differently by the SSP and the FMU, or measure different quantities.
    """
    from cosim.master import read_fmu_info

    for (comp_name, var), unit in units.items():
        if not unit:
            continue  # given without one: in the variable's own unit
        table = doc["components"][comp_name]
        info = read_fmu_info(Path(table["fmu"]))
        v = info.variables.get(var)
        if v is None:
            continue  # an unknown name is reported by the system's own check
        where = f"component {comp_name!r}: parameter {var!r} is given in {unit!r}"
        if v.type != "Real" or v.unit is None:
            kind = ("a Real without a unit" if v.type == "Real" else
                    f"{'an' if v.type[0] in 'AEIOU' else 'a'} {v.type}")
            raise CosimValueError(f"{where}, but its FMU variable is {kind}; give it without "
                                  f"a unit")
        a = _unit_definition(unit, unit_defs, info.units, f"{where}, its FMU variable in "
                                                          f"{v.unit!r}")
        if v.unit == unit:
            continue
        b = _unit_definition(v.unit, unit_defs, info.units, f"{where}, its FMU variable in "
                                                            f"{v.unit!r}")
        if a is None or b is None:
            missing = unit if a is None else v.unit
            raise CosimValueError(f"{where}, its FMU variable in {v.unit!r}, and {missing!r} "
                                  f"is defined neither in the SSP's units nor in the FMU's "
                                  f"<UnitDefinitions>, so it cannot be converted")
        if a[0] != b[0]:
            raise CosimValueError(f"{where}, its FMU variable in {v.unit!r}: different "
                                  f"quantities (SI exponents kg m s A K mol cd rad {a[0]} "
                                  f"and {b[0]})")
        for name, (_, factor, offset) in ((unit, a), (v.unit, b)):
            # the SSP's are checked when read: an FMU's would divide by 0 or give NaN
            if factor == 0.0 or not (math.isfinite(factor) and math.isfinite(offset)):
                raise CosimValueError(f"{where}, its FMU variable in {v.unit!r}: the FMU's "
                                      f"<UnitDefinitions> define {name!r} with factor "
                                      f"{factor!r}, offset {offset!r}: no conversion")
        table["start"][var] = (a[1] * table["start"][var] + a[2] - b[2]) / b[1]


def _unit_definition(name: str, ssp_units: Mapping[str, Any], fmu_units: Mapping[str, Any],
                     where: str) -> tuple[tuple[int, ...], float, float] | None:
    """The definition of unit ``name``: the SSP's, else the FMU's (None: neither has one).

    Raises
    ------
    CosimValueError
        Both define it, differently: the name would mean one thing for the value and
        another for the FMU's variable, so no conversion is the right one.
    """
    ours, theirs = ssp_units.get(name), fmu_units.get(name)
    if ours is not None and theirs is not None and not (
            ours[0] == theirs[0] and math.isclose(ours[1], theirs[1], rel_tol=1e-12)
            and math.isclose(ours[2], theirs[2], rel_tol=1e-12, abs_tol=1e-12)):
        raise CosimValueError(
            f"{where}: the SSP's units and the FMU's <UnitDefinitions> define {name!r} "
            f"differently (SI exponents kg m s A K mol cd rad, factor, offset: {ours} and "
            f"{theirs})")
    return ours if ours is not None else theirs


def _parameter_value(p: ET.Element, what: str) -> tuple[Any, str | None]:
    """The value of an ``ssv:Parameter`` and the unit it is given in (None: none given)."""
    for vtype in ("Real", "Integer", "Boolean", "String"):
        el = p.find(f"ssv:{vtype}", _NS)
        if el is None:
            continue
        return _typed_value(el, vtype, what), el.get("unit")
    kinds = [child.tag.split("}")[-1] for child in p]
    raise CosimValueError(f"{what}: only Real, Integer, Boolean and String values are "
                          f"supported, got {kinds}")


def _typed_value(el: ET.Element, vtype: str, what: str) -> Any:
    """The ``value`` attribute of an ``ssv:Real`` / ``Integer`` / ``Boolean`` / ``String``."""
    text = el.get("value")
    if text is None:
        raise CosimValueError(f"{what}: ssv:{vtype} has no value")
    if vtype == "Real":
        return _float_attr(el, "value", what)
    if vtype == "Integer":
        try:
            return int(text)
        except ValueError:
            raise CosimValueError(f"{what}: {text!r} is not an integer") from None
    if vtype == "Boolean":
        if text not in ("true", "false", "1", "0"):
            raise CosimValueError(f"{what}: {text!r} is not a boolean")
        return text in ("true", "1")
    return text


def _read_pipcosim_settings(extra: ET.Element, doc: dict[str, Any]) -> None:
    if extra.get("algorithm"):
        doc["simulation"]["algorithm"] = extra.get("algorithm")
    rtf = _float_attr(extra, "real_time_factor", "pc:System")
    if rtf is not None:
        doc["simulation"]["real_time_factor"] = rtf
    rec = extra.find("pc:Record", _NS)
    if rec is not None:
        record: dict[str, Any] = {"interval_s": _float_attr(rec, "interval_s", "pc:Record")}
        if rec.get("all_outputs") != "true":
            record["signals"] = [s.get("name", "") for s in rec.findall("pc:Signal", _NS)]
        doc["record"] = record
    metrics: dict[str, Any] = {}
    for m in extra.findall("pc:Metric", _NS):
        table: dict[str, Any] = {k: v for k, v in m.attrib.items() if k != "name"}
        for key in ("start_s", "threshold"):
            if key in table:
                table[key] = _float_attr(m, key, f"pc:Metric {m.get('name')!r}")
        metrics[m.get("name", "")] = table
    if metrics:
        doc["metrics"] = metrics
    for el in extra.findall("pc:Integration", _NS):
        name = el.get("component", "")
        if name not in doc["components"]:
            raise CosimValueError(f"pc:Integration: no component {name!r} in the system "
                                  f"({sorted(doc['components'])})")
        tol = _float_attr(el, "relative_tolerance", f"pc:Integration {name!r}")
        if tol is not None:
            doc["components"][name]["relative_tolerance"] = tol
        if el.get("input_interpolation") is not None:
            doc["components"][name]["input_interpolation"] = el.get("input_interpolation")
    groups: dict[str, Any] = {}
    for el in extra.findall("pc:Group", _NS):
        name = el.get("name", "")
        table: dict[str, Any] = {"components": [m.get("component", "")
                                                for m in el.findall("pc:Member", _NS)]}
        tol = _float_attr(el, "relative_tolerance", f"pc:Group {name!r}")
        if tol is not None:
            table["relative_tolerance"] = tol
        if name in groups:
            raise CosimValueError(f"pc:Group: group {name!r} is given twice")
        groups[name] = table
    if groups:
        doc["groups"] = groups
