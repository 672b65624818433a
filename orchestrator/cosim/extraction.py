"""One extraction and one model-description parse per FMU file and process (design.md section 11).

Every run of the FMU engine used to unzip each FMU into a fresh folder, parse its
modelDescription.xml three times (our interface reader, fmpy's reader with its schema check,
and once more for the dependencies) and delete the folder at the end. Deleting it also made
the next run import the FMUs' Python packages and compiled kernels again (pythonfmu runs the
slave script in the host's interpreter; ``fmus.support.forget_vanished_modules`` drops the
modules whose files are gone). Here an FMU file is extracted and parsed once per process and
kept while the file is unchanged (same path, size, modification time and inode): a run then
starts from the instantiation. A changed file is extracted anew and its old folder removed,
so that the modules loaded from it are imported again from the new one. Every folder is
removed when the process exits (or by :func:`release`).
"""
from __future__ import annotations

import atexit
import os
import shutil
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Extracted:
    """An FMU file's extraction folder, its fmpy model description and our interface of it."""
    folder: Path
    model_description: object
    interface: dict


_LOCK = threading.RLock()
_ROOT: list[Path] = []                                  # the process's folder, made on first use
_CACHE: dict[str, tuple[tuple[int, int, int, int], Extracted]] = {}     # resolved path -> (identity, entry)


def _identity(path: Path) -> tuple[int, int, int, int]:
    st = os.stat(path)
    return st.st_size, st.st_mtime_ns, st.st_ino, st.st_dev


def _root() -> Path:
    if not _ROOT:
        _ROOT.append(Path(tempfile.mkdtemp(prefix="eppo_fmus_")))
        atexit.register(release)
    return _ROOT[0]


def model_description(path: Path | str, component: str):
    """fmpy's model description of an FMU file (schema-checked), parsed once per unchanged file;
    an unreadable file is an ``FmuLoadError`` naming the component and the file."""
    from orchestrator.cosim.fmu_instance import read_description
    path = Path(path)
    key, ident = str(path.resolve()), _identity(path)
    with _LOCK:
        known = _DESCRIPTIONS.get(key)
        if known is None or known[0] != ident:
            known = _DESCRIPTIONS[key] = (ident, read_description(path, component), {})
        return known[1]


def known_description(path: Path | str):
    """fmpy's model description of an FMU file if this process has read it while unchanged, else None."""
    try:
        path = Path(path)
        key, ident = str(path.resolve()), _identity(path)
    except OSError:
        return None
    with _LOCK:
        known = _DESCRIPTIONS.get(key)
        return known[1] if known is not None and known[0] == ident else None


def description(path: Path | str, component: str):
    """``(model description, interface)`` of an FMU file, each read once per unchanged file."""
    from orchestrator.cosim.interface import interface_from_description
    with _LOCK:
        md = model_description(path, component)
        memo = _DESCRIPTIONS[str(Path(path).resolve())][2]
        if "interface" not in memo:
            memo["interface"] = interface_from_description(path, md)
        return md, memo["interface"]


#: resolved path -> (identity, model description, {"interface": ...} once read)
_DESCRIPTIONS: dict[str, tuple[tuple[int, int, int, int], object, dict]] = {}


def extracted(path: Path | str, component: str) -> Extracted:
    """The extraction of an FMU file for this process (made on first use, see the module
    docstring); an archive that cannot be extracted is an error naming the component."""
    from fmpy import extract

    from orchestrator.cosim.fmu_instance import FmuLoadError
    path = Path(path)
    key, ident = str(path.resolve()), _identity(path)
    with _LOCK:
        known = _CACHE.get(key)
        if known is not None and known[0] == ident and known[1].folder.is_dir():
            return known[1]
        md, interface = description(path, component)
        folder = Path(tempfile.mkdtemp(prefix=f"{path.stem}_", dir=_root()))
        try:
            extract(str(path), unzipdir=str(folder))
        except Exception as exc:                        # noqa: BLE001 - named below
            shutil.rmtree(folder, ignore_errors=True)
            raise FmuLoadError(f"component {component!r}: cannot extract {path}: {exc}") from None
        if known is not None:                           # the file changed: its modules are reloaded
            shutil.rmtree(known[1].folder, ignore_errors=True)
        entry = Extracted(folder, md, interface)
        _CACHE[key] = (ident, entry)
        return entry


def release() -> None:
    """Remove every extraction of this process (also run at exit)."""
    with _LOCK:
        _CACHE.clear()
        _DESCRIPTIONS.clear()
        for root in _ROOT:
            shutil.rmtree(root, ignore_errors=True)
        _ROOT.clear()
