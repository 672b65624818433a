"""Compiled kernels: load the C build of a hot module when there is one, else its Python source.

The hot scalar kernels (:data:`KERNELS`: the plant's rate function and integrator, the
controller's law, the commander's forces and safety layer) have one implementation, their
Python module. ``eppo build`` compiles the same files with Cython (pure-Python mode: types
from the ``.pxd`` beside the module and a few annotations; design.md section 11) into a
folder of extension modules, ``<folder>/eppo_blocks/.../<module><EXT_SUFFIX>``, with a
``manifest.json`` of the sources' SHA-256. Each FMU carries that folder in its resources.

:class:`KernelFinder` (installed by ``eppo_blocks/__init__.py``, so before any kernel is
imported) answers the import of a kernel module with the compiled one when

* ``EPPO_KERNELS`` is ``auto`` (the default) or ``compiled`` (``interpreted`` never loads one),
* the folder has a build for this interpreter (the file name carries the Python version and
  platform, so another Python or OS finds none),
* the manifest's hash equals that of the ``.py`` (and ``.pxd``) the import would read
  (a module edited since the build is not shadowed by a stale C build), and
* the extension loads (the shared library opens and initialises).

Otherwise the Python source is imported and, under ``auto``, the reason is logged (logger
``eppo_blocks.compiled``, and by each FMU instance through the FMI logger) and kept in
:data:`MESSAGES`; under ``compiled`` the import fails with that reason. ``EPPO_KERNEL_DIR``
names the folder; by default it is ``kernels/`` beside the ``eppo_blocks`` package (an FMU's
resources), else ``build/kernels/`` there (the repository after ``eppo build``).
"""
from __future__ import annotations

import hashlib
import importlib.abc
import importlib.machinery
import importlib.util
import json
import logging
import os
import sys
from pathlib import Path

#: The modules compiled by ``eppo build`` (fmus/kernels.py), in import-dependency order.
KERNELS = (
    "eppo_blocks.frames",
    "eppo_blocks.inputs",
    "eppo_blocks.plant.mass",
    "eppo_blocks.plant.dynamics",
    "eppo_blocks.controller.outer_loop",
    "eppo_blocks.controller.backstepping",
    "eppo_blocks.controller.rotor_inversion",
    "eppo_blocks.controller.law",
    "eppo_blocks.commander.obstacles",
    "eppo_blocks.commander.footprints",
    "eppo_blocks.commander.potential",
    "eppo_blocks.commander.guidance",
    "eppo_blocks.commander.safety_filter",
    "eppo_blocks.commander.safety_layer",
    "eppo_blocks.commander.avoidance",
)
MODE_VARIABLE = "EPPO_KERNELS"
DIR_VARIABLE = "EPPO_KERNEL_DIR"
MODES = ("auto", "compiled", "interpreted")
MANIFEST = "manifest.json"
PACKAGE_ROOT = Path(__file__).resolve().parent.parent

#: Why a kernel was imported from its Python source under ``auto`` (one line per module).
MESSAGES: list[str] = []
#: ``{module: "compiled" | "interpreted"}`` for the kernels imported so far in this process.
LOADED: dict[str, str] = {}
_log = logging.getLogger("eppo_blocks.compiled")


class KernelLoadError(ImportError):
    """``EPPO_KERNELS=compiled`` and a kernel's compiled module cannot be used."""


def mode() -> str:
    value = os.environ.get(MODE_VARIABLE, "auto").strip().lower() or "auto"
    if value not in MODES:
        raise KernelLoadError(f"environment variable {MODE_VARIABLE}={value!r}: expected one of {', '.join(MODES)}")
    return value


def kernel_dir(root: Path = PACKAGE_ROOT) -> Path:
    """The folder of compiled kernels for the ``eppo_blocks`` found in ``root`` (module docstring)."""
    given = os.environ.get(DIR_VARIABLE)
    if given:
        return Path(given)
    carried = Path(root) / "kernels"
    return carried if carried.is_dir() else Path(root) / "build" / "kernels"


def source_digest(py_file: Path) -> str:
    """SHA-256 of a kernel's ``.py`` and, when there is one, its ``.pxd`` (what the build read)."""
    digest = hashlib.sha256(Path(py_file).read_bytes())
    pxd = Path(py_file).with_suffix(".pxd")
    if pxd.is_file():
        digest.update(b"\0pxd\0" + pxd.read_bytes())
    return digest.hexdigest()


def extension_path(folder: Path, name: str) -> Path:
    """Where the compiled module ``name`` for this interpreter lies under ``folder``."""
    return Path(folder, *name.split(".")).with_name(name.rpartition(".")[2] + importlib.machinery.EXTENSION_SUFFIXES[0])


def _manifest(folder: Path) -> dict:
    try:
        return json.loads((folder / MANIFEST).read_text())
    except (OSError, ValueError):
        return {}


class _CompiledOrSource(importlib.abc.Loader):
    """Loads the extension; if it does not load, the source (or raises under ``compiled``)."""

    def __init__(self, name: str, extension: Path, source_spec, strict: bool):
        self.name, self.strict, self.source_spec = name, strict, source_spec
        self.extension = importlib.machinery.ExtensionFileLoader(name, str(extension))
        self.fallback = False

    def create_module(self, spec):
        try:
            return self.extension.create_module(spec)
        except (ImportError, OSError) as exc:
            reason = f"compiled module {spec.origin} does not load ({type(exc).__name__}: {exc})"
            if self.strict:
                raise KernelLoadError(f"kernel {self.name}: {reason} ({MODE_VARIABLE}=compiled)") from exc
            self.fallback = True
            _interpreted(self.name, reason)
            return None

    def exec_module(self, module):
        if not self.fallback:
            self.extension.exec_module(module)
            LOADED[self.name] = "compiled"
            return
        module.__file__ = self.source_spec.origin
        module.__spec__ = self.source_spec
        module.__loader__ = self.source_spec.loader
        self.source_spec.loader.exec_module(module)


def _interpreted(name: str, reason: str) -> None:
    LOADED[name] = "interpreted"
    line = f"kernel {name}: interpreted (Python source): {reason}"
    MESSAGES.append(line)
    _log.warning(line)


class KernelFinder(importlib.abc.MetaPathFinder):
    """Meta-path finder for :data:`KERNELS` (module docstring)."""

    def find_spec(self, name, path, target=None):
        if name not in KERNELS:
            return None
        source = importlib.machinery.PathFinder.find_spec(name, path)
        if source is None or source.origin is None or not source.origin.endswith(".py"):
            return None                                  # not our source layout: the usual import
        wanted = mode()
        if wanted == "interpreted":
            LOADED[name] = "interpreted"
            return source
        # the folder beside the package being imported (an FMU's resources may move between runs)
        folder = kernel_dir(Path(source.origin).parents[name.count(".")])
        extension = extension_path(folder, name)
        reason = None
        if not extension.is_file():
            reason = f"no compiled module for this interpreter in {folder}"
        else:
            built = _manifest(folder).get(name)
            if built != source_digest(Path(source.origin)):
                reason = (f"compiled module {extension} was built from other sources than {source.origin} "
                          f"(rebuild with 'eppo build')")
        if reason is not None:
            if wanted == "compiled":
                raise KernelLoadError(f"kernel {name}: {reason} ({MODE_VARIABLE}=compiled)")
            _interpreted(name, reason)
            return source
        loader = _CompiledOrSource(name, extension, source, strict=wanted == "compiled")
        return importlib.util.spec_from_file_location(name, str(extension), loader=loader)


def install() -> None:
    """Put :class:`KernelFinder` first on ``sys.meta_path`` (once per process)."""
    if not any(isinstance(finder, KernelFinder) for finder in sys.meta_path):
        # one finder per process: drop one left by an earlier copy of this module (an FMU run
        # from a folder that is gone, see fmus.support.forget_vanished_modules)
        sys.meta_path[:] = [f for f in sys.meta_path if type(f).__qualname__ != KernelFinder.__qualname__
                            or type(f).__module__ != __name__]
        sys.meta_path.insert(0, KernelFinder())


def status() -> dict[str, str]:
    """``{kernel: "compiled" | "interpreted" | "not imported"}`` in this process."""
    return {name: LOADED.get(name, "not imported") for name in KERNELS}
