"""``chronos-train`` with the retired kinds registered (``retired_kinds``), for the retired
configs of ``research/policies/`` (e.g. the history DQN, kind ``ca_dqn_hist_v1``):

    python research/train.py --config research/policies/ca_dqn_delay.yaml --out research/policies/ca_dqn_delay.pt
"""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import retired_kinds  # noqa: E402,F401 - registers the retired kinds

from chronos_py.cli.train import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
