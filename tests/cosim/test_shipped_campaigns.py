"""The campaign specs the project ships parse and expand to the scenarios their headers state
(no FMU is needed for that)."""

import re
from pathlib import Path

import pytest

from cosim.campaign import expand, load_campaign

CAMPAIGNS = Path(__file__).resolve().parents[2] / "campaigns"


@pytest.mark.parametrize("name", sorted(p.name for p in CAMPAIGNS.glob("*.toml")))
def test_shipped_campaign_expands_to_its_stated_size(name):
    path = CAMPAIGNS / name
    header = path.read_text(encoding="utf-8").split("\n\n")[0]
    stated = re.findall(r"(\d+) (?:short )?scenarios", header)
    scenarios = expand(load_campaign(path))
    assert stated, f"{name}: the header should state how many scenarios it runs"
    assert len(scenarios) == int(stated[0]), (name, len(scenarios))
    assert len({s["id"] for s in scenarios}) == len(scenarios)  # ids are unique
