"""The product as a Storm model (optional, needs ``stormpy``): for cross-checks and benchmarks.

Storm's view of DESIGN.md's product: one extra absorbing state ``bad`` (index n, labelled
"bad"); a violating or unknown product row leads to it with probability 1. Every product
state keeps all its actions as choices, so V_H = 1 - Pmin=? [F<=H+1 "bad"] state by state.
The same model is written in Storm's explicit DRN format by ``product_to_drn`` (states 0..n-1
are the product states, n is ``bad``; no stormpy needed).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ltlshield.mdp.drn import drn_entries, drn_header, drn_label, label_strings
from ltlshield.product import ProductMDP


def storm_arrays(product: ProductMDP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """COO (rows, cols, values) of the product plus ``bad``, sorted by row then column."""
    n, n_a = product.n_states, product.n_actions
    n_rows = n * n_a
    length = np.diff(product.row_ptr)
    dead = length == 0
    rows_live = np.repeat(np.arange(n_rows, dtype=np.int64), length)
    rows = np.concatenate([rows_live, np.flatnonzero(dead), [n_rows]])
    cols = np.concatenate(
        [product.succ.astype(np.int64), np.full(int(dead.sum()) + 1, n, dtype=np.int64)]
    )
    vals = np.concatenate([product.prob, np.ones(int(dead.sum()) + 1)])
    order = np.lexsort((cols, rows))
    return rows[order], cols[order], vals[order]


def to_storm(product: ProductMDP) -> Any:
    """A ``stormpy`` sparse MDP of the product with the absorbing, labelled ``bad`` state."""
    import stormpy

    n, n_a = product.n_states, product.n_actions
    rows, cols, vals = storm_arrays(product)
    builder_cls = stormpy.datastructures.SparseMatrixBuilder.instantiations[(float,)]
    builder = builder_cls(
        rows=n * n_a + 1, columns=n + 1, entries=len(vals),
        force_dimensions=True, has_custom_row_grouping=True, row_groups=n + 1,
    )  # fmt: skip
    groups = np.concatenate([np.arange(n, dtype=np.int64) * n_a, [n * n_a]])
    builder.add_next_values(rows, cols, vals, groups)
    matrix = builder.build()
    labeling = stormpy.models.StateLabeling(n + 1)
    labeling.add_label("bad")
    labeling.add_label_to_state("bad", n)
    labeling.add_label("init")
    for p in np.asarray(product.initial_states).tolist():
        labeling.add_label_to_state("init", int(p))
    components_cls = stormpy.models.SparseModelComponents.instantiations[(float,)]
    components = components_cls(transition_matrix=matrix, state_labeling=labeling)
    mdp_cls = stormpy.models.SparseMdp.instantiations[(float,)]
    return mdp_cls(components)


def storm_environment(precision: float = 1e-12) -> Any:
    """A sound Storm environment with the given (absolute) precision."""
    import stormpy

    env = stormpy.environments.sound()
    minmax = env.solver().min_max()
    minmax.precision = stormpy.Rational(precision)
    minmax.relative_termination_criterion = False
    return env


def storm_values(model: Any, horizon: int | None, environment: Any = None) -> np.ndarray:
    """1 - Pmin=? [F<=H+1 "bad"] (or unbounded) for all states of a ``to_storm`` model."""
    import stormpy

    bound = "" if horizon is None else f"<={horizon + 1}"
    prop = stormpy.parse_properties(f'Pmin=? [F{bound} "bad"]')[0]
    kwargs = {} if environment is None else {"environment": environment}
    result = stormpy.model_checking(model, prop, only_initial_states=False, **kwargs)
    return 1.0 - np.asarray(result.get_value_vector(), dtype=np.float64)[:-1]


def storm_almost_sure(model: Any) -> np.ndarray:
    """Storm's prob0 set of Pmin=? [F "bad"] (the almost-sure-safe region), without ``bad``."""
    import stormpy

    prop = stormpy.parse_properties('Pmin=? [F "bad"]')[0]
    prob0, _ = stormpy.analysis.compute_prob01_states(model, prop)
    n = model.nr_states
    return np.array([prob0.get(i) for i in range(n - 1)], dtype=bool)


def product_to_drn(product: ProductMDP) -> str:
    """The product plus an absorbing ``bad`` state in DRN; header comments map states to (s, q).

    Checked against Storm in the tests: ``V_H = 1 - Pmin=? [F<=H+1 "bad"]`` state by state.

    Examples
    --------
    >>> from ltlshield.automata.translate import translate
    >>> from ltlshield.mdp.estimate import mdp_from_transitions
    >>> from ltlshield.product import build_product
    >>> mdp = mdp_from_transitions(["s", "t"], ["go"], "s", {"t": ["bad"]}, [("s", "go", "t", 1.0)])
    >>> text = product_to_drn(build_product(translate("G !bad"), mdp))
    >>> text.split("@model")[1].split()[:8]
    ['state', '0', 'init', 'action', 'go', '1', ':', '1.0']
    """
    n, n_a = product.n_states, product.n_actions
    mdp = product.mdp
    labels, renamed = label_strings(mdp, ("init", "bad"))
    actions = [drn_label(a) for a in mdp.actions]
    entries = drn_entries(product.succ, product.prob)
    initial = set(np.asarray(product.initial_states).tolist())
    s_of, q_of = product.s_of.tolist(), product.q_of.tolist()
    comments = [
        "Exported by ltlshield: product of the MDP with the monitor of",
        f"  {product.automaton.formula or '(unnamed specification)'}",
        f"state i < {n} is (MDP state s, monitor state q) as listed; {n} is the absorbing 'bad'",
        *renamed,
        *(
            f"  {p}: s={mdp.states[s]} q={q}"
            for p, (s, q) in enumerate(zip(s_of, q_of, strict=True))
        ),
    ]
    out = drn_header(n + 1, n * n_a + 1, comments)
    ptr = product.row_ptr.tolist()
    label_of = mdp.label_of.tolist()
    for p in range(n):
        tags = ["init"] if p in initial else []
        if labels[label_of[s_of[p]]]:
            tags.append(labels[label_of[s_of[p]]])
        out.append(f"state {p} {' '.join(tags)}".rstrip())
        for a in range(n_a):
            r = p * n_a + a
            out.append(f"\taction {actions[a]}")
            if ptr[r] == ptr[r + 1]:
                out.append(f"\t\t{n} : 1")
            else:
                out += entries[ptr[r] : ptr[r + 1]]
    out += [f"state {n} bad", "\taction __bad", f"\t\t{n} : 1"]
    return "\n".join(out) + "\n"
