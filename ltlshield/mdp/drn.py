"""Storm's explicit DRN format for an MDP or a product (so users can check our numbers).

The MDP: one DRN state per MDP state (in order), labelled ``init`` and its propositions; one
choice per known action, named after the action; under each ``state`` line a ``//[name]``
comment (where Storm writes a state's valuation) keeps the state's name for
``mdp/storm_models.py``. Unknown (s, a) rows are left out; a state
without any known action gets a self-loop choice named ``__unknown`` and the label
``unknown``. The product (``product_to_drn``): states 0..n-1 are the product states and n is
an absorbing state labelled ``bad``; every action of every product state is a choice, and a
violating or unknown one leads to ``bad`` -- so V_H = 1 - Pmin=? [F<=H+1 "bad"] state by state.
Label names are sanitized to Storm's identifier syntax (other characters become ``_``); a
proposition whose label would clash with another or with ``init``/``bad``/``unknown`` gets a
numbered suffix, which a header comment names.
"""

from __future__ import annotations

import re
from collections.abc import Iterable

import numpy as np

from ltlshield.mdp.model import MDP

_BAD_CHARS = re.compile(r"[^A-Za-z0-9_]")


def drn_label(name: str) -> str:
    """A DRN-safe label for a proposition name (``_`` for other characters, no leading digit)."""
    clean = _BAD_CHARS.sub("_", name)
    return clean if clean and not clean[0].isdigit() else f"_{clean}"


def label_names(props: Iterable[str], reserved: Iterable[str]) -> dict[str, str]:
    """A distinct DRN label per proposition, none equal to a ``reserved`` one (``init``,
    ``bad``, ``unknown``: a user proposition called ``bad`` must not turn its states into the
    absorbing violation state's label). Clashes get a ``_1``, ``_2``, ... suffix."""
    # Names that are already identifiers keep them first; then the sanitized ones, sorted.
    unique = sorted(set(props), key=lambda p: (drn_label(p) != p, p))
    natural = {drn_label(p) for p in unique}
    taken = set(reserved)
    names: dict[str, str] = {}
    pending: list[tuple[str, str]] = []
    for prop in unique:
        base = drn_label(prop)
        if base in taken:
            pending.append((prop, base))
        else:
            names[prop] = base
            taken.add(base)
    for prop, base in pending:
        k = 1
        while f"{base}_{k}" in taken or f"{base}_{k}" in natural:
            k += 1
        names[prop] = f"{base}_{k}"
        taken.add(names[prop])
    return names


def label_strings(mdp: MDP, reserved: Iterable[str]) -> tuple[list[str], list[str]]:
    """Per label set, its DRN labels joined by spaces; and comments naming renamed labels."""
    props = [p for ls in mdp.label_sets for p in ls]
    names = label_names(props, reserved)
    renamed = [f"label {names[p]} is the proposition {p!r}" for p in sorted(names) if names[p] != p]
    labels = [" ".join(sorted(names[p] for p in ls)) for ls in mdp.label_sets]
    return labels, renamed


_LINE_BREAKS = re.compile("[\r\n\v\f\x1c-\x1e\x85\u2028\u2029]")


def comment_text(text: str) -> str:
    """``text`` safe inside a ``//`` comment line: every line break becomes a space (a state
    name or formula with a newline would otherwise end the comment and inject DRN lines)."""
    return _LINE_BREAKS.sub(" ", text)


def drn_header(n_states: int, n_choices: int, comments: list[str]) -> list[str]:
    return [
        *(f"// {comment_text(c)}" for c in comments),
        "@type: MDP",
        "@value_type: double",
        "@parameters",
        "",
        "@reward_models",
        "",
        "@nr_states",
        str(n_states),
        "@nr_choices",
        str(n_choices),
        "@model",
    ]


def drn_entries(succ: np.ndarray, prob: np.ndarray) -> list[str]:
    return [f"\t\t{j} : {p!r}" for j, p in zip(succ.tolist(), prob.tolist(), strict=True)]


def mdp_to_drn(mdp: MDP) -> str:
    """The MDP in Storm's explicit DRN format (unknown rows left out; see the module docstring).

    Examples
    --------
    >>> from ltlshield.mdp.estimate import mdp_from_transitions
    >>> mdp = mdp_from_transitions(["s", "t"], ["go"], "s", {"t": ["goal"]},
    ...                            [("s", "go", "t", 0.5), ("s", "go", "s", 0.5)])
    >>> print(mdp_to_drn(mdp).split("@model")[1].strip())
    state 0 init
    //[s]
        action go
            0 : 0.5
            1 : 0.5
    state 1 goal unknown
    //[t]
        action __unknown
            1 : 1
    """
    n_a = mdp.n_actions
    known = mdp.known.reshape(mdp.n_states, n_a)
    none_known = np.logical_not(np.any(known, axis=1))
    labels, renamed = label_strings(mdp, ("init", "unknown"))
    entries = drn_entries(mdp.succ, mdp.prob)
    actions = [drn_label(a) for a in mdp.actions]
    comments = ["Exported by ltlshield", *renamed]
    out = drn_header(mdp.n_states, int(known.sum() + none_known.sum()), comments)
    ptr = mdp.row_ptr.tolist()
    label_of = mdp.label_of.tolist()
    for s in range(mdp.n_states):
        tags = ["init"] if s == mdp.initial else []
        if labels[label_of[s]]:
            tags.append(labels[label_of[s]])
        if none_known[s]:
            tags.append("unknown")
        out.append(f"state {s} {' '.join(tags)}".rstrip())
        out.append(f"//[{' '.join(mdp.states[s].split())}]")  # the name, as Storm's valuations
        if none_known[s]:
            out += ["\taction __unknown", f"\t\t{s} : 1"]
            continue
        for a in np.flatnonzero(known[s]).tolist():
            r = s * n_a + a
            out.append(f"\taction {actions[a]}")
            out += entries[ptr[r] : ptr[r + 1]]
    return "\n".join(out) + "\n"
