"""The block-filled product construction against the original chunked one (kept verbatim in
``tests/product_reference.py``): identical arrays, dtypes and order on random MDPs and automata,
with and without restarts, several start states, both key indexes, both row gathers (scipy's
compiled one and numpy's), the compiled whole search (``_kernels.product_rows``, when built),
and a growth of the preallocated buffers."""

from __future__ import annotations

import numpy as np
import pytest
from product_reference import reference_product
from test_product_build import action_monitor, bomb_monitor

from ltlshield import product as product_module
from ltlshield.automata.safety import SafetyAutomaton
from ltlshield.automata.translate import translate
from ltlshield.mdp.generate import grid_mdp, pit_grid_mdp, random_mdp
from ltlshield.mdp.model import MDP
from ltlshield.product import ProductMDP
from ltlshield.product import build_product as numpy_build
from ltlshield.solve import native

FIELDS = (
    "s_of", "q_of", "initial_states", "next_q", "known", "row_ptr", "succ", "prob",
    "sorted_keys", "sorted_index",
)  # fmt: skip


def assert_identical(new: ProductMDP, old: ProductMDP) -> None:
    assert new.initial == old.initial
    for field in FIELDS:
        a, b = getattr(new, field), getattr(old, field)
        assert a.dtype == b.dtype, field
        np.testing.assert_array_equal(a, b, err_msg=field)


def automata() -> list[SafetyAutomaton]:
    return [
        bomb_monitor(),
        action_monitor(),
        translate("G !p"),
        translate("G (p -> X r) & G !(r & X r & X X r)"),
        translate("G (a0 -> X (!a0 & !p))"),
    ]


KERNEL: dict[str, object] = {"module": None}  # what build_product gets ("compiled" param)


def build_product(*args: object, **kwargs: object) -> ProductMDP:
    return numpy_build(*args, kernel=KERNEL["module"], **kwargs)  # type: ignore[arg-type]


@pytest.fixture(params=["scipy-gather", "numpy-gather", "compiled"])
def gather(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """Every way of building the rows: scipy's compiled row gather, numpy positions (both by
    numpy frontiers), and the whole search by the compiled ``product_rows``."""
    if request.param == "compiled" and native.kernels() is None:
        pytest.skip("compiled kernels not built")
    monkeypatch.setattr(product_module, "USE_SCIPY_GATHER", request.param == "scipy-gather")
    monkeypatch.setattr(product_module, "SCIPY_GATHER_MIN_TRANSITIONS", 0)
    monkeypatch.setitem(KERNEL, "module", native.kernels() if request.param == "compiled" else None)
    return str(request.param)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("restarts", [False, True])
def test_same_arrays_as_the_original_construction(seed: int, restarts: bool, gather: str) -> None:
    mdp = random_mdp(60 + 7 * seed, 2 + seed % 3, seed=seed, unknown=0.15, label_density=0.35)
    starts = [0] if seed % 2 else [0, 9, 3, 9]
    for aut in automata():
        new = build_product(aut, mdp, initial_states=starts, restarts=restarts)
        old = reference_product(aut, mdp, initial_states=starts, restarts=restarts)
        assert_identical(new, old)


@pytest.mark.parametrize("restarts", [False, True])
def test_same_arrays_with_the_sparse_key_index(
    monkeypatch: pytest.MonkeyPatch, restarts: bool
) -> None:
    mdp = random_mdp(80, 3, seed=4, unknown=0.1, label_density=0.4)
    old = reference_product(action_monitor(), mdp, initial_states=[0, 4], restarts=restarts)
    monkeypatch.setattr(product_module.KeyIndex, "DENSE_LIMIT", 0)
    new = build_product(action_monitor(), mdp, initial_states=[0, 4], restarts=restarts)
    assert_identical(new, old)


def test_buffers_grow_past_their_first_reservation(gather: str) -> None:
    # a 6-state counter monitor reaches ~6 automaton states per MDP state: the product is far
    # larger than the 1.5x of the MDP reserved up front, so every buffer grows several times
    mdp: MDP = random_mdp(200, 2, seed=2, label_density=0.5, props=("p",))
    aut = translate("G !(p & X p & X X p & X X X p & X X X X p & X X X X X p)")
    new = build_product(aut, mdp, restarts=True)
    assert new.n_transitions > 3 * mdp.n_transitions // 2
    assert_identical(new, reference_product(aut, mdp, restarts=True))


@pytest.mark.parametrize("make", [grid_mdp, pit_grid_mdp])
def test_same_arrays_on_the_benchmark_grids(make: object, gather: str) -> None:
    mdp = make(30, 30, seed=1)  # type: ignore[operator]
    aut = bomb_monitor("hazard")
    for restarts in (False, True):
        new = build_product(aut, mdp, restarts=restarts)
        assert_identical(new, reference_product(aut, mdp, restarts=restarts))
