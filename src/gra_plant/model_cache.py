"""The built-in aircraft builder's models, kept in the design cache.

Building the regional jet (structure, modes, strip aerodynamics, Roger fits, trim) is fast, but
its modules import ``scipy.special`` and ``scipy.linalg``: about 0.25 s of every ``gra-sil run``
before the first node starts, for a model that only changes when its configuration, its
perturbations or the builder's code do.  So the model is stored in the design cache
(:mod:`gra_design.cache`: place, atomic writes, ``GRA_SIL_CACHE=off``) under a key hashed from
the configuration, the perturbations and the source text of every module of this package (read
as text, not imported: importing them is the cost being saved).  A cached model is the built one
to the bit: matrices as their float64 bytes, the provenance (``meta``) through exact JSON.
"""

from __future__ import annotations

import copy
import functools
from pathlib import Path
from typing import Any

from gra_design import cache
from gra_design.statespace import StateSpaceModel

__all__ = ["cached_build"]

_MATRICES = ("A", "B", "Bg", "C", "Dg")
_NAMES = ("state_names", "input_names", "output_names", "state_units", "input_units",
          "output_units")


@functools.lru_cache(maxsize=1)  # read once per process, as the design cache's code fingerprint
def _builder_source() -> str:
    """The text of every module of the package, in name order: what the builder's numbers
    depend on besides its inputs (this module's own text included)."""
    here = Path(__file__).resolve().parent
    return "".join(f"# {p.name}\n{p.read_text()}" for p in sorted(here.glob("*.py")))


def _pack(model: StateSpaceModel) -> dict[str, Any]:
    return {**{k: getattr(model, k) for k in _MATRICES},
            **{k: tuple(getattr(model, k)) for k in _NAMES}, "meta": model.meta}


def _unpack(data: dict[str, Any]) -> StateSpaceModel:
    return StateSpaceModel(**{k: data[k] for k in _MATRICES},
                           **{k: tuple(data[k]) for k in _NAMES},
                           meta=copy.deepcopy(data["meta"]))


def cached_build(config: dict[str, Any], perturb: dict[str, Any] | None = None
                 ) -> StateSpaceModel:
    """:func:`gra_plant.builder.build_model` of ``config`` and ``perturb``, from the design
    cache when it holds it (built and stored otherwise).

    Raises
    ------
    ConfigError
        If the configuration or ``perturb`` is invalid (from the builder, on a miss; an
        invalid input is never stored).
    """
    def build() -> StateSpaceModel:
        from gra_plant.builder import build_model

        return build_model(config, perturb=perturb)

    model, _hit, _path = cache.cached("plantmodel", (config, perturb or {}, _builder_source()),
                                      build, _pack, _unpack)
    return model
