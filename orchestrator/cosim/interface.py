"""What the master needs to know of a component's variables, from an FMU or a variable table."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class VarInfo:
    name: str
    type: str                         # FMI 2.0: Real, Integer, Enumeration, Boolean, String; FMI 3.0: Float64, Int32, ...
    causality: str
    variability: str | None
    start: object | None
    unit: str | None
    dependencies: tuple[str, ...] | None   # outputs: inputs it depends on directly; None = unknown (all)


def interface_from_fmu(path: Path | str) -> dict[str, VarInfo]:
    """Variables of an FMU file, from its modelDescription.xml."""
    from fmpy import read_model_description
    return interface_from_description(path, read_model_description(str(path)))


def interface_from_description(path: Path | str, md) -> dict[str, VarInfo]:
    """Variables of an FMU file from fmpy's model description ``md`` of it (read once)."""
    deps = {}
    for unknown in md.outputs:
        deps[unknown.variable.name] = (None if unknown.dependencies is None
                                       else tuple(v.name for v in unknown.dependencies))
    # fmpy gives [] both for dependencies="" and for a missing attribute; read the XML to tell.
    deps = _dependencies_from_xml(path, md, deps)
    return {v.name: VarInfo(v.name, v.type, v.causality, v.variability, v.start, v.unit or None,
                            deps.get(v.name)) for v in md.modelVariables}


def _dependencies_from_xml(path, md, deps):
    import xml.etree.ElementTree as ET
    import zipfile
    with zipfile.ZipFile(path) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
    names = [v.name for v in md.modelVariables]
    out = dict(deps)
    if root.get("fmiVersion", "").startswith("3."):     # FMI 3.0: by value reference, <Output>
        by_vr = {v.valueReference: v.name for v in md.modelVariables}
        for output in root.findall("ModelStructure/Output"):
            name = by_vr[int(output.get("valueReference"))]
            text = output.get("dependencies")
            out[name] = None if text is None else tuple(by_vr[int(vr)] for vr in text.split())
        return out
    for unknown in root.findall("ModelStructure/Outputs/Unknown"):
        name = names[int(unknown.get("index")) - 1]
        text = unknown.get("dependencies")
        out[name] = None if text is None else tuple(names[int(i) - 1] for i in text.split())
    return out


def interface_from_table(table) -> dict[str, VarInfo]:
    """Variables of one of our FMUs from its table (the blocks engine has no modelDescription)."""
    out = {}
    for var in table:
        out[var.name] = VarInfo(var.name, var.fmi_type, var.causality, None, var.start, var.unit,
                                () if var.causality == "output" else None)
    return out
