"""Zenoh configuration defaults of every chronos process: multicast scouting off, a maximum
message size; the flags that change them; a config file's own values respected."""

from __future__ import annotations

import argparse

import pytest

from chronos_py.wire.zconfig import (KEY_MAX_MESSAGE_SIZE, KEY_MULTICAST, MAX_MESSAGE_SIZE, _get,
                                     add_zenoh_args, config_from_args, make_config)


def parse(*argv: str) -> argparse.Namespace:
    p = argparse.ArgumentParser()
    add_zenoh_args(p, default_mode="client", default_connect=("tcp/127.0.0.1:7447",))
    return p.parse_args(list(argv))


def test_defaults_scouting_off_and_message_size_bounded():
    cfg = make_config("router", ["tcp/127.0.0.1:7447"])
    assert _get(cfg, KEY_MULTICAST) is False
    assert _get(cfg, KEY_MAX_MESSAGE_SIZE) == MAX_MESSAGE_SIZE == 64 * 1024
    cfg, _, _ = config_from_args(parse())
    assert _get(cfg, KEY_MULTICAST) is False and _get(cfg, KEY_MAX_MESSAGE_SIZE) == MAX_MESSAGE_SIZE


def test_flags_opt_in_and_override():
    cfg, _, _ = config_from_args(parse("--multicast-scouting", "--max-message-size", "131072"))
    assert _get(cfg, KEY_MULTICAST) is True and _get(cfg, KEY_MAX_MESSAGE_SIZE) == 131072
    cfg, _, _ = config_from_args(parse("--no-multicast-scouting"))  # the old flag: still accepted
    assert _get(cfg, KEY_MULTICAST) is False
    cfg, _, _ = config_from_args(parse("--cfg", f"{KEY_MAX_MESSAGE_SIZE}:200000"))
    assert _get(cfg, KEY_MAX_MESSAGE_SIZE) == 200000
    with pytest.raises(ValueError, match="contradict"):
        config_from_args(parse("--multicast-scouting", "--no-multicast-scouting"))
    with pytest.raises(SystemExit):
        parse("--max-message-size", "12")


def test_config_file_values_win_over_the_defaults(tmp_path):
    f = tmp_path / "z.json5"
    f.write_text('{scouting: {multicast: {enabled: true}}, transport: {link: {rx: {max_message_size: 99999}}}}')
    cfg = make_config("client", config_file=str(f))
    assert _get(cfg, KEY_MULTICAST) is True and _get(cfg, KEY_MAX_MESSAGE_SIZE) == 99999
    cfg = make_config("client", config_file=str(f), multicast_scouting=False, max_message_size=70000)
    assert _get(cfg, KEY_MULTICAST) is False and _get(cfg, KEY_MAX_MESSAGE_SIZE) == 70000


@pytest.mark.parametrize("prog", ["chronos_py.cli.server", "chronos_py.cli.client", "chronos_py.cli.synth"])
def test_every_chronos_process_has_the_flags(prog):
    import importlib

    text = importlib.import_module(prog).build_parser().format_help()
    assert "--multicast-scouting" in text and "--max-message-size" in text
