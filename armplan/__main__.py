"""``python -m armplan``: the command line, as the ``armplan`` command."""

import sys

try:
    from armplan.cli.main import main
except KeyboardInterrupt:  # Ctrl-C before the command's own handling is in place
    print("armplan: interrupted", file=sys.stderr)
    sys.exit(130)

if __name__ == "__main__":
    sys.exit(main())
