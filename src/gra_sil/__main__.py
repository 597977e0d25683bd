"""``python -m gra_sil ...``: the ``gra-sil`` command exactly as its console script runs it
(:func:`gra_sil.console.main`: the early fork server of ``run``, Ctrl-C as one line)."""

from gra_sil.console import main

raise SystemExit(main())
