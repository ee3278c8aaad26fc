"""Shared by the policy tests: the real chronos-train CLI run as a subprocess."""

import subprocess
import sys

import pytest
import yaml


@pytest.fixture
def chronos_train(tmp_path):
    """``run(config, out_name="trained.pt", progress=False, timeout=300) -> (CompletedProcess, out)``:
    writes ``config`` (a dict, dumped as YAML, or the YAML text itself) to a file in ``tmp_path``
    and runs ``python -m chronos_py.cli.train --config FILE --out tmp_path/out_name``."""

    def run(config, out_name: str = "trained.pt", progress: bool = False, timeout: float = 300):
        cfg = tmp_path / (out_name.rsplit(".", 1)[0] + ".config.yaml")
        cfg.write_text(config if isinstance(config, str) else yaml.safe_dump(config))
        out = tmp_path / out_name
        cmd = [sys.executable, "-m", "chronos_py.cli.train", "--config", str(cfg), "--out", str(out)]
        proc = subprocess.run(cmd + ([] if progress else ["--no-progress"]), capture_output=True,
                              text=True, timeout=timeout)
        return proc, out

    return run
