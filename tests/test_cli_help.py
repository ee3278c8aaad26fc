"""Every chronos-sim subcommand's help renders (argparse %-formats help strings)."""

import pytest

from chronos_py.cli import sim


def test_chronos_sim_help_and_every_subcommand_help(capsys):
    with pytest.raises(SystemExit) as e:
        sim.main(["--help"])
    assert e.value.code == 0
    parser = sim.build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    assert {"theorem", "robustness", "literature-table", "all"} <= set(sub.choices)
    for name, p in sub.choices.items():
        assert name in p.format_help()
