import sys

from reconfig.cli import main

sys.exit(main())
