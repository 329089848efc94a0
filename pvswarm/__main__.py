"""`python -m pvswarm` runs the `pvswarm` command."""

import sys

from pvswarm.main import main

sys.exit(main())
