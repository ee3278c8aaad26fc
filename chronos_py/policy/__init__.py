"""The cognitive architecture's policies: training env, DQN trainer, TorchScript export, runtime.

Other tools use only :func:`load_policy` (no training code imported): ``load_policy(path)`` gives a
:class:`Policy`, and ``load_policy(path).make_controller()`` an
:class:`~chronos_py.core.controller.AvatarController`.
"""

from .runtime import Policy, PolicyError, load_policy

#: The cognitive architecture every tool runs unless told otherwise: the protocols
#: (protocols/*.yaml name it; a test keeps them in step), ``chronos-server --policy``, the
#: ``chronos-sim`` studies and the analysis' model replication.
DEFAULT_CA_POLICY = "ca_dqn_lead.pt"
#: The paper's own cognitive architecture (3-128-64-11 DQN, retrained as the paper describes).
PAPER_CA_POLICY = "ca_dqn_paper.pt"

__all__ = ["DEFAULT_CA_POLICY", "PAPER_CA_POLICY", "Policy", "PolicyError", "load_policy"]
