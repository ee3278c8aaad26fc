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


@pytest.mark.parametrize("module", ["server", "client", "synth"])
def test_session_clis_describe_themselves_whole_and_every_option(module):
    """The description is not cut mid-sentence and every option says what it does."""
    import argparse
    import importlib

    parser = importlib.import_module(f"chronos_py.cli.{module}").build_parser()
    desc = parser.description.strip()
    assert desc.endswith((".", ")")), desc[-80:]
    assert not desc.endswith(("and either", "either")), desc[-80:]
    missing = [a.option_strings for a in parser._actions
               if a.option_strings and not isinstance(a, argparse._HelpAction) and not (a.help or "").strip()]
    assert missing == []
    parser.format_help()   # every help string %-formats
