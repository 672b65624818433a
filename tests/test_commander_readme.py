"""fmus/README-AvoidanceCommander.md lists every safety-layer constant the FMU exposes as safety.<name>
(the fields of SafetyConstants, data in models/safety.toml), each once and none that does not exist."""
import dataclasses
import re
from pathlib import Path

from eppo_blocks.commander.safety_params import SafetyConstants

README = Path(__file__).resolve().parents[1] / "fmus" / "README-AvoidanceCommander.md"


def test_the_readme_lists_every_safety_constant():
    text = README.read_text()
    item = re.search(r"- `safety_layer`.*?`safety\.<name>` \([^)]*\):(.*?)\.\n- ", text, re.S)
    assert item, "the safety.<name> item of the Parameters list"
    listed = [name.strip() for name in item.group(1).split(",")]
    fields = [f.name for f in dataclasses.fields(SafetyConstants)]
    assert sorted(listed) == sorted(fields)
    assert len(listed) == len(set(listed))
