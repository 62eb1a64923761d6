"""``python -m dexavatar``: the same command line as ``dexavatar`` (see :mod:`dexavatar.cli`)."""
from dexavatar.cli import main

raise SystemExit(main())
