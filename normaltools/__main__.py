"""``python -m normaltools`` runs the command line."""

import sys

# cli/ installs as normaltools.cli (pyproject.toml package-dir), which the checker of the source tree
# does not see
from .cli.main import main  # pyright: ignore[reportMissingImports]

sys.exit(main())
