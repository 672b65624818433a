"""Compile the hot kernels (:data:`eppo_blocks.compiled.KERNELS`) from their Python source.

Cython in pure-Python mode (design.md section 11): the unchanged ``.py`` of each kernel,
with the augmenting ``.pxd`` beside it (C math, :file:`eppo_blocks/kernel_math.pxd`) and the
few type annotations the module carries, is translated to C and compiled with the C compiler
(``CC``, default ``cc``) against this interpreter's headers into
``<folder>/eppo_blocks/.../<module><EXT_SUFFIX>``. ``manifest.json`` records each source's
SHA-256 (:func:`eppo_blocks.compiled.source_digest`): the loader uses a build only for the
sources it was made from.

Builds are cached by content (source, pxd, C math, Cython version, flags, interpreter) in
``build/kernels/.cache``: rebuilding the FMUs after an unrelated change compiles nothing.
``eppo build`` calls :func:`build_kernels` once and copies the folder into every FMU's
resources (:func:`stage_kernels`). Without Cython or a C compiler the FMUs are built without
compiled kernels (a warning says why) and run their Python source. ``EPPO_BUILD_KERNELS=0``
builds without them on purpose.

Floating point: ``-O2`` with ``-ffp-contract=off`` and no fast-math, so that each operation
is the IEEE operation Python performs (no fused multiply-add, no reassociation).
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import sysconfig
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from eppo_blocks.compiled import KERNELS, MANIFEST, extension_path, source_digest

REPO = Path(__file__).resolve().parent.parent
DEFAULT_KERNEL_DIR = REPO / "build" / "kernels"
C_MATH = REPO / "eppo_blocks" / "kernel_math.pxd"
BUILD_VARIABLE = "EPPO_BUILD_KERNELS"
CFLAGS = ("-O2", "-fPIC", "-shared", "-ffp-contract=off", "-fno-strict-aliasing", "-fwrapv",
          "-Wl,--build-id=none", "-Wno-unused-function")
#: Cython directives for every kernel (cpow: x ** y on doubles is C pow, a double, as Python gives
#: for the kernels' non-negative bases, not complex); annotation typing only where a module's annotations are
#: meant as C types (elsewhere ``x: float`` may receive an array and must stay a Python object).
DIRECTIVES = {"language_level": "3", "binding": "True", "annotation_typing": "False", "cpow": "True",
              "emit_code_comments": "False"}
TYPED_ANNOTATIONS = ("eppo_blocks.plant.mass", "eppo_blocks.plant.dynamics", "eppo_blocks.controller.outer_loop", "eppo_blocks.controller.rotor_inversion",
                     "eppo_blocks.controller.backstepping", "eppo_blocks.commander.obstacles",
                     "eppo_blocks.commander.guidance", "eppo_blocks.commander.safety_filter")


class KernelBuildError(RuntimeError):
    """A kernel could not be compiled."""


def source_file(name: str) -> Path:
    return REPO.joinpath(*name.split(".")).with_suffix(".py")


def _directives(name: str) -> dict[str, str]:
    directives = dict(DIRECTIVES)
    if name in TYPED_ANNOTATIONS:
        directives["annotation_typing"] = "True"
    return directives


def _cache_key(name: str, cython_version: str) -> str:
    src = source_file(name)
    parts = [name, source_digest(src), hashlib.sha256(C_MATH.read_bytes()).hexdigest(), cython_version,
             " ".join(CFLAGS), json.dumps(_directives(name), sort_keys=True), sys.version, sysconfig.get_platform(),
             os.environ.get("CC", "cc")]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:24]


def compile_kernel(name: str, target: Path, work: Path) -> Path:
    """Cython + C compiler: the kernel ``name`` into the extension module ``target``."""
    src = source_file(name)
    c_file = work / (name + ".c")
    command = [sys.executable, "-m", "cython", "-3", "-I", str(REPO), "-o", str(c_file)]
    for key, value in _directives(name).items():
        command += ["-X", f"{key}={value}"]
    done = subprocess.run(command + [str(src)], capture_output=True, text=True, cwd=REPO)
    if done.returncode != 0:
        raise KernelBuildError(f"cython failed on {src.relative_to(REPO)}:\n{(done.stderr or done.stdout).strip()}")
    compiler = os.environ.get("CC", "cc")
    include = sysconfig.get_paths()["include"]
    command = [compiler, *CFLAGS, f"-I{include}", str(c_file), "-o", str(target)]
    try:
        done = subprocess.run(command, capture_output=True, text=True)
    except OSError as exc:
        raise KernelBuildError(f"cannot run the C compiler {compiler!r} for {name} ({exc}); install gcc or set CC") from None
    if done.returncode != 0:
        raise KernelBuildError(f"compiling {name} failed:\n{done.stderr.strip()[-4000:]}")
    return target


def build_kernels(out: Path | str = DEFAULT_KERNEL_DIR, log=print, jobs: int = 2) -> Path:
    """Compile every kernel for this interpreter into ``out`` (cached; module docstring)."""
    try:
        import Cython
    except ImportError:
        raise KernelBuildError("Cython is not installed (pip install -e '.[kernels]', see pyproject.toml)") from None
    out = Path(out)
    cache = out / ".cache"
    cache.mkdir(parents=True, exist_ok=True)
    suffix = extension_path(Path("."), "m").name[1:]
    keys = {name: _cache_key(name, Cython.__version__) for name in KERNELS}
    missing = [name for name in KERNELS if not (cache / f"{name}-{keys[name]}{suffix}").is_file()]
    if missing:
        log(f"compiling {len(missing)} kernel(s) with Cython {Cython.__version__}: {', '.join(missing)}")
        work = cache / "work"
        work.mkdir(exist_ok=True)

        def one(name):
            part = cache / f"{name}-{keys[name]}.part{suffix}"
            compile_kernel(name, part, work)
            part.replace(cache / f"{name}-{keys[name]}{suffix}")

        with ThreadPoolExecutor(max(1, jobs)) as pool:
            list(pool.map(one, missing))
        shutil.rmtree(work, ignore_errors=True)
    manifest = {}
    for name in KERNELS:
        target = extension_path(out, name)
        target.parent.mkdir(parents=True, exist_ok=True)
        _install_file(cache / f"{name}-{keys[name]}{suffix}", target)
        manifest[name] = source_digest(source_file(name))
    (out / MANIFEST).write_text(json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return out


def _install_file(source: Path, target: Path) -> None:
    """Copy by rename: a process that has the old library mapped keeps a valid mapping (writing
    over a loaded shared library in place crashes that process)."""
    data = source.read_bytes()
    if target.is_file() and target.read_bytes() == data:
        return
    part = target.with_name(target.name + ".part")
    part.write_bytes(data)
    os.replace(part, target)


def wanted() -> bool:
    """False when ``EPPO_BUILD_KERNELS=0`` asks for FMUs without compiled kernels."""
    return os.environ.get(BUILD_VARIABLE, "1").strip() not in ("0", "no", "false", "off")


def stage_kernels(stage: Path, log=print) -> Path | None:
    """The hook of fmus/build.py: compiled kernels into ``stage/kernels`` (an FMU's resources),
    or None (with a warning) when they cannot be built here or are not wanted."""
    if not wanted():
        return None
    try:
        built = build_kernels(log=log)
    except KernelBuildError as exc:
        log(f"warning: FMUs built without compiled kernels (they run the Python source): {exc}")
        return None
    target = Path(stage) / "kernels"
    shutil.copytree(built, target, ignore=shutil.ignore_patterns(".cache"))
    return target
