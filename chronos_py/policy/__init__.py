"""The cognitive architecture's policies: training env, DQN trainer, TorchScript export, runtime.

Other tools use only :func:`chronos_py.policy.runtime.load_policy` (no training code imported).
"""
