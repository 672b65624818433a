"""Build the FMUs with pythonfmu, then normalise them so that a build is reproducible.

pythonfmu writes a random GUID, the build date, no units and no output dependencies.
:func:`normalise_fmu` rewrites modelDescription.xml from the FMU's variable table: units
(and a UnitDefinitions section), ``dependencies=""`` for outputs (no direct feedthrough:
our FMUs change their outputs only in doStep), no generation date, and a GUID that is a
hash of the rest of the description, so that it changes exactly when the interface does.
The archive is rewritten with sorted entries and fixed timestamps: the same sources give
the same bytes.

The Linux binary is our FMI 2.0 front library (fmus/fmi2_guard.c, compiled here with the C
compiler and fmpy's FMI 2.0 headers) in front of pythonfmu's own, unchanged library, which
moves to ``binaries/linux64/<id>.pythonfmu.so``: it gives hosts fmi2Error for the errors our
slaves log, error messages whatever the debug-logging setting, and an instance that is safe
to free after fmi2Fatal (docs/design.md section 5). The win64 binary stays pythonfmu's.
"""
from __future__ import annotations

import hashlib
import importlib
import os
import shutil
import subprocess
import sys
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path
from xml.dom import minidom

from pythonfmu import FmuBuilder

from eppo_blocks import defaults
from fmus.kernels import stage_kernels

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUT = Path(defaults.FMU_DIR)

# model identifier -> FMU script (module names are distinct on purpose, see fmus/__init__.py).
FMU_SCRIPTS = {
    "HelicopterPlant": "eppo_plant_fmu.py",
    "AvoidanceCommander": "eppo_commander_fmu.py",
    "BacksteppingController": "eppo_controller_fmu.py",
    "WindSource": "eppo_wind_fmu.py",
}
# Packages every FMU carries in its resources (the blocks it calls, the data they read).
RESOURCE_PACKAGES = ("eppo_blocks", "models")
FMU_SUPPORT_FILES = ("__init__.py", "support.py", "fmi2_guard.c", "guard_common.h", "guard_python.h")
GUARD_SOURCE = REPO / "fmus" / "fmi2_guard.c"
GUID_NAMESPACE = uuid.UUID("6f1d8a52-9c53-4c38-8d1e-0b7a0f4a5e21")
ZIP_DATE = (1980, 1, 1, 0, 0, 0)

# SI base-unit exponents of the units our tables use (FMI 2.0 UnitDefinitions/BaseUnit).
BASE_UNITS = {
    "m": dict(m=1), "m/s": dict(m=1, s=-1), "m/s2": dict(m=1, s=-2), "s": dict(s=1), "kg": dict(kg=1),
    "kg.m2": dict(kg=1, m=2), "m2": dict(m=2), "m3": dict(m=3), "m3/s": dict(m=3, s=-1),
    "kg/m3": dict(kg=1, m=-3), "kg/s": dict(kg=1, s=-1), "N": dict(kg=1, m=1, s=-2),
    "N.m": dict(kg=1, m=2, s=-2), "N.m/rad": dict(kg=1, m=2, s=-2, rad=-1), "rad": dict(rad=1),
    "rad/s": dict(rad=1, s=-1), "rad/rad": {}, "1": {}, "1/s": dict(s=-1), "1/rad": dict(rad=-1), "1/s2": dict(s=-2),
    "s/m": dict(s=1, m=-1), "m/N^0.5": None,
    "m2/s": dict(m=2, s=-1),
    "N.m.s/rad": dict(kg=1, m=2, s=-1, rad=-1), "N.s/m": dict(kg=1, s=-1),
    "kg.m2.s2": dict(kg=1, m=2, s=2), "kg.s2": dict(kg=1, s=2), "kg.s2/m2": dict(kg=1, m=-2, s=2),
}


class BuildError(RuntimeError):
    """An FMU could not be built."""


def fmu_table(script: str):
    """The variable table of an FMU script (imports it the way pythonfmu does)."""
    module = importlib.import_module(f"fmus.{Path(script).stem}")
    return module.TABLE


def slave_classes() -> dict[str, type]:
    """``{model identifier: slave class}`` of our FMUs, for the in-process blocks engine."""
    return {name: getattr(importlib.import_module(f"fmus.{Path(script).stem}"), name)
            for name, script in FMU_SCRIPTS.items()}


FMI_EDITIONS = ("2", "3", "both")


def build_all(out_dir: Path | str = DEFAULT_OUT, names: list[str] | None = None, log=print,
              fmi: str = "2") -> list[Path]:
    """Build the named FMUs (all by default) into ``out_dir``; return their paths.

    ``fmi``: "2" (FMI 2.0 editions in ``out_dir``), "3" (FMI 3.0 editions in ``out_dir/fmi3``,
    fmus/build_fmi3.py) or "both"."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    unknown = sorted(set(names or []) - set(FMU_SCRIPTS))
    if unknown:
        raise BuildError(f"unknown FMU {unknown[0]!r}; known: {', '.join(FMU_SCRIPTS)}")
    if fmi not in FMI_EDITIONS:
        raise BuildError(f"FMI edition {fmi!r} is not one of {', '.join(FMI_EDITIONS)}")
    built = []
    if fmi in ("3", "both"):
        from fmus.build_fmi3 import build_all3
        built += build_all3(out_dir, names, log)
        if fmi == "3":
            return built
    for name in names or list(FMU_SCRIPTS):
        path = build_fmu(name, out_dir)
        log(f"built {path}")
        built.append(path)
    return built


def build_fmu(name: str, out_dir: Path) -> Path:
    """Build one FMU by model identifier into ``out_dir/<name>.fmu``."""
    script = FMU_SCRIPTS[name]
    with tempfile.TemporaryDirectory(prefix="eppo_build_") as tmp:
        stage = Path(tmp) / "stage"
        _stage_sources(stage, script)
        compiled = stage_kernels(stage)               # design.md section 11: resources/kernels, or None
        try:
            raw = FmuBuilder.build_FMU(stage / script, dest=Path(tmp) / "raw",
                                       project_files=[stage / pkg for pkg in RESOURCE_PACKAGES + ("fmus",)]
                                       + ([compiled] if compiled else []),
                                       canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        finally:
            _forget_stage(stage)
        target = Path(out_dir) / f"{name}.fmu"
        guard = compile_guard(Path(tmp) / "guard.so")
        normalise_fmu(Path(raw), target, fmu_table(script), guard=guard.read_bytes())
    return target


def compile_guard(target: Path) -> Path:
    """Compile fmus/fmi2_guard.c into the shared library ``target`` (reproducibly: no build id,
    no debug paths)."""
    import fmpy
    headers = Path(fmpy.__file__).parent / "c-code"
    compiler = os.environ.get("CC", "cc")
    command = [compiler, "-O2", "-std=c11", "-fPIC", "-shared", "-fvisibility=hidden", "-Wall", "-Werror", "-Wno-format-truncation",
               "-Wl,-Bsymbolic", "-Wl,--build-id=none", f"-I{headers}", str(GUARD_SOURCE), "-o", str(target),
               "-ldl", "-lpthread"]
    try:
        done = subprocess.run(command, capture_output=True, text=True)
    except OSError as exc:
        raise BuildError(f"cannot run the C compiler {compiler!r} for {GUARD_SOURCE.name} ({exc}); "
                         f"install gcc or set CC") from None
    if done.returncode != 0:
        raise BuildError(f"compiling {GUARD_SOURCE.name} failed:\n{done.stderr.strip()}")
    return target


def _forget_stage(stage: Path) -> None:
    """Undo what the builder's import of the staged script left in this process.

    pythonfmu puts the stage on sys.path and imports the script; any package first imported
    from there (``models``, say) would otherwise stay cached pointing at a deleted folder."""
    root = str(stage)
    sys.path[:] = [p for p in sys.path if not p.startswith(root)]
    for name, module in list(sys.modules.items()):
        if (getattr(module, "__file__", None) or "").startswith(root):
            del sys.modules[name]


def source_files(script: str) -> dict[str, Path]:
    """What an FMU carries in ``resources/``, as ``{path inside resources: source file}``."""
    files = {script: REPO / "fmus" / script}
    for pkg in RESOURCE_PACKAGES:
        for path in sorted((REPO / pkg).rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
                files[path.relative_to(REPO).as_posix()] = path
    for file in FMU_SUPPORT_FILES:
        files[f"fmus/{file}"] = REPO / "fmus" / file
    return files


def _stage_sources(stage: Path, script: str) -> None:
    for rel, path in source_files(script).items():
        (stage / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(path, stage / rel)


def stale_reason(fmu: Path, name: str) -> str | None:
    """Why the built ``fmu`` does not match the current sources (None when it does)."""
    if not fmu.is_file():
        return "not built"
    with zipfile.ZipFile(fmu) as archive:
        carried = {n.removeprefix("resources/"): n for n in archive.namelist() if n.startswith("resources/")}
        for rel, path in source_files(FMU_SCRIPTS[name]).items():
            if rel not in carried:
                return f"{rel} is new"
            if archive.read(carried[rel]) != path.read_bytes():
                return f"{rel} changed"
    return None


def normalise_fmu(raw: Path, target: Path, table, guard: bytes | None = None) -> None:
    """Rewrite ``raw`` into ``target``: patched modelDescription.xml, deterministic archive and,
    with ``guard``, that library as the Linux binary in front of pythonfmu's (module docstring)."""
    entries = read_archive(raw)
    entries["modelDescription.xml"] = patch_model_description(entries["modelDescription.xml"], table)
    if guard is not None:
        identifier = ET.fromstring(entries["modelDescription.xml"]).find("CoSimulation").get("modelIdentifier")
        binary = f"binaries/linux64/{identifier}.so"
        if binary not in entries:
            raise BuildError(f"pythonfmu wrote no {binary}")
        entries[f"binaries/linux64/{identifier}.pythonfmu.so"] = entries.pop(binary)
        entries[binary] = guard
    write_archive(entries, target)


def read_archive(path: Path) -> dict[str, bytes]:
    """Every file of the zip archive ``path``, as ``{name: content}``."""
    with zipfile.ZipFile(path) as zin:
        return {info.filename: zin.read(info) for info in zin.infolist() if not info.is_dir()}


def write_archive(entries: dict[str, bytes], target: Path) -> None:
    """Write ``entries`` as a deterministic zip archive (sorted names, fixed date and modes) to
    ``target``, through a ``.part`` file so that a failed build never leaves half an FMU."""
    tmp = target.with_suffix(".fmu.part")
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zout:
        for name in sorted(entries):
            info = zipfile.ZipInfo(name, date_time=ZIP_DATE)
            info.external_attr = 0o644 << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            zout.writestr(info, entries[name])
    tmp.replace(target)


def patch_model_description(xml: bytes, table) -> bytes:
    """Units, output dependencies, no date, content-hash GUID (see the module docstring)."""
    root = ET.fromstring(xml)
    for element in root.iter():             # drop pythonfmu's pretty-printing whitespace
        if element.text is not None and not element.text.strip():
            element.text = None
        element.tail = None
    rows = {var.name: var for var in table}
    units = []
    for sv in root.iter("ScalarVariable"):
        var = rows.get(sv.get("name"))
        if var is None:
            raise BuildError(f"modelDescription variable {sv.get('name')!r} is not in the table")
        [typed] = list(sv)
        if typed.get("start") is not None:      # the table's value exactly (pythonfmu writes 16 digits)
            typed.set("start", start_text(var))
        real = sv.find("Real")
        if real is not None:
            real.set("unit", var.unit)
            if var.unit not in units:
                units.append(var.unit)
    root.attrib.pop("generationDateAndTime", None)
    for old in root.findall("UnitDefinitions"):          # idempotent: patching twice changes nothing
        root.remove(old)
    unit_defs = ET.Element("UnitDefinitions")
    for unit in sorted(units):
        element = ET.SubElement(unit_defs, "Unit", name=unit)
        exponents = BASE_UNITS.get(unit, None) if unit in BASE_UNITS else _unknown_unit(unit)
        if exponents:
            ET.SubElement(element, "BaseUnit", {k: str(v) for k, v in exponents.items()})
    cosim = root.find("CoSimulation")
    root.insert(list(root).index(cosim) + 1, unit_defs)
    outputs = root.find("ModelStructure/Outputs")
    if outputs is not None:
        for unknown in outputs.findall("Unknown"):
            unknown.set("dependencies", "")
    root.set("guid", "")
    digest = hashlib.sha256(ET.tostring(root)).hexdigest()
    root.set("guid", "{%s}" % uuid.uuid5(GUID_NAMESPACE, digest))
    pretty = minidom.parseString(ET.tostring(root, encoding="UTF-8")).toprettyxml(indent="  ", encoding="UTF-8")
    return pretty


def start_text(var) -> str:
    """A table row's start value as modelDescription.xml writes it: a float as Python's repr,
    which gives the same double back (pythonfmu and pythonfmu3 write 16 digits, which does not)."""
    if isinstance(var.start, bool):
        return "true" if var.start else "false"
    if isinstance(var.start, float):
        return repr(var.start)
    return str(var.start)


def _unknown_unit(unit: str):
    raise BuildError(f"unit {unit!r} has no BaseUnit entry in fmus/build.py BASE_UNITS")
