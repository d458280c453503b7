"""Entry point of the ``fourcnet`` command (``python -m testbed.cli``): see `testbed.app.cli`."""

import sys

from testbed.app.cli import main

if __name__ == "__main__":
    sys.exit(main())
