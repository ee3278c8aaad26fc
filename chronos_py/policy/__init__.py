"""The cognitive architecture's policies: training env, DQN trainer, TorchScript export, runtime.

Other tools use only :func:`load_policy` (no training code imported):

    from chronos_py.policy import load_policy
    ctrl = load_policy("ca_dqn_lead.pt").make_controller()   # a core.avatars.AvatarController
"""

#: The cognitive architecture every tool runs unless told otherwise: the protocols
#: (protocols/*.yaml name it; a test keeps them in step), ``chronos-server --policy``, the
#: ``chronos-sim`` studies and the analysis' model replication.
DEFAULT_CA_POLICY = "ca_dqn_lead.pt"
#: The paper's own cognitive architecture (3-128-64-11 DQN, retrained as the paper describes).
PAPER_CA_POLICY = "ca_dqn_paper.pt"


def load_policy(path, threads: int | None = 1):
    """:func:`chronos_py.policy.runtime.load_policy`: the policy file ``path`` (a path or a bundled
    name) checked against its metadata; ``.make_controller()`` gives its avatar controller."""
    from .runtime import load_policy as _load

    return _load(path, threads=threads)
