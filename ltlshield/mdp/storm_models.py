"""Known models from PRISM, DRN and Storm's explicit ``.tra``/``.lab`` files, read by stormpy.

A known model is used as it is (no estimation, no prior): its probabilities become the MDP's
rows. The mapping (docs/solver.md, "Known models"):

* **states** -- Storm's state indices, in order. A PRISM model names them by their variable
  valuation (``x=1 & y=2``); a DRN file by the ``//[...]`` comment that Storm and ltlshield
  write under each ``state`` line; otherwise by the index (``"0"``, ``"1"``, ...).
* **actions** -- the choice labels (PRISM's ``[a]`` command labels). Every choice must carry
  exactly one label, distinct within its state (one row per (state, action)); an action a
  state lacks is an unavailable row, which the product treats like a violation, so the
  shield never allows it. ``choice_names="index"`` instead names the i-th choice of every
  state ``c0``, ``c1``, ... (for models whose commands are unlabelled, like coin or
  two_dice). A deadlock state (Storm's ``deadlock`` label: Storm closed it with one unlabelled
  self-loop) keeps its self-loop under every action.
* **labels** -- the state labels, minus ``init`` (it marks the initial state, which must be
  unique). They are the spec's state propositions; the choice labels are its actions.
* **model types** -- an MDP as it is; a DTMC is an MDP with one action, ``step`` (nothing to
  choose: the shield reports the probability of staying safe). Other types (CTMC, MA, POMDP,
  SMG, parametric or interval models) are refused.

stormpy is imported lazily: without it, the error says ``pip install 'ltlshield[storm]'``.
Storm's own log lines on stderr are captured and folded into the one-line error message.
"""

from __future__ import annotations

import ast
import os
import re
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ltlshield.errors import ModelError, UserError
from ltlshield.mdp.csr import row_pointer
from ltlshield.mdp.model import MDP

PRISM_SUFFIXES = (".prism", ".nm", ".pm", ".sm", ".ma", ".smg")
DRN_SUFFIXES = (".drn",)
EXPLICIT_SUFFIXES = (".tra",)
MODEL_SUFFIXES = PRISM_SUFFIXES + DRN_SUFFIXES + EXPLICIT_SUFFIXES
DTMC_ACTION = "step"
INSTALL_HINT = "pip install 'ltlshield[storm]'"

_CONST = re.compile(r"^\s*([A-Za-z_][A-Za-z0-9_]*)\s*=\s*(\S.*?)\s*$")
_AT = re.compile(r"\bat (\d+):(\d+):?\s*")
_LINE = re.compile(r"^Error in (.+?), line (\d+):\s*")
_RENAME = re.compile(r"^// label (\S+) is the proposition ('.*'|\".*\")$")
_EXCEPTION = re.compile(r"^\s*(?:[A-Za-z]+Exception|StormError):\s*")


def model_kind(path: str | os.PathLike[str]) -> str:
    """``prism``, ``drn`` or ``explicit`` from the file name (UserError for other suffixes)."""
    suffix = Path(path).suffix.lower()
    if suffix in PRISM_SUFFIXES:
        return "prism"
    if suffix in DRN_SUFFIXES:
        return "drn"
    if suffix in EXPLICIT_SUFFIXES:
        return "explicit"
    raise UserError(
        f"{os.fspath(path)}: unknown model format {suffix or '(no suffix)'!r}; expected "
        f"PRISM ({', '.join(PRISM_SUFFIXES)}), DRN (.drn) or Storm's explicit .tra (with .lab)"
    )


def parse_constants(text: str | None) -> dict[str, str]:
    """``N=5,p=0.3`` as ``{"N": "5", "p": "0.3"}`` (UserError on a malformed item)."""
    out: dict[str, str] = {}
    if text is None or not text.strip():
        return out
    for i, item in enumerate(text.split(",")):
        match = _CONST.match(item)
        if match is None:
            raise UserError(f"--const: item {i + 1} {item.strip()!r}: expected NAME=VALUE")
        name, value = match.groups()
        if name in out:
            raise UserError(f"--const: constant {name!r} given twice")
        out[name] = value
    return out


def _stormpy() -> Any:
    try:
        import stormpy
    except ImportError:
        raise ModelError(
            f"reading PRISM, DRN or explicit models needs stormpy: {INSTALL_HINT}"
        ) from None
    return stormpy


@contextmanager
def _captured_output() -> Iterator[list[str]]:
    """Redirect file descriptors 1 and 2 (Storm's C++ log writes to both) into a buffer
    while the block runs, so that a failure is reported as one line and not as Storm's log."""
    import sys

    lines: list[str] = []
    for stream in (sys.stdout, sys.stderr):
        stream.flush()
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        saved = [os.dup(1), os.dup(2)]
        os.dup2(tmp.fileno(), 1)
        os.dup2(tmp.fileno(), 2)
        try:
            yield lines
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            for fd in saved:
                os.close(fd)
            tmp.seek(0)
            lines.extend(tmp.read().decode("utf-8", "replace").splitlines())


def storm_message(path: str, err: BaseException) -> str:
    """Storm's exception text as one line, with ``file:line:col`` in front when it has one."""
    text = str(err).strip()
    first = _EXCEPTION.sub("", text.splitlines()[0] if text else type(err).__name__)
    at = _AT.search(first)
    if at is not None:
        rest = (first[: at.start()] + first[at.end() :]).strip().rstrip(",")
        rest = re.sub(r"^Parsing error\s*", "", rest).strip(" ,:")
        rest = re.sub(r",?\s*here:?$", "", rest).strip()
        return f"{path}:{at.group(1)}:{at.group(2)}: syntax error: {rest}"
    line = _LINE.match(first)
    if line is not None:
        return f"{path}:{line.group(2)}: {first[line.end() :]}"
    return f"{path}: {first}"


def _call(path: str, fn: Any, *args: Any, **kwargs: Any) -> Any:
    """Run a stormpy call quietly; its exceptions become one-line ModelErrors."""
    with _captured_output():
        try:
            return fn(*args, **kwargs)
        except Exception as err:  # Storm raises RuntimeError and StormError subclasses
            raise ModelError(storm_message(path, err)) from None


def _prism_program(stormpy: Any, path: str, constants: Mapping[str, object]) -> Any:
    """The parsed PRISM program with ``constants`` defined (refusing unknown or missing ones)."""
    program = _call(path, stormpy.parse_prism_program, path)
    kind = str(program.model_type).split(".")[-1]
    if kind not in ("MDP", "DTMC"):
        raise ModelError(f"{path}: a {kind} model; ltlshield reads MDPs (and DTMCs as MDPs)")
    undefined = [c.name for c in program.constants if not c.defined]
    defined = {c.name for c in program.constants if c.defined}
    for name in constants:
        if name in defined:
            raise ModelError(f"{path}: constant {name!r} is already defined in the model")
        if name not in undefined:
            have = f"undefined constants: {', '.join(undefined)}" if undefined else "none undefined"
            raise ModelError(f"{path}: the model has no constant {name!r} ({have})")
    missing = [n for n in undefined if n not in constants]
    if missing:
        hint = ",".join(f"{n}=..." for n in missing)
        raise ModelError(f"{path}: undefined constant(s) {', '.join(missing)}; give --const {hint}")
    if constants:
        spec = ",".join(f"{k}={v}" for k, v in constants.items())
        program, _ = _call(path, stormpy.instantiate_constants, program, spec)
    return program


def _build(stormpy: Any, path: str, kind: str, constants: Mapping[str, object]) -> Any:
    """The sparse Storm model of a PRISM, DRN or explicit file."""
    if not os.path.isfile(path):
        raise ModelError(f"{path}: no such model file")
    if kind != "prism" and constants:
        raise ModelError(f"{path}: --const applies to PRISM models only (this is {kind})")
    if kind == "prism":
        program = _prism_program(stormpy, path, constants)
        options = stormpy.BuilderOptions()
        options.set_build_all_labels()
        options.set_build_choice_labels()
        options.set_build_state_valuations()
        options.set_build_choice_origins()
        return _call(path, stormpy.build_model, program, options=options)
    if kind == "drn":
        options = stormpy.io.DirectEncodingParserOptions()
        options.build_choice_labeling = True
        return _call(path, stormpy.build_model_from_drn, path, options=options)
    lab = Path(path).with_suffix(".lab")
    if not lab.is_file():
        raise ModelError(f"{path}: the explicit format needs the state labels in {lab}")
    choicelab = Path(path).with_suffix(".choicelab")
    extra = {"choice_labeling": str(choicelab)} if choicelab.is_file() else {}
    return _call(path, stormpy.build_model_from_explicit, path, str(lab), **extra)


def _check_type(stormpy: Any, path: str, model: Any) -> bool:
    """True for a DTMC, False for an MDP; ModelError for any other model type."""
    mt = stormpy.models.ModelType
    if model.model_type == mt.MDP:
        is_dtmc = False
    elif model.model_type == mt.DTMC:
        is_dtmc = True
    else:
        kind = str(model.model_type).split(".")[-1]
        raise ModelError(f"{path}: a {kind} model; ltlshield reads MDPs (and DTMCs as MDPs)")
    if model.supports_parameters or model.has_parameters or model.supports_uncertainty:
        raise ModelError(f"{path}: parametric or interval models are not supported")
    return is_dtmc


def _coo(model: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(choice row, column, value) of every matrix entry (one pass over the entries)."""
    matrix = model.transition_matrix
    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    for r in range(matrix.nr_rows):
        for entry in matrix.get_row(r):
            rows.append(r)
            cols.append(entry.column)
            vals.append(entry.value)
    return (
        np.asarray(rows, dtype=np.int64),
        np.asarray(cols, dtype=np.int64),
        np.asarray(vals, dtype=np.float64),
    )


def _drn_comments(path: str, n: int) -> tuple[tuple[str, ...] | None, dict[str, str]]:
    """From a DRN file's comments: the state names (the ``//[name]`` line under every
    ``state`` line, if all states have a distinct one) and the label renames that ltlshield's
    export lists (``// label on_bomb is the proposition 'on-bomb'``)."""
    names: list[str] = []
    renames: dict[str, str] = {}
    expect, complete = False, True
    with open(path, encoding="utf-8", errors="replace") as handle:
        for line in handle:
            stripped = line.strip()
            if expect:
                expect = False
                if stripped.startswith("//[") and stripped.endswith("]"):
                    names.append(" ".join(stripped[3:-1].split()))
                    continue
                complete = False
            if stripped.startswith("state "):
                expect = True
            elif not names:
                rename = _RENAME.match(stripped)
                if rename is not None:
                    renames[rename.group(1)] = ast.literal_eval(rename.group(2))
    ok = complete and not expect and len(names) == n and len(set(names)) == n
    return (tuple(names) if ok else None), renames


def _state_names(model: Any, kind: str, from_drn: tuple[str, ...] | None) -> tuple[str, ...]:
    n = model.nr_states
    if kind == "prism" and model.has_state_valuations():
        sv = model.state_valuations
        names = tuple(" ".join(sv.to_string(s).strip("[]").split()) for s in range(n))
        if len(set(names)) == n:
            return names
    if from_drn is not None:
        return from_drn
    return tuple(str(s) for s in range(n))


def _choice_actions(
    model: Any,
    path: str,
    names: tuple[str, ...],
    choice_names: str,
    is_dtmc: bool,
    deadlock: np.ndarray,
) -> list[str | None]:
    """The action name of every choice (None: a deadlock self-loop, valid for every action)."""
    n_choices = model.nr_choices
    if is_dtmc:
        return [DTMC_ACTION] * model.nr_states
    ptr = _choice_ptr(model)
    state_of = np.repeat(np.arange(model.nr_states), np.diff(ptr))
    if choice_names == "index":
        return [f"c{c - int(ptr[s])}" for c, s in enumerate(state_of.tolist())]
    labels: list[list[str]] = [[] for _ in range(n_choices)]
    if model.has_choice_labeling():
        cl = model.choice_labeling
        for label in sorted(cl.get_labels()):
            for c in cl.get_choices(label):
                labels[int(c)].append(label)
    out: list[str | None] = []
    for c, labs in enumerate(labels):
        s = int(state_of[c])
        if len(labs) == 1 and labs[0] != "__unknown":
            out.append(labs[0])
        elif labs == ["__unknown"] or (not labs and deadlock[s] and ptr[s + 1] - ptr[s] == 1):
            out.append(None if not labs else "__unknown")
        elif not labs:
            raise ModelError(
                f"{path}: state {names[s]!r} has a choice without an action label"
                f"{_origin(model, c)}; label every command, or use --choice-names index"
            )
        else:
            raise ModelError(
                f"{path}: a choice of state {names[s]!r} has several action labels "
                f"({', '.join(labs)}); ltlshield needs one action per choice"
            )
    return out


def _choice_ptr(model: Any) -> np.ndarray:
    """int64[n_states + 1]: the first choice (matrix row) of every state of an MDP."""
    return np.asarray(list(model.nondeterministic_choice_indices), dtype=np.int64)


def _origin(model: Any, choice: int) -> str:
    """`` (module: [] guard -> ...)`` for a PRISM choice, else empty."""
    if not model.has_choice_origins():
        return ""
    info = " ".join(str(model.choice_origins.get_choice_info(choice)).split())
    return f" {info}" if info else ""


def _order(found: Sequence[str], actions: Sequence[str] | None, path: str) -> tuple[str, ...]:
    """The action order: ``actions`` (the spec's declaration) when given, else first seen."""
    seen = tuple(dict.fromkeys(found))
    if actions is None:
        return seen
    extra = [a for a in seen if a not in actions]
    if extra:
        raise ModelError(
            f"{path}: the model's action(s) {', '.join(extra)} are not declared in the spec "
            f"(declared: {', '.join(actions)})"
        )
    return tuple(actions)


def _labels(
    model: Any, n: int, renames: Mapping[str, str], no_data: np.ndarray
) -> tuple[tuple[frozenset[str], ...], np.ndarray, list[int]]:
    """(label sets, label_of, initial states) from Storm's state labelling. ``renames`` maps
    DRN labels back to propositions; the ``unknown`` label of a state with no data (ltlshield's
    ``__unknown`` self-loop, ``no_data``) is dropped, since that state is unknown again."""
    props: list[set[str]] = [set() for _ in range(n)]
    initial: list[int] = []
    for label in sorted(model.labeling.get_labels()):
        states = [int(s) for s in model.labeling.get_states(label)]
        if label == "init":
            initial = states
            continue
        for s in states:
            if not (label == "unknown" and no_data[s]):
                props[s].add(renames.get(label, label))
    sets: dict[frozenset[str], int] = {frozenset(): 0}
    label_of = np.array([sets.setdefault(frozenset(p), len(sets)) for p in props], np.int32)
    return tuple(sets), label_of, initial


def storm_to_mdp(
    model: Any,
    path: str = "<model>",
    *,
    kind: str = "prism",
    actions: Sequence[str] | None = None,
    choice_names: str = "labels",
) -> MDP:
    """An ltlshield MDP from a built Storm sparse model (see the module docstring)."""
    stormpy = _stormpy()
    is_dtmc = _check_type(stormpy, path, model)
    n = model.nr_states
    from_drn, renames = _drn_comments(path, n) if kind == "drn" else (None, {})
    names = _state_names(model, kind, from_drn)
    deadlock = np.zeros(n, dtype=bool)
    if model.labeling.contains_label("deadlock"):
        deadlock[[int(s) for s in model.labeling.get_states("deadlock")]] = True
    per_choice = _choice_actions(model, path, names, choice_names, is_dtmc, deadlock)
    ptr = np.arange(n + 1, dtype=np.int64) if is_dtmc else _choice_ptr(model)
    state_of = np.repeat(np.arange(n, dtype=np.int64), np.diff(ptr))
    no_data = np.ones(n, dtype=bool)
    no_data[state_of[[a != "__unknown" for a in per_choice]]] = False
    label_sets, label_of, initial = _labels(model, n, renames, no_data)
    if len(initial) != 1:
        raise ModelError(
            f"{path}: the model has {len(initial)} initial states; ltlshield needs exactly one"
        )
    acts = _order([a for a in per_choice if a is not None and a != "__unknown"], actions, path)
    if not acts:
        acts = (DTMC_ACTION,) if actions is None else tuple(actions)
    index = {a: i for i, a in enumerate(acts)}
    n_a = len(acts)
    # MDP row(s) of each choice: one for a labelled choice, all n_a for a deadlock self-loop.
    choice_rows: list[list[int]] = []
    for c, a in enumerate(per_choice):
        s = int(state_of[c])
        if a is None:
            choice_rows.append([s * n_a + k for k in range(n_a)])
        elif a == "__unknown":
            choice_rows.append([])
        else:
            choice_rows.append([s * n_a + index[a]])
    flat = [r for rows in choice_rows for r in rows]
    if len(set(flat)) != len(flat):
        _duplicate(choice_rows, names, acts, n_a, path)
    rows, cols, vals = _coo(model)
    counts = np.array([len(r) for r in choice_rows], dtype=np.int64)
    take = np.repeat(np.arange(len(per_choice)), counts)
    target = np.asarray(flat, dtype=np.int64)
    # entries of choice c go to each of its target rows
    starts = np.searchsorted(rows, np.arange(len(per_choice) + 1))
    lengths = np.diff(starts)[take]
    src = np.repeat(starts[take] - (np.cumsum(lengths) - lengths), lengths) + np.arange(
        int(lengths.sum())
    )
    row = np.repeat(target, lengths)
    order = np.lexsort((cols[src], row))
    row, src = row[order], src[order]
    n_rows = n * n_a
    known = np.zeros(n_rows, dtype=bool)
    known[target] = True
    return MDP(
        states=names,
        actions=acts,
        initial=initial[0],
        label_sets=label_sets,
        label_of=label_of,
        row_ptr=row_pointer(row, n_rows),
        succ=cols[src].astype(np.int32),
        prob=vals[src],
        known=known,
    )


def _duplicate(
    choice_rows: list[list[int]], names: tuple[str, ...], acts: tuple[str, ...], n_a: int, path: str
) -> None:
    seen: set[int] = set()
    for rows in choice_rows:
        for r in rows:
            if r in seen:
                s, a = divmod(r, n_a)
                raise ModelError(
                    f"{path}: state {names[s]!r} has several choices labelled {acts[a]!r}; "
                    "ltlshield needs one choice per action (or use --choice-names index)"
                )
            seen.add(r)


def load_model(
    path: str | os.PathLike[str],
    *,
    constants: Mapping[str, object] | str | None = None,
    actions: Sequence[str] | None = None,
    choice_names: str = "labels",
) -> MDP:
    """Read a known model (PRISM, DRN, or ``.tra`` with ``.lab``) as an ltlshield MDP.

    ``constants``: values for the PRISM model's undefined constants (a mapping, or the CLI's
    ``"N=5,p=0.3"``). ``actions``: the action order (e.g. the spec's ``action`` declaration);
    default: the order the choice labels first appear. ``choice_names``: ``"labels"`` (the
    choice labels; every choice needs one) or ``"index"`` (``c0``, ``c1``, ... per state).
    Errors are one-line ModelErrors; without stormpy the message says how to install it.
    """
    if choice_names not in ("labels", "index"):
        raise ValueError(f"choice_names must be 'labels' or 'index', got {choice_names!r}")
    name = os.fspath(path)
    kind = model_kind(name)
    consts = parse_constants(constants) if isinstance(constants, str) else dict(constants or {})
    stormpy = _stormpy()
    model = _build(stormpy, name, kind, consts)
    return storm_to_mdp(model, name, kind=kind, actions=actions, choice_names=choice_names)
