"""Airframe parameter sets (design.md section 2.7): the models/ files that make one airframe.

``models/airframes.toml`` names, per set, the airframe, aerodynamics, limits and controller-gain
files; everything that builds a plant or a controller for an airframe goes through
:func:`airframe_set`, so a new airframe is a new set of data files and one table in that file.
Every problem is a :class:`~eppo_blocks.paramfile.ParameterError` naming the file and key.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from models import MODELS_DIR, model_path

from eppo_blocks.paramfile import ParameterError, read_toml

REGISTRY = "airframes"
FILE_KEYS = ("airframe", "aero", "limits", "controller_gains")


@dataclass(frozen=True)
class AirframeSet:
    """One airframe: its name, a description and the models/ file of each parameter set."""
    name: str
    description: str
    airframe: str
    aero: str
    limits: str
    controller_gains: str

    def plant_params(self, payload):
        """The plant's parameters of this airframe with ``payload`` (kg or a payload file)."""
        from eppo_blocks.plant.params import load_plant_params
        return load_plant_params(payload, airframe=self.airframe, aero=self.aero, limits=self.limits)

    def controller_params(self):
        """The controller's parameters of this airframe (its nominal model and gains)."""
        from eppo_blocks.controller.params import load_controller_params
        return load_controller_params(self.controller_gains, airframe=self.airframe, limits=self.limits,
                                      aero=self.aero)     # the nominal torque at airspeed (design.md 4.4)


def _registry(path: Path | None = None) -> tuple[dict, str]:
    path = model_path(REGISTRY) if path is None else Path(path)
    origin = str(path)
    doc = read_toml(path, "airframe registry")
    if not isinstance(doc.get("sets"), dict) or not doc["sets"]:
        raise ParameterError(origin, "sets", "missing: one [sets.<name>] table per airframe")
    return doc, origin


def airframe_names(path: Path | None = None) -> tuple[str, ...]:
    """The names of the airframe sets, in file order."""
    return tuple(_registry(path)[0]["sets"])


def default_airframe(path: Path | None = None) -> str:
    """The name of the default set (``meta.default``)."""
    doc, origin = _registry(path)
    name = doc.get("meta", {}).get("default")
    if name not in doc["sets"]:
        raise ParameterError(origin, "meta.default", f"{name!r} is not a set (known: {', '.join(doc['sets'])})")
    return name


def airframe_set(name: str | None = None, *, origin: str = "airframe", key: str = "airframe",
                 path: Path | None = None) -> AirframeSet:
    """The set called ``name`` (None: the default). An unknown name raises a ParameterError naming
    ``origin`` and ``key`` (the scenario file or option that asked for it); a bad set names the
    registry file and ``sets.<name>.<key>``; a missing data file names it."""
    doc, registry = _registry(path)
    if name is None:
        name = default_airframe(path)
    sets = doc["sets"]
    if not isinstance(name, str) or name not in sets:
        raise ParameterError(origin, key, f"unknown airframe {name!r} (known: {', '.join(sets)}; {registry})")
    table = sets[name]
    if not isinstance(table, dict):
        raise ParameterError(registry, f"sets.{name}", "must be a table")
    unknown = sorted(set(table) - set(FILE_KEYS) - {"description"})
    if unknown:
        raise ParameterError(registry, f"sets.{name}.{unknown[0]}",
                             f"unknown key (known: description, {', '.join(FILE_KEYS)})")
    files = {}
    for file_key in FILE_KEYS:
        ref = table.get(file_key)
        if not isinstance(ref, str) or not ref:
            raise ParameterError(registry, f"sets.{name}.{file_key}", "missing: the models/ file name")
        file = Path(ref) if "/" in ref else MODELS_DIR / (ref if ref.endswith(".toml") else f"{ref}.toml")
        if not file.is_file():
            raise ParameterError(registry, f"sets.{name}.{file_key}", f"file {ref!r} not found in models/")
        files[file_key] = ref
    return AirframeSet(name=name, description=str(table.get("description", "")), **files)


def fmu_parameter_values(name: str | None, payload) -> tuple[dict[str, float], dict[str, float]]:
    """(plant, controller) FMU parameter values of an airframe: every value of its sets, so a
    master can give the shipped FMUs this airframe by their parameters alone (design.md section 5)."""
    chosen = airframe_set(name)
    return chosen.plant_params(payload).flat(), chosen.controller_params().flat()
