"""``python -m lpvgen``: the CLI."""

import sys

from lpvgen.cli.main import main

sys.exit(main())
