"""``python -m salt_sim ...`` = ``salt sim ...``."""

from salt_sim.cli import main

raise SystemExit(main())
