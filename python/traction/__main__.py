"""``python -m traction`` runs the command-line interface."""

from traction.cli import main

raise SystemExit(main())
