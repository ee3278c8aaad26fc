"""chronos-recover broken.mcap fixed.mcap

Rewrite a recording whose server was killed (no footer) into a valid MCAP file holding every
message up to the last complete chunk (at most ~0.5 s before the kill). Prints what was recovered;
exit status 0 on success, 1 if the source cannot be read at all, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import sys

from chronos_py.recording.recover import recover


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="chronos-recover", description=__doc__.split("\n\n")[1])
    p.add_argument("source", help="the broken (or any) .mcap recording")
    p.add_argument("destination", help="where to write the recovered, finished .mcap")
    p.add_argument("--force", action="store_true", help="overwrite the destination if it exists")
    args = p.parse_args(argv)
    try:
        report = recover(args.source, args.destination, overwrite=args.force)
    except FileExistsError as exc:
        print(f"chronos-recover: {exc}", file=sys.stderr)
        return 2
    except (OSError, ValueError) as exc:
        print(f"chronos-recover: cannot recover {args.source}: {exc}", file=sys.stderr)
        return 1
    print(report.render())
    return 0


if __name__ == "__main__":
    sys.exit(main())
