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
        spec = ",".join(f"{k}={_prism_value(v)}" for k, v in constants.items())
        program, _ = _call(path, stormpy.instantiate_constants, program, spec)
    return program


def _prism_value(value: object) -> str:
    """A constant's value as PRISM writes it (``true``/``false`` for Python booleans)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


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
    """(choice row, column, value) of every matrix entry, sorted by row: read from the UMB
    archive Storm writes (binary arrays, no Python loop), else one Python pass per entry."""
    try:
        return _coo_umb(model)
    except Exception:  # an older stormpy without UMB, or an archive we do not expect
        return _coo_loop(model)


def _coo_umb(model: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The matrix via Storm's UMB export: ``choice-to-branches`` (CSR pointer),
    ``branch-to-target`` and ``branch-to-probability`` as little-endian arrays."""
    import tarfile

    import stormpy

    options = stormpy.io.UmbExportOptions()
    options.compression = stormpy.io.CompressionMode.NO_COMPRESSION
    with tempfile.TemporaryDirectory() as tmp:
        archive = os.path.join(tmp, "model.umb")
        with _captured_output():
            stormpy.io.export_to_umb(model, archive, options=options)
        with tarfile.open(archive) as tar:

            def read(name: str, dtype: str) -> np.ndarray:
                member = tar.extractfile(name)
                if member is None:
                    raise ValueError(name)
                return np.frombuffer(member.read(), dtype=dtype)

            ptr = read("choice-to-branches.bin", "<u8").astype(np.int64)
            cols = read("branch-to-target.bin", "<u8").astype(np.int64)
            vals = read("branch-to-probability.bin", "<f8").astype(np.float64)
    n_rows = model.transition_matrix.nr_rows
    if ptr.size != n_rows + 1 or cols.size != vals.size or int(ptr[-1]) != cols.size:
        raise ValueError("unexpected UMB arrays")
    rows = np.repeat(np.arange(n_rows, dtype=np.int64), np.diff(ptr))
    return rows, cols, vals


def _coo_loop(model: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The matrix entries by stormpy's row iterator (about 4 µs per entry)."""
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


ALL_ACTIONS = -1  # a deadlock self-loop: the same row under every action
NO_DATA = -2  # ltlshield's ``__unknown`` self-loop: no row at all


def _choice_actions(
    model: Any,
    path: str,
    names: tuple[str, ...],
    choice_names: str,
    is_dtmc: bool,
    deadlock: np.ndarray,
) -> tuple[np.ndarray, tuple[str, ...], np.ndarray]:
    """(int64 action index per choice (or ALL_ACTIONS / NO_DATA), the action names in order
    of first appearance, int64 state of every choice)."""
    n = model.nr_states
    ptr = np.arange(n + 1, dtype=np.int64) if is_dtmc else _choice_ptr(model)
    state_of = np.repeat(np.arange(n, dtype=np.int64), np.diff(ptr))
    if is_dtmc:
        return np.zeros(n, dtype=np.int64), (DTMC_ACTION,), state_of
    local = np.arange(state_of.size, dtype=np.int64) - ptr[state_of]
    if choice_names == "index":
        return local, tuple(f"c{i}" for i in range(int(np.diff(ptr).max(initial=0)))), state_of
    count = np.zeros(state_of.size, dtype=np.int64)
    which = np.full(state_of.size, -1, dtype=np.int64)
    labels = sorted(model.choice_labeling.get_labels()) if model.has_choice_labeling() else []
    for j, label in enumerate(labels):
        chosen = np.fromiter((int(c) for c in model.choice_labeling.get_choices(label)), np.int64)
        count[chosen] += 1
        which[chosen] = j
    several = np.flatnonzero(count > 1)
    if several.size:
        c = int(several[0])
        labs = sorted(model.choice_labeling.get_labels_of_choice(c))
        raise ModelError(
            f"{path}: a choice of state {names[int(state_of[c])]!r} has several action labels "
            f"({', '.join(labs)}); ltlshield needs one action per choice"
        )
    alone = (np.diff(ptr) == 1)[state_of]
    loops = (count == 0) & deadlock[state_of] & alone
    bad = np.flatnonzero((count == 0) & ~loops)
    if bad.size:
        c = int(bad[0])
        raise ModelError(
            f"{path}: state {names[int(state_of[c])]!r} has a choice without an action label"
            f"{_origin(model, c)}; label every command, or use --choice-names index"
        )
    seen, first = np.unique(which[which >= 0], return_index=True)
    order = [int(j) for j in seen[np.argsort(first)] if labels[int(j)] != "__unknown"]
    remap = np.full(len(labels) + 1, NO_DATA, dtype=np.int64)  # [-1]: unlabelled choices
    remap[order] = np.arange(len(order))
    act = np.where(loops, ALL_ACTIONS, remap[which])
    return act, tuple(labels[j] for j in order), state_of


def _choice_ptr(model: Any) -> np.ndarray:
    """int64[n_states + 1]: the first choice (matrix row) of every state of an MDP."""
    return np.asarray(list(model.nondeterministic_choice_indices), dtype=np.int64)


def _origin(model: Any, choice: int) -> str:
    """`` (module: [] guard -> ...)`` for a PRISM choice, else empty."""
    if not model.has_choice_origins():
        return ""
    info = " ".join(str(model.choice_origins.get_choice_info(choice)).split())
    return f" {info}" if info else ""


def _order(
    found: tuple[str, ...], actions: Sequence[str] | None, path: str
) -> tuple[tuple[str, ...], np.ndarray]:
    """The action order -- ``actions`` (the spec's declaration) when given, else ``found``
    (first seen) -- and the position of each found action in it."""
    if actions is None:
        return found, np.arange(len(found), dtype=np.int64)
    extra = [a for a in found if a not in actions]
    if extra:
        raise ModelError(
            f"{path}: the model's action(s) {', '.join(extra)} are not declared in the spec "
            f"(declared: {', '.join(actions)})"
        )
    final = tuple(actions)
    return final, np.array([final.index(a) for a in found], dtype=np.int64)


def _labels(
    model: Any, n: int, renames: Mapping[str, str], no_data: np.ndarray
) -> tuple[tuple[frozenset[str], ...], np.ndarray, list[int]]:
    """(label sets, label_of, initial states) from Storm's state labelling. ``renames`` maps
    DRN labels back to propositions; the ``unknown`` label of a state with no data (ltlshield's
    ``__unknown`` self-loop, ``no_data``) is dropped, since that state is unknown again."""
    names = sorted(model.labeling.get_labels())
    props = [renames.get(label, label) for label in names if label != "init"]
    has = np.zeros((n, len(props)), dtype=bool)
    initial: list[int] = []
    j = 0
    for label in names:
        states = np.fromiter((int(s) for s in model.labeling.get_states(label)), np.int64)
        if label == "init":
            initial = states.tolist()
            continue
        if label == "unknown":
            states = states[~no_data[states]]
        has[states, j] = True
        j += 1
    rows, label_of = np.unique(has, axis=0, return_inverse=True)
    sets = tuple(frozenset(p for p, on in zip(props, row, strict=True) if on) for row in rows)
    return sets, label_of.reshape(-1).astype(np.int32), initial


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
    act, found, state_of = _choice_actions(model, path, names, choice_names, is_dtmc, deadlock)
    acts, position = _order(found, actions, path)
    act = np.where(act >= 0, position[np.maximum(act, 0)] if position.size else act, act)
    no_data = np.bincount(state_of[act != NO_DATA], minlength=n) == 0
    label_sets, label_of, initial = _labels(model, n, renames, no_data)
    if len(initial) != 1:
        raise ModelError(
            f"{path}: the model has {len(initial)} initial states; ltlshield needs exactly one"
        )
    if not acts:
        acts = (DTMC_ACTION,)
    n_a = len(acts)
    # MDP row(s) of each choice: one for a labelled choice, all n_a for a deadlock self-loop.
    per = np.where(act >= 0, 1, np.where(act == ALL_ACTIONS, n_a, 0))
    take = np.repeat(np.arange(act.size, dtype=np.int64), per)
    k = np.arange(take.size, dtype=np.int64) - np.repeat(np.cumsum(per) - per, per)
    target = state_of[take] * n_a + np.where(act[take] >= 0, act[take], k)
    distinct_rows, first_at = np.unique(target, return_index=True)
    if distinct_rows.size != target.size:
        dup = np.setdiff1d(np.arange(target.size), first_at)[0]
        s, a = divmod(int(target[dup]), n_a)
        raise ModelError(
            f"{path}: state {names[s]!r} has several choices labelled {acts[a]!r}; "
            "ltlshield needs one choice per action (or use --choice-names index)"
        )
    rows, cols, vals = _coo(model)
    starts = np.searchsorted(rows, np.arange(act.size + 1))
    lengths = np.diff(starts)[take]
    offsets = np.cumsum(lengths) - lengths
    src = np.repeat(starts[take] - offsets, lengths) + np.arange(int(lengths.sum()))
    row = np.repeat(target, lengths)
    order = np.lexsort((cols[src], row))
    row, src = row[order], src[order]
    known = np.zeros(n * n_a, dtype=bool)
    known[target] = True
    return MDP(
        states=names,
        actions=acts,
        initial=initial[0],
        label_sets=label_sets,
        label_of=label_of,
        row_ptr=row_pointer(row, n * n_a),
        succ=cols[src].astype(np.int32),
        prob=vals[src],
        known=known,
    )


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
