"""What the README recipe tests share: a section's code blocks, the environment a user's shell
has after `. .venv/bin/activate`, and the final position the recipes print."""
from __future__ import annotations

import os
import re
import sys
from pathlib import Path

README = Path(__file__).resolve().parent.parent / "README.md"
SECTION = "## Using the FMUs in other tools"
FMI3_SUBSECTION = "\n### FMI 3.0 editions\n"


def section_blocks(language: str, fmi3: bool = False) -> list[str]:
    """The ``language`` code blocks of the README's SECTION: those before its FMI 3.0
    subsection, or (``fmi3``) those in it."""
    text = README.read_text()
    assert SECTION in text, f"README.md has no section {SECTION!r}"
    body = text.split(SECTION, 1)[1].split("\n## ", 1)[0]
    assert FMI3_SUBSECTION in body, "the README's FMI 3.0 subsection is missing"
    before, inside = body.split(FMI3_SUBSECTION, 1)
    return re.findall(rf"```{language}\n(.*?)```", inside if fmi3 else before, flags=re.S)


def host_env() -> dict[str, str]:
    """This venv's `eppo` and `python` first on PATH, as after `. .venv/bin/activate`."""
    env = dict(os.environ)
    env["PATH"] = os.pathsep.join([str(Path(sys.executable).parent), env.get("PATH", "")])
    for name in ("LD_PRELOAD", "PYTHONPATH"):
        env.pop(name, None)
    return env


def final_position(stdout: str) -> list[float]:
    """The last ``Plant x, y, h: ...`` line a recipe printed, as numbers."""
    lines = [line for line in stdout.splitlines() if line.startswith("Plant x, y, h:")]
    assert lines, stdout[-500:]
    return [float(v) for v in re.findall(r"[-+0-9.eE]+", lines[-1].split(":", 1)[1])]
