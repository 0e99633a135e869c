"""``python -m armplan``: the command line, as the ``armplan`` command."""

import sys

from armplan.cli.main import main

if __name__ == "__main__":
    sys.exit(main())
