"""The participant client installs with the ``client`` extra only: nothing on its import path
imports torch (checked in a subprocess where ``import torch`` fails)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

CODE = r"""
import sys
sys.modules['torch'] = None  # any 'import torch' now raises ImportError
import chronos_py.cli.client as cli
import chronos_py.clients.gui.app, chronos_py.clients.gui.link, chronos_py.clients.gui.screen
import chronos_py.clients.gui.input_devices, chronos_py.clients.gui.publisher, chronos_py.clients.gui.state
cli.build_parser()
try:
    cli.main(['--help'])
except SystemExit as e:
    assert e.code == 0
heavy = sorted(m for m in ('torch', 'scipy', 'matplotlib', 'mcap', 'rerun') if sys.modules.get(m) is not None)
assert not heavy, heavy
print('CLIENT-IMPORT-OK')
"""


@pytest.mark.integration
def test_client_imports_without_torch():
    env = dict(os.environ, SDL_VIDEODRIVER="dummy")
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, timeout=60, env=env)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "CLIENT-IMPORT-OK" in out.stdout
    assert "--participant" in out.stdout  # the --help text was printed


@pytest.mark.integration
def test_cli_reports_bad_arguments_clearly():
    env = dict(os.environ, SDL_VIDEODRIVER="dummy")
    exe = [sys.executable, "-m", "chronos_py.cli.client"]
    for args, text in ((["-p", "3", "--input", "leap"], "Ultraleap"),
                       (["-p", "3", "--input", "file:/nonexistent/in.csv"], "cannot read"),
                       (["-p", "0"], "participant id"),
                       (["-p", "3", "--size", "12"], "--size"),
                       (["-p", "3", "--session", "bad session!"], "session id")):
        out = subprocess.run(exe + args, capture_output=True, text=True, timeout=60, env=env)
        assert out.returncode == 2, (args, out.stdout, out.stderr)
        assert text in out.stderr, (args, out.stderr)
