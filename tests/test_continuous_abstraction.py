"""Discretizer, product abstraction and geometry labels (envs/discretize.py, envs/regions.py)."""

from __future__ import annotations

import numpy as np
import pytest

from ltlshield.envs.discretize import OUTSIDE, GridDiscretizer, ProductAbstraction
from ltlshield.envs.regions import BoxRegion, PolygonRegion, RegionLabels, combine_labels


def test_cells_names_bounds_and_clipping() -> None:
    d = GridDiscretizer(low=(0.0, -1.0), high=(4.0, 1.0), cells=(4, 2))
    assert d.n_cells == 8
    assert d.names()[:5] == ("0,0", "1,0", "2,0", "3,0", "0,1")  # x varies fastest
    assert d.name([0.0, -1.0]) == "0,0"
    assert d.name([3.999, 0.999]) == "3,1"
    assert d.name([4.0, 1.0]) == "3,1"  # the upper bound belongs to the last cell
    assert d.name([-10.0, 50.0]) == "0,1"  # clipped to the border cells
    lo, hi = d.bounds("2,1")
    assert lo.tolist() == [2.0, 0.0] and hi.tolist() == [3.0, 1.0]
    assert d.centre((2, 1)).tolist() == [2.5, 0.5]
    assert d(np.array([1.5, -0.5]), {}) == "1,0"  # usable as a state_fn


def test_chosen_dimensions_and_outside() -> None:
    d = GridDiscretizer(
        low=(-2.4, -0.2), high=(2.4, 0.2), cells=(3, 2), dims=(0, 2), out_of_bounds="outside"
    )
    obs = np.array([0.0, 99.0, 0.1, -99.0])  # dims 1 and 3 are ignored
    assert d.name(obs) == "1,1"
    assert d.name([2.5, 0.0, 0.0, 0.0]) == OUTSIDE
    assert d.names()[-1] == OUTSIDE and len(d.names()) == 7


@pytest.mark.parametrize(
    "kw",
    [
        {"low": (0.0,), "high": (0.0,), "cells": (2,)},
        {"low": (0.0,), "high": (float("inf"),), "cells": (2,)},
        {"low": (0.0,), "high": (1.0,), "cells": (0,)},
        {"low": (0.0, 0.0), "high": (1.0,), "cells": (2,)},
        {"low": (0.0, 0.0), "high": (1.0, 1.0), "cells": (2, 2), "dims": (1, 1)},
        {"low": (0.0,), "high": (1.0,), "cells": (2,), "out_of_bounds": "wrap"},
    ],
)
def test_bad_discretizers_are_refused(kw: dict) -> None:
    with pytest.raises(ValueError, match="GridDiscretizer"):
        GridDiscretizer(**kw)


def test_bad_observations() -> None:
    d = GridDiscretizer(low=(0.0,), high=(1.0,), cells=(2,), dims=(3,))
    with pytest.raises(ValueError, match="dimension 3 chosen"):
        d.name([0.1, 0.2])
    with pytest.raises(ValueError, match="non-finite"):
        d.name([0, 0, 0, float("nan")])


def test_product_with_discrete_parts() -> None:
    pos = GridDiscretizer(low=(0.0, 0.0), high=(2.0, 2.0), cells=(2, 2))
    dict_ab = ProductAbstraction((("goal", None), ("position", pos)))
    assert dict_ab({"position": np.array([1.5, 0.2]), "goal": np.int64(2)}, {}) == "2|1,0"
    tuple_ab = ProductAbstraction(((0, pos), (1, None)))
    assert tuple_ab.name((np.array([0.1, 1.9]), 0)) == "0,1|0"
    assert tuple_ab.split("0,1|0") == ("0,1", "0")
    with pytest.raises(TypeError):
        ProductAbstraction((("x", "not a discretizer"),))  # type: ignore[arg-type]


def test_intersect_is_conservative_centre_is_not() -> None:
    d = GridDiscretizer(low=(0.0, 0.0), high=(4.0, 4.0), cells=(4, 4))
    box = BoxRegion((0.5, 0.5), (1.2, 1.2))
    inter = RegionLabels(d, {"hot": box})
    centre = RegionLabels(d, {"hot": box}, rule="centre")
    hot_i = {c for c in d.names() if "hot" in inter(c)}
    hot_c = {c for c in d.names() if "hot" in centre(c)}
    assert hot_i == {"0,0", "1,0", "0,1", "1,1"}
    assert hot_c == {"0,0"}
    assert hot_c <= hot_i
    # every point of the region lies in an intersect-labelled cell
    rng = np.random.default_rng(0)
    for p in rng.uniform(0.5, 1.2, size=(200, 2)):
        assert d.name(p) in hot_i


def test_touching_is_not_intersecting_and_aligned_rules_agree() -> None:
    d = GridDiscretizer(low=(0.0, 0.0), high=(3.0, 3.0), cells=(3, 3))
    box = BoxRegion((1.0, 1.0), (2.0, 2.0))  # exactly cell 1,1
    for rule in ("intersect", "centre"):
        lab = RegionLabels(d, {"wall": box}, rule=rule)  # type: ignore[arg-type]
        assert {c for c in d.names() if lab(c)} - {OUTSIDE} == {"1,1"}
    assert RegionLabels(d, {"wall": box}).as_dict() == {"1,1": ["wall"]}  # clipped: no outside
    d_out = GridDiscretizer(low=(0.0, 0.0), high=(3.0, 3.0), cells=(3, 3), out_of_bounds="outside")
    assert RegionLabels(d_out, {"wall": box}).as_dict() == {"1,1": ["wall"], OUTSIDE: ["outside"]}


def test_polygons_convex_and_not() -> None:
    d = GridDiscretizer(low=(0.0, 0.0), high=(4.0, 4.0), cells=(4, 4))
    tri = PolygonRegion(((0.0, 0.0), (4.0, 0.0), (0.0, 4.0)))  # below the anti-diagonal
    lab = RegionLabels(d, {"tri": tri})
    hit = {c for c in d.names() if "tri" in lab(c)}
    # cells strictly above the diagonal x + y = 4 are not touched; those crossing it are
    assert "3,3" not in hit and "2,2" not in hit and "1,2" in hit and "3,0" in hit
    assert len(hit) == 10  # 6 cells fully inside + the 4 the diagonal cuts
    # an L shape (non-convex): the notch cell is free
    ell = PolygonRegion(((0, 0), (2, 0), (2, 1), (1, 1), (1, 2), (0, 2)))
    lab2 = RegionLabels(d, {"l": ell})
    assert {c for c in d.names() if "l" in lab2(c)} == {"0,0", "1,0", "0,1"}
    assert ell.contains(np.array([0.5, 1.5])) and not ell.contains(np.array([1.5, 1.5]))


def test_region_errors_and_combination() -> None:
    d1 = GridDiscretizer(low=(0.0,), high=(1.0,), cells=(2,))
    with pytest.raises(ValueError, match="2-D"):
        RegionLabels(d1, {"p": PolygonRegion(((0, 0), (1, 0), (0, 1)))})
    with pytest.raises(ValueError, match="2-D box on a 1-D"):
        RegionLabels(d1, {"p": BoxRegion((0, 0), (1, 1))})
    with pytest.raises(ValueError, match="zero area"):
        PolygonRegion(((0, 0), (1, 1), (2, 2)))
    with pytest.raises(ValueError, match="rule"):
        RegionLabels(d1, {}, rule="touch")  # type: ignore[arg-type]
    lab = RegionLabels(d1, {"left": BoxRegion((0.0,), (0.3,))})
    both = combine_labels(lab, lambda s: {"any"})
    assert both("0") == {"left", "any"} and both("1") == {"any"}
    with pytest.raises(ValueError, match="no cell"):
        lab("7")
