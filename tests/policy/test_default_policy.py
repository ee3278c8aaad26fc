"""One default CA everywhere: the protocols, chronos-server, the studies and the replication."""

import yaml

from chronos_py import resources
from chronos_py.analysis import simulated_session
from chronos_py.cli.server import build_parser
from chronos_py.policy import DEFAULT_CA_POLICY, PAPER_CA_POLICY, load_policy
from chronos_py.studies import common, networked_delay


def test_every_bundled_protocol_names_the_default_ca():
    for name in ("five_conditions.yaml", "demo.yaml", "delay_proof.yaml"):
        spec = yaml.safe_load(resources.find("protocols", name).read_text())
        assert {p["file"] for p in spec["policies"].values()} == {DEFAULT_CA_POLICY}, name


def test_the_tools_default_to_the_same_ca():
    assert build_parser().parse_args([]).policy == DEFAULT_CA_POLICY
    assert common.DEFAULT_POLICY == DEFAULT_CA_POLICY
    assert networked_delay.pick_policy("auto")[0].name == DEFAULT_CA_POLICY
    assert simulated_session.DEFAULT_CA_POLICY == DEFAULT_CA_POLICY


def test_the_default_and_the_papers_ca_load_and_differ():
    default = load_policy(DEFAULT_CA_POLICY)
    paper = load_policy(PAPER_CA_POLICY)
    assert default.make_controller() is not None and paper.make_controller() is not None
    assert resources.find("policies", DEFAULT_CA_POLICY) != resources.find("policies", PAPER_CA_POLICY)
