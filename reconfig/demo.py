"""``python -m reconfig.demo --out out/demo``: runs ``reconfig.commands.demo`` (the whole pipeline)."""

import sys

from reconfig.commands.demo import main

if __name__ == "__main__":
    sys.exit(main())
