"""python -m chronos_py.security generate --participants 1-5 --out secrets.yaml

Make a secrets file (random passwords, mode 0600) for a session, or extract one participant's
account from it for that participant's computer::

    python -m chronos_py.security generate --participants 1-5 --out secrets.yaml
    python -m chronos_py.security extract secrets.yaml --participant 3 --out p3.yaml

``--with-synth`` also creates an account that may act as *every* participant (for the host of
``chronos-server --synthetic``); without it there is none. The server reads the whole file (``chronos-server --secrets secrets.yaml``); participant 3's
computer gets only ``p3.yaml`` (``chronos-client --participant 3 --secrets p3.yaml``). Passwords
are never printed.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import yaml


def _write_private(path: Path, data: dict, force: bool) -> None:
    if path.exists() and not force:
        raise SystemExit(f"{path} exists (use --force to overwrite)")
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="utf-8") as f:
        f.write("# chronos secrets - keep private (mode 0600), never commit\n")
        yaml.safe_dump(data, f, sort_keys=False)
    os.chmod(path, 0o600)


def _ids(text: str) -> list[int]:
    out: list[int] = []
    for part in text.split(","):
        if "-" in part:
            a, b = part.split("-", 1)
            out += range(int(a), int(b) + 1)
        else:
            out.append(int(part))
    return out


def main(argv: list[str] | None = None) -> int:
    from chronos_py.security.secrets import SecretsError, generate_secrets, load_secrets

    ap = argparse.ArgumentParser(prog="python -m chronos_py.security", description=__doc__.split("\n\n")[1])
    sub = ap.add_subparsers(dest="cmd", required=True)
    g = sub.add_parser("generate", help="a new secrets file with random passwords")
    g.add_argument("--participants", required=True, help="ids, e.g. 1-5 or 1,2,4")
    g.add_argument("--with-synth", nargs="?", const="synth", default=None, metavar="USER",
                   help="also create an account that may act as every participant (synthetic humans; "
                        "user name USER, default 'synth'); without it there is none")
    g.add_argument("--out", required=True)
    g.add_argument("--force", action="store_true")
    e = sub.add_parser("extract", help="one participant's account, for that participant's computer")
    e.add_argument("secrets")
    e.add_argument("--participant", type=int, required=True)
    e.add_argument("--out", required=True)
    e.add_argument("--force", action="store_true")
    args = ap.parse_args(argv)
    try:
        if args.cmd == "generate":
            s = generate_secrets(_ids(args.participants), multi_user=args.with_synth or None)
            _write_private(Path(args.out), s.model_dump(mode="json", exclude_none=True), args.force)
            print(f"wrote {args.out}: {len(s.participants)} participant accounts"
                  + (f" + '{args.with_synth}' for all" if args.with_synth else "")
                  + " + the console token (mode 0600)")
        else:
            acc = load_secrets(args.secrets).for_participant(args.participant)
            _write_private(Path(args.out), {"user": acc.user, "password": acc.password}, args.force)
            print(f"wrote {args.out}: the account of participant {args.participant} (mode 0600)")
    except (SecretsError, ValueError) as err:
        print(f"chronos_py.security: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
