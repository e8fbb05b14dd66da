"""``python -m hqp_compare`` runs the CLI."""

import sys

from .cli import main

sys.exit(main())
