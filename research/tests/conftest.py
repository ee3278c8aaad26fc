"""research/ on the path and the retired kinds registered with the package's runtime."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import retired_kinds  # noqa: E402,F401 - registers ca_dqn_hist_v1, ca_lead_v1, ca_lead_sync_v1
