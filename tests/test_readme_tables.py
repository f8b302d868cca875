"""The README's parameter tables are the schema's: a changed default, range or meaning fails here
until the README says the same (the expected table is in the message)."""

from __future__ import annotations

from pathlib import Path

import pytest

from tire_start_ros.config.node_parameters import READ_ONLY
from tire_start_ros.config.schema import all_specs, markdown_table

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


@pytest.mark.parametrize("group", sorted({s.group for s in all_specs().values()}))
def test_readme_parameter_table_matches_the_schema(group):
    table = markdown_table(group, READ_ONLY)
    expected = f"#### {group} parameters\n\n{table}\n\n"
    assert expected in README, f"README table for {group} should be:\n{table}"
