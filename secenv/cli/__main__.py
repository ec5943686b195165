"""``python -m secenv.cli``."""

import sys

from secenv.cli import main

sys.exit(main())
