"""``python -m vaopp_addon apply INPUT.exr -o OUTPUT.exr [options]``."""

import sys

from .cli import main

if __name__ == "__main__":
    sys.exit(main())
