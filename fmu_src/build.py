"""Build one pythonfmu FMU and make its model description complete and valid.

pythonfmu 0.7 writes a model description that ``fmpy validate`` rejects (no
``ModelStructure/InitialUnknowns``) and that has no units. :func:`build_fmu` runs pythonfmu's
builder on a staged copy of the script, then rewrites ``modelDescription.xml`` inside the zip:

- ``<UnitDefinitions>`` and ``unit=`` on every Real whose name ends in a unit suffix
  (:mod:`fmu_src.units`);
- ``<ModelStructure><InitialUnknowns>`` listing every output that is not ``initial="exact"``;
- ``min`` / ``max`` on every parameter with a fixed range, from the model class's
  ``parameter_ranges()`` (:class:`fmu_src.runtime.ParameterRange`: the table the FMU checks
  at initialization), each start value checked against its range (``fmpy validate`` does
  not compare them);
- ``canGetAndSetFMUstate`` from the model class attribute ``FMU_STATE_SUPPORTED`` (default
  False: pythonfmu's own state covers registered variables only, so a class must implement
  its hidden state explicitly before it may claim support); ``canSerializeFMUstate`` also
  needs ``FMU_STATE_SERIALIZABLE`` (the project's base class, which writes such a state as
  tagged JSON, no pickle: :mod:`fmu_src.state_codec`).

The Linux binary pythonfmu ships loses one finalizer that frees its interpreter state a second
time when a host exits with the library loaded (:mod:`fmu_src.exit_patch`).

The result is validated with :func:`fmpy.validation.validate_fmu`; problems raise
:class:`FmuBuildError`.
"""

from __future__ import annotations

import importlib.util
import math
import shutil
import sys
import tempfile
import warnings
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Iterable
from pathlib import Path

from fmu_src.errors import FmuBuildError
from fmu_src.exit_patch import drop_unload_finalizer
from fmu_src.runtime import INT32_RANGE
from fmu_src.units import UnitSpec, unit_for_name

_XSD_SPECIAL = {"nan": "NaN", "inf": "INF", "-inf": "-INF"}


def _check_module_name(stem: str) -> None:
    """Refuse a script module name that a host module could shadow (or that shadows one)."""
    if not stem.isidentifier():
        raise FmuBuildError(f"FMU script module name must be a Python identifier, got {stem!r}")
    loaded = sys.modules.get(stem)
    loaded_dir = Path(getattr(loaded, "__file__", "") or "").parent.name
    if loaded is not None and loaded_dir == "resources":
        # Left behind by an FMU instantiated earlier in this process (pythonfmu imports the
        # script from the FMU's resources folder): not a host module, safe to forget.
        sys.modules.pop(stem, None)
    elif loaded is not None:
        raise FmuBuildError(
            f"FMU script module name {stem!r} is already imported in this process; pythonfmu "
            "would run that module instead of the FMU's copy (never import FMU scripts)"
        )
    spec = _find_spec(stem)
    while spec is not None and _is_fmu_resources(spec.origin, stem):
        # An FMU instantiated earlier in this process put its resources folder on sys.path
        # (pythonfmu imports the script from there, once, at fmi2Instantiate): not a host
        # module. Without the folder on the path the build cannot import that old copy.
        folder = str(Path(spec.origin).parent)
        sys.path[:] = [p for p in sys.path if p != folder]
        importlib.invalidate_caches()
        spec = _find_spec(stem)
    if spec is not None:
        raise FmuBuildError(
            f"FMU script module name {stem!r} is importable on the host path ({spec.origin}); "
            "give the script a unique name"
        )


def _find_spec(stem: str):
    try:
        return importlib.util.find_spec(stem)
    except (ImportError, ValueError):
        return None


def _is_fmu_resources(origin: str | None, stem: str) -> bool:
    """Whether ``origin`` is the script ``stem`` in an extracted FMU's resources folder."""
    if not origin:
        return False
    folder = Path(origin).parent
    marker = folder / "slavemodule.txt"
    try:
        return folder.name == "resources" and marker.read_text().strip() == stem
    except OSError:
        return False


def _run_pythonfmu(script: Path, dest: Path, project_files: list[Path]) -> tuple[Path, object]:
    """Run pythonfmu's builder; return the FMU path and the model class it found."""
    from pythonfmu.builder import FmuBuilder, get_model_class

    stem = script.stem
    added = str(script.parent)
    had_path = added in sys.path
    try:
        model_class = _import_model_class(get_model_class, script)
        fmu_path = FmuBuilder.build_FMU(script, dest=dest, project_files=project_files)
    except FmuBuildError:
        raise
    except Exception as exc:  # pythonfmu raises bare Exception / AssertionError types
        raise FmuBuildError(f"pythonfmu could not build {script.name}: {exc!r}") from exc
    finally:
        # pythonfmu imports the script by module name in the host process; never leave it
        # behind, or a later FMU instance in this process would run the stale module.
        sys.modules.pop(stem, None)
        if not had_path:
            while added in sys.path:
                sys.path.remove(added)
    return Path(fmu_path), model_class


def _import_model_class(get_model_class, script: Path):
    """Import the script through pythonfmu (its own rules) and return the Fmi2Slave class."""
    if str(script.parent) not in sys.path:
        sys.path.insert(0, str(script.parent))
    return get_model_class(script)


def _unit_element(spec: UnitSpec) -> ET.Element:
    unit = ET.Element("Unit", {"name": spec.name})
    attrib = {k: str(v) for k, v in spec.exponents.items() if v}
    if spec.factor != 1.0:
        attrib["factor"] = repr(spec.factor)
    if spec.offset != 0.0:
        attrib["offset"] = repr(spec.offset)
    ET.SubElement(unit, "BaseUnit", attrib)
    return unit


def _parameter_ranges(model_class) -> tuple:
    """The model class's parameter ranges (``parameter_ranges()``; none without it)."""
    ranges = getattr(model_class, "parameter_ranges", None)
    return tuple(ranges()) if callable(ranges) else ()


def _bound_text(value: float, kind: str, what: str) -> str:
    """A bound as the XML attribute of a ``<Real>`` or ``<Integer>`` (xs:double / xs:int)."""
    if kind == "Real":
        return repr(float(value))
    if isinstance(value, bool) or not float(value).is_integer() \
            or not INT32_RANGE[0] <= value <= INT32_RANGE[1]:
        raise FmuBuildError(f"{what}: an Integer's bound must be a 32-bit integer, got "
                            f"{value!r}")
    return str(int(value))


def _declare_range(svs_by_name: dict[str, ET.Element], r) -> None:
    """Write one range as ``min`` / ``max`` on its parameter's type element.

    FMI's min/max are closed, so an open bound (``low_open`` / ``high_open``) is declared as
    the nearest value inside it (the next double, or the next integer): the declared range is
    then exactly what the FMU accepts, and a master refuses the bound before the run (it had
    been declared as the bound itself, which the FMU then refused at initialization).

    Raises
    ------
    FmuBuildError
        If the parameter is not a Real or Integer parameter of the description, or its start
        value is outside the range.
    """
    what = f"parameter range of {r.name!r}"
    sv = svs_by_name.get(r.name)
    element = None if sv is None else next(
        (child for child in sv if child.tag in ("Real", "Integer")), None)
    if element is None or sv.get("causality") != "parameter":
        raise FmuBuildError(f"{what}: expected a Real or Integer parameter of that name in "
                            "the model description")
    low, high = r.low, r.high
    if r.low_open:
        low = low + 1 if element.tag == "Integer" else math.nextafter(low, math.inf)
    if r.high_open:
        high = high - 1 if element.tag == "Integer" else math.nextafter(high, -math.inf)
    element.set("min", _bound_text(low, element.tag, what))
    element.set("max", _bound_text(high, element.tag, what))
    start = element.get("start")
    value = None if start is None else (float(start) if element.tag == "Real" else int(start))
    if value is not None and not r.contains(value):
        raise FmuBuildError(f"{what}: the start value {start} is not {r.expected()}")


def patch_model_description(xml_bytes: bytes, fmu_state_supported: bool,
                            fmu_state_serializable: bool = False,
                            parameter_ranges: Iterable = ()) -> bytes:
    """Add units, declared ranges, initial unknowns and honest state flags to a pythonfmu
    model description.

    Parameters
    ----------
    xml_bytes : bytes
        ``modelDescription.xml`` as written by pythonfmu.
    fmu_state_supported : bool
        Whether the model implements FMU state get/set for all of its state.
    fmu_state_serializable : bool
        Whether that state can also be written as bytes (only with ``fmu_state_supported``).
    parameter_ranges : iterable of ParameterRange
        Declared as ``min`` / ``max`` of their parameters (:func:`_declare_range`).

    Returns
    -------
    bytes
        The patched XML (UTF-8, with declaration).
    """
    root = ET.fromstring(xml_bytes)
    cs = root.find("CoSimulation")
    if cs is None:
        raise FmuBuildError("modelDescription.xml has no <CoSimulation> element")
    cs.set("canGetAndSetFMUstate", "true" if fmu_state_supported else "false")
    serializable = fmu_state_supported and fmu_state_serializable
    cs.set("canSerializeFMUstate", "true" if serializable else "false")

    variables = root.find("ModelVariables")
    if variables is None:
        raise FmuBuildError("modelDescription.xml has no <ModelVariables> element")
    used: dict[str, UnitSpec] = {}
    svs = list(variables.findall("ScalarVariable"))
    for sv in svs:
        real = sv.find("Real")
        if real is None:
            continue
        start = real.get("start")
        if start is not None and start.lower() in _XSD_SPECIAL:
            real.set("start", _XSD_SPECIAL[start.lower()])  # pythonfmu writes Python's 'nan'
        spec = unit_for_name(sv.get("name", ""))
        if spec is not None:
            real.set("unit", spec.name)
            used.setdefault(spec.name, spec)

    svs_by_name = {sv.get("name"): sv for sv in svs}
    for r in parameter_ranges:
        _declare_range(svs_by_name, r)

    for old in root.findall("UnitDefinitions"):
        root.remove(old)
    if used:
        unit_defs = ET.Element("UnitDefinitions")
        for name in sorted(used):
            unit_defs.append(_unit_element(used[name]))
        root.insert(list(root).index(cs) + 1, unit_defs)

    structure = root.find("ModelStructure")
    if structure is None:
        structure = ET.SubElement(root, "ModelStructure")
    for old in structure.findall("InitialUnknowns"):
        structure.remove(old)
    outputs = structure.find("Outputs")
    if outputs is not None:
        structure.remove(outputs)
    outputs = ET.Element("Outputs")
    initial = ET.Element("InitialUnknowns")
    for index, sv in enumerate(svs, start=1):
        if sv.get("causality") != "output":
            continue
        ET.SubElement(outputs, "Unknown", {"index": str(index)})
        if sv.get("initial") not in ("exact",):
            ET.SubElement(initial, "Unknown", {"index": str(index)})
    position = 0
    if len(outputs):
        structure.insert(position, outputs)
        position += 1
    if len(initial):
        structure.append(initial)

    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _rewrite_zip(fmu_path: Path, new_xml: bytes) -> None:
    """Write the new model description into the FMU, and its Linux binary without the
    finalizer that frees pythonfmu's interpreter state a second time at exit
    (:mod:`fmu_src.exit_patch`)."""
    tmp = fmu_path.with_suffix(".fmu.tmp")
    with zipfile.ZipFile(fmu_path) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for item in src.infolist():
            if item.filename == "modelDescription.xml":
                continue
            data = src.read(item.filename)
            if item.filename.startswith("binaries/linux64/") and item.filename.endswith(".so"):
                data, reason = drop_unload_finalizer(data)
                if reason is not None:
                    warnings.warn(f"{fmu_path.name}: {item.filename} left as built: {reason}; "
                                  "a host that exits with it still loaded may abort",
                                  stacklevel=3)
            dst.writestr(item, data)
        dst.writestr("modelDescription.xml", new_xml)
    tmp.replace(fmu_path)


def validate(fmu_path: Path) -> list[str]:
    """Return the problems ``fmpy validate`` finds in an FMU (empty list when valid)."""
    from fmpy.validation import validate_fmu

    return list(validate_fmu(str(fmu_path)))


def build_fmu(
    script_path: Path | str, out_dir: Path | str, resources: Iterable[Path | str] = ()
) -> Path:
    """Build one FMU from a pythonfmu script and make it validate.

    Parameters
    ----------
    script_path : Path
        The FMU script (its file stem is the module name inside the FMU and must be unique).
    out_dir : Path
        Directory the ``<ModelName>.fmu`` is written to (created if missing).
    resources : iterable of Path
        Files copied into the FMU's ``resources/`` folder under their own names.

    Returns
    -------
    Path
        The validated FMU.

    Raises
    ------
    FmuBuildError
        If the script or a resource is missing, pythonfmu fails, or the FMU does not validate.
    """
    script_path = Path(script_path)
    out_dir = Path(out_dir)
    if not script_path.is_file():
        raise FmuBuildError(f"FMU script not found: expected a .py file, got {script_path}")
    resource_paths = [Path(r) for r in resources]
    for r in resource_paths:
        if not r.is_file():
            raise FmuBuildError(f"FMU resource not found: expected a file, got {r}")
        if r.name == script_path.name or r.suffix == ".py":
            raise FmuBuildError(f"FMU resource {r} must not be a Python module")
    _check_module_name(script_path.stem)
    out_dir.mkdir(parents=True, exist_ok=True)

    with tempfile.TemporaryDirectory(prefix="pipcosim_fmu_") as tmp:
        stage = Path(tmp) / "script"
        stage.mkdir()
        staged = stage / script_path.name
        shutil.copy2(script_path, staged)
        # Resources are placed next to the staged script too, so that pythonfmu's build-time
        # instantiation (resources = script folder) sees the same files as the real FMU.
        staged_resources = []
        for r in resource_paths:
            shutil.copy2(r, stage / r.name)
            staged_resources.append(stage / r.name)
        fmu_path, model_class = _run_pythonfmu(staged, out_dir, staged_resources)

    supported = bool(getattr(model_class, "FMU_STATE_SUPPORTED", False))
    serializable = bool(getattr(model_class, "FMU_STATE_SERIALIZABLE", False))
    with zipfile.ZipFile(fmu_path) as zf:
        xml_bytes = zf.read("modelDescription.xml")
    new_xml = patch_model_description(xml_bytes, supported, serializable,
                                      _parameter_ranges(model_class))
    _rewrite_zip(fmu_path, new_xml)

    problems = validate(fmu_path)
    if problems:
        raise FmuBuildError(f"{fmu_path.name} does not pass fmpy validate", problems)
    return fmu_path
