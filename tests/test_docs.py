"""The README's numbers come from the commands printed next to them."""

from __future__ import annotations

import re
from pathlib import Path

from detector.cli import main

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_base_parameter_table_is_the_params_output(capsys) -> None:
    assert main(["params"]) == 0
    printed = capsys.readouterr().out
    table = "\n".join(line for line in printed.splitlines() if line.startswith("|"))
    match = re.search(r"<!-- params-table:start -->\n(.*?)\n<!-- params-table:end -->", README.read_text(), re.S)
    assert match is not None, "README lost its params-table markers"
    assert match.group(1) == table


def test_readme_reproduction_table_is_the_scripts_output() -> None:
    import runpy

    module = runpy.run_path(str(README.parent / "experiments" / "reproduction.py"), run_name="reproduction")
    match = re.search(r"<!-- reproduction:start -->\n(.*?)\n<!-- reproduction:end -->", README.read_text(), re.S)
    assert match is not None, "README lost its reproduction markers"
    assert match.group(1) == module["report"]()


def test_readme_unknown_dynamics_tables_are_the_scripts_output() -> None:
    import runpy

    module = runpy.run_path(str(README.parent / "experiments" / "unknown_dynamics.py"), run_name="unknown_dynamics")
    match = re.search(
        r"<!-- unknown-dynamics:start -->\n(.*?)\n<!-- unknown-dynamics:end -->", README.read_text(), re.S
    )
    assert match is not None, "README lost its unknown-dynamics markers"
    assert match.group(1) == module["report"]()
