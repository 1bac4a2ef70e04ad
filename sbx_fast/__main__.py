"""``python -m sbx_fast train`` / ``enjoy``: the same as the ``sbx-fast`` command."""

import sys

from sbx_fast.cli import main

if __name__ == "__main__":
    sys.exit(main())
