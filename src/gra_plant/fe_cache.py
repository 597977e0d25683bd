"""The design cache for the Nastran/DLM builder's slow steps (AIC matrices, modes).

:func:`gra_design.cache.cached` keys every entry also on the design layer's own modules
(observer, scenario, units ...), which have nothing to do with an AIC matrix; here the key is
the inputs, the computing module's source, and the numpy, scipy and panelaero versions, so
the 160 MB of DC-3 AIC matrices are not recomputed whenever a scenario field changes.  The
storage (place, atomic writes, ``GRA_SIL_CACHE``) is the design cache's.
"""

from __future__ import annotations

import importlib.metadata
import sys
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from gra_design import cache

__all__ = ["cached_array"]

_T = TypeVar("_T")


def _versions() -> str:
    return "|".join(f"{p}={importlib.metadata.version(p)}" for p in ("numpy", "scipy",
                                                                    "panelaero"))


def cached_array(kind: str, module: str, key_parts: Iterable[Any],
                 compute: Callable[[], dict[str, np.ndarray]]) -> tuple[dict[str, Any], bool]:
    """``compute()`` (a dict of arrays), or its stored value: ``(value, hit)``."""
    path = getattr(sys.modules[module], "__file__", None)
    source = Path(path).read_text() if path else ""
    key = cache.content_key(kind, source, _versions(), np.__version__, *key_parts)
    root = cache.cache_root()
    stored = cache.load(root, kind, key)
    if stored is not None:
        return stored, True
    value = compute()
    cache.store(root, kind, key, value)
    return value, False
