"""docs/fmu-rewind.md's example, run as it stands (its first python block, executed), so the page cannot rot: walk,
detect a fall, restore the states saved 1 s before it, change a parameter, continue."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

pytestmark = pytest.mark.integration   # FMU builds: `pytest -m "not integration"` skips them

DOC = Path(__file__).parents[1] / "docs" / "fmu-rewind.md"


def test_the_rewind_example_in_the_docs_runs_and_rewinds(cpg_fmus, plant_fmu_builder, tmp_path, monkeypatch):
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
    build = tmp_path / "build" / "fmu" / "fmi2"              # where the example expects `redbot-hil fmu build`'s output
    build.mkdir(parents=True)
    (build / "SpikingCPG.fmu").symlink_to(cpg_fmus[2])
    (build / "RedBotPlant.fmu").symlink_to(plant_fmu_builder(2))
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "fmu_rewind_doc"}
    exec(compile(code, str(DOC), "exec"), ns)
    fell_at, outcomes, back = ns["fell_at"], ns["outcomes"], ns["back"]
    assert fell_at is not None and back >= 1                # it walked, then fell
    assert outcomes[6.2] == fell_at                          # back to the saved states, same parameter: same fall
    assert any(t != fell_at for s, t in outcomes.items() if s != 6.2)   # the changed parameter took effect
