"""``python -m yielding COMMAND``: the package's commands for one's own files.

``python -m yielding analyse FILE [options]`` is ``python -m paper_figs analyse`` (its
``--help`` lists the options): a program, not a library module; nothing imports it.
"""

import os
import sys

COMMANDS = {"analyse": "one's own packing file: exact yield stress, L(tau), P(f), fbar(phi), a picture"}


def main(argv=None) -> int:
    args = sys.argv[1:] if argv is None else list(argv)
    if not args or args[0] in ("-h", "--help") or args[0] not in COMMANDS:
        lines = ["usage: python -m yielding COMMAND [options]", "", "commands:"]
        lines += [f"  {c:10s} {what}" for c, what in COMMANDS.items()]
        print("\n".join(lines), file=sys.stdout if args[:1] in (["-h"], ["--help"]) else sys.stderr)
        return 0 if args[:1] in (["-h"], ["--help"]) else 2
    for v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(v, "1")
    from paper_figs.own_file import main as analyse   # the program stands above the packages

    return analyse(args[1:], prog="python -m yielding analyse")


if __name__ == "__main__":
    sys.exit(main())
