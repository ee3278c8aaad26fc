"""Authentication and access control for a chronos session (Zenoh user/password + router ACL).

* :mod:`~chronos_py.security.secrets` - the secrets file (accounts), never the command line;
* :mod:`~chronos_py.security.acl` - the router's ACL: participant N publishes only its own hand,
  answer and clock replies and reads only its own view/prompt/ack/status and the control key;
* :mod:`~chronos_py.security.config` - applying both to a ``zenoh.Config`` (router and client),
  and the loud banner of the unauthenticated mode;
* :mod:`~chronos_py.security.preflight` - checks made before a session starts (recording folder
  writable, free disk space);
* :mod:`~chronos_py.security.files` - the permission bits of recordings and exports, and the
  router's temporary password folder (removed once read, stale ones at the next start);
* :mod:`~chronos_py.security.tls` - TLS flags, their Zenoh entries, and the session's security mode;
* :mod:`~chronos_py.security.zlog` - Zenoh's own log in the server's log: failed logins and ACL
  denials, bounded.

See docs/security.md.
"""

from chronos_py.security.acl import build_router_acl, participant_rules
from chronos_py.security.config import (UNAUTHENTICATED_BANNER, RouterSecurity, apply_client_auth,
                                        refuse_secrets_in_cfg, resolve_secrets_path)
from chronos_py.security.preflight import PreflightError, check_recording_dir
from chronos_py.security.secrets import (SECRETS_ENV, Account, ConsoleAccess, MultiAccount, Secrets, SecretsError,
                                         generate_secrets, load_credentials, load_secrets)

__all__ = ["build_router_acl", "participant_rules", "UNAUTHENTICATED_BANNER", "RouterSecurity",
           "apply_client_auth", "refuse_secrets_in_cfg", "resolve_secrets_path", "PreflightError", "ConsoleAccess",
           "check_recording_dir", "SECRETS_ENV", "Account", "MultiAccount", "Secrets", "SecretsError",
           "generate_secrets", "load_credentials", "load_secrets"]
