"""``python -m pneuctl.studies.contact.analysis``: validate the linear contact model against the simulator."""

from .validation import main

raise SystemExit(main())
