"""The material models the compiled solver has, and what each of them is.

The traits come from the Fortran model units (``api_material_traits``), so Python keeps no
list of its own that could disagree with the solver::

    >>> from pysph_fortran.materials import material_traits
    >>> material_traits()["krieg"].granular
    True
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

from .errors import _text, load_api

__all__ = ["MaterialTraits", "material_traits", "models_where"]


@dataclass(frozen=True)
class MaterialTraits:
    """What a material model is: a solid (``strength``), a pressure from the volumetric strain
    (``volumetric``), a granular material that loses contact (``granular``), one that needs a
    loading curve, the history variables a particle carries, and whether it yields."""

    name: str
    strength: bool
    volumetric: bool
    granular: bool
    loading_curve: bool
    n_history: int
    plastic: bool


@lru_cache(maxsize=1)
def material_traits() -> dict:
    """``{model name: MaterialTraits}`` for every model of the compiled solver."""
    api = load_api()
    count = int(api.api_material_traits(0)[1])
    found = {}
    for index in range(1, count + 1):
        name, _, strength, volumetric, granular, curve, history, plastic = api.api_material_traits(index)
        name = _text(name).strip()
        found[name] = MaterialTraits(name, bool(strength), bool(volumetric), bool(granular), bool(curve),
                                     int(history), bool(plastic))
    return found


def models_where(**wanted) -> tuple:
    """Names of the models whose traits have the given values, e.g.
    ``models_where(strength=True, granular=False)``."""
    return tuple(name for name, traits in material_traits().items()
                 if all(getattr(traits, key) == value for key, value in wanted.items()))
