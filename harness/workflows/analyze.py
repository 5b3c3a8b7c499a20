"""Responses of a study joined with its unblinding key (``smear analyze STUDY_DIR RESPONSES...``).

Reads the response files the experiment page saves (``responses_participant_<N>.csv``, see
:mod:`harness.workflows.experiment`), checks each against the study's ``trials.json``
(:mod:`harness.workflows.trial_list`), unblinds the stimuli with ``manifest.csv`` and
writes, into ``STUDY_DIR/analysis/`` by default::

    responses.csv       every response, with the conditions of its stimuli (long form)
    choices.csv         2afc / sequential: per pair of conditions and per condition, times
                        chosen, times shown, the proportion and its Wilson 95% interval
    bradley_terry.csv   2afc / sequential: Bradley-Terry strengths per condition
    ratings.csv         rating: per condition n, mean, sd, and the t-based 95% interval
    catch.csv           catch-trial accuracy per participant (and over all)
    analysis.png        proportions (2afc) or mean ratings with their intervals
    manifest.json       inputs and their checksums, counts, settings, versions

Conditions
----------
A stimulus's condition is its levels of the design's factors (``manifest.csv``'s
``factors`` column). For paired tasks the *compared* factors are those that differ
between the two stimuli of some pair trial; the others are *held* equal within every
pair, so their levels split the conditions into strata (``intensity=0.5``): a condition
is named by its compared levels (``style=ours``), the stratum by the held ones, and
every factor's level has its own column as well. Catch trials are left out of the choice
tables and the Bradley-Terry fit. For sequential tasks ``left``/``right`` mean
first/second.

Statistics
----------
Wilson score interval (:func:`wilson_interval`) of ``k`` successes in ``n`` trials, with
``z`` the ``(1 + confidence) / 2`` normal quantile (1.959964 for 95%)::

    center = (k/n + z^2/(2n)) / (1 + z^2/n)
    half   = z / (1 + z^2/n) * sqrt(k/n (1 - k/n) / n + z^2 / (4 n^2))

The proportion of a condition counts every pair trial it appeared in (its trials are not
independent of its rivals', so read its interval as descriptive). Ratings: the mean, the
sample sd (``ddof=1``) and ``mean +- t(0.975, n-1) sd / sqrt(n)``.

Bradley-Terry (:func:`bradley_terry`): ``P(i beats j) = g_i / (g_i + g_j)``, fitted per
stratum by the MM algorithm of Hunter (2004, Eq. 3),
``g_i <- W_i / sum_j N_ij / (g_i + g_j)`` (``W_i`` wins of ``i``, ``N_ij`` comparisons of
``i`` and ``j``), normalized to geometric mean 1, until the log-strengths move by less
than ``1e-10``. Its standard errors are those of the log-strengths under that
normalization: the square roots of the diagonal of the pseudo-inverse of the Fisher
information ``I_ii = sum_j N_ij p_ij p_ji``, ``I_ij = -N_ij p_ij p_ji``. The maximum
likelihood estimate exists only when every split of the conditions into two groups has
a win from each side (Hunter's Assumption 1: the win graph is strongly connected); where
it does not (a condition never won or never lost, common in small pilots), every
compared pair gets 0.5 extra wins each way and the row says ``estimate = "regularized"``.
Conditions not linked by any comparison get separate ``component`` numbers, each
normalized on its own.

Checks
------
Every refusal is an :class:`~harness.errors.InputError` naming the file: a response file
with missing columns, no rows, rows of several participants, a participant unknown to
``trials.json`` or already given in another file, a name ``responses_participant_<N>``
that disagrees with its rows, another design or task, a trial number or id that is not
that participant's (``trial 3 of participant 2 is "c02" in trials.json, got "t05"``),
left/right ids that differ from the trial list, a response that is not one of the
task's, a reaction time that is not a number >= 0, a trial given twice; and a blind id
of the trial lists missing from ``manifest.csv``. A file that stops early (an
unfinished session) is used as far as it goes and counted in the manifest.
"""

from __future__ import annotations

import csv
import hashlib
import io
import logging
import math
import os
import re
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from harness.errors import InputError
from harness.io.atomic import staged_output, write_text
from harness.io.manifest import base_manifest, write_json
from harness.workflows.trial_list import CHOICES, TrialList, TrialSpec, read_trial_list

log = logging.getLogger(__name__)

#: Columns every responses CSV must have.
REQUIRED_COLUMNS = (
    "participant",
    "trial",
    "id",
    "kind",
    "left",
    "right",
    "response",
    "rt_ms",
    "expected",
)
ANALYSIS_OUTPUTS = (
    "responses.csv",
    "choices.csv",
    "bradley_terry.csv",
    "ratings.csv",
    "catch.csv",
    "analysis.png",
    "manifest.json",
)
CONFIDENCE = 0.95
#: Extra wins each way per compared pair when the MLE does not exist (see the notes).
BT_PRIOR = 0.5
BT_TOL = 1e-10
BT_MAX_ITER = 100_000
_NAME = re.compile(r"^responses_participant_(.+?)(?: \(\d+\))?\.csv$")


# ----------------------------------------------------------------------------- statistics


def wilson_interval(k: float, n: float, *, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion ``k / n``.

    Parameters
    ----------
    k : float
        Successes, ``0 <= k <= n``.
    n : float
        Trials; ``n == 0`` gives ``(nan, nan)``.
    confidence : float
        Coverage in (0, 1).

    Returns
    -------
    (float, float)
        Lower and upper bounds, within [0, 1].

    Examples
    --------
    >>> [round(x, 4) for x in wilson_interval(8, 10)]
    [0.4902, 0.9433]
    """
    from scipy.stats import norm

    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence!r}")
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"need 0 <= k <= n, got k={k!r}, n={n!r}")
    if n == 0:
        return (math.nan, math.nan)
    z = float(norm.ppf(0.5 + confidence / 2))
    p = k / n
    denom = 1 + z * z / n
    center = (p + z * z / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (max(0.0, center - half), min(1.0, center + half))


@dataclass(frozen=True)
class BradleyTerry:
    """A Bradley-Terry fit (see :func:`bradley_terry`).

    Attributes
    ----------
    strength : (m,) float64
        ``g_i``, geometric mean 1 (per component).
    log_strength : (m,) float64
    se : (m,) float64
        Standard errors of ``log_strength``.
    component : (m,) int64
        Connected component of the comparison graph (0 when all are linked).
    iterations : int
    converged : bool
    regularized : bool
        Whether :data:`BT_PRIOR` extra wins were added (no MLE exists).
    """

    strength: NDArray[np.float64]
    log_strength: NDArray[np.float64]
    se: NDArray[np.float64]
    component: NDArray[np.int64]
    iterations: int
    converged: bool
    regularized: bool


def bradley_terry(
    W: NDArray[np.float64],
    *,
    prior: float = BT_PRIOR,
    tol: float = BT_TOL,
    max_iter: int = BT_MAX_ITER,
) -> BradleyTerry:
    """Bradley-Terry strengths by the MM algorithm (Hunter 2004, Eq. 3).

    Parameters
    ----------
    W : (m,m) float array
        ``W[i, j]``: times ``i`` was chosen over ``j`` (zero diagonal).
    prior : float
        Extra wins each way per compared pair, added only when the maximum likelihood
        estimate does not exist (the win graph of a component is not strongly connected).
    tol : float
        Convergence: largest change of a log-strength in one iteration.
    max_iter : int

    Returns
    -------
    BradleyTerry

    Examples
    --------
    Two conditions: ``g_0 / g_1 = W_01 / W_10``, so with geometric mean 1,
    ``g_0 = sqrt(W_01 / W_10)``:

    >>> fit = bradley_terry(np.array([[0.0, 9.0], [1.0, 0.0]]))
    >>> [round(float(g), 6) for g in fit.strength]
    [3.0, 0.333333]
    """
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import connected_components

    W = np.asarray(W, dtype=np.float64)
    m = W.shape[0]
    if W.ndim != 2 or W.shape != (m, m) or np.any(W < 0) or not np.all(np.isfinite(W)):
        raise ValueError("W must be a square matrix of finite counts >= 0")
    W = W * (1 - np.eye(m))
    N = W + W.T
    n_comp, comp = connected_components(csr_matrix(N > 0), directed=False)
    regularized = False
    for c in range(n_comp):
        idx = np.flatnonzero(comp == c)
        if len(idx) < 2:
            continue
        sub = csr_matrix(W[np.ix_(idx, idx)] > 0)
        if connected_components(sub, directed=True, connection="strong")[0] > 1:
            regularized = True
    if regularized:
        W = W + prior * (N > 0)
        N = W + W.T
    wins = W.sum(axis=1)
    theta = np.zeros(m)
    converged = False
    it = 0
    while it < max_iter and not converged:
        it += 1
        g = np.exp(theta)
        denom = (N / (g[:, None] + g[None, :])).sum(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            new = np.where(denom > 0, np.log(wins) - np.log(denom), 0.0)
        new = np.where(np.isfinite(new), new, 0.0)
        for c in range(n_comp):  # geometric mean 1 per component
            sel = comp == c
            new[sel] -= new[sel].mean()
        step = float(np.max(np.abs(new - theta))) if m else 0.0
        theta = new
        converged = step < tol
    g = np.exp(theta)
    P = g[:, None] / (g[:, None] + g[None, :])
    info = N * P * P.T
    info = np.diag(info.sum(axis=1)) - info
    se = np.full(m, np.nan)
    for c in range(n_comp):
        idx = np.flatnonzero(comp == c)
        if len(idx) < 2:
            continue
        cov = np.linalg.pinv(info[np.ix_(idx, idx)])
        se[idx] = np.sqrt(np.clip(np.diag(cov), 0, None))
    return BradleyTerry(
        strength=g,
        log_strength=theta,
        se=se,
        component=comp.astype(np.int64),
        iterations=it,
        converged=converged,
        regularized=regularized,
    )


def _mean_ci(values: Sequence[float], *, confidence: float = CONFIDENCE) -> dict[str, float]:
    from scipy.stats import t as student

    x = np.asarray(values, dtype=np.float64)
    n = len(x)
    mean = float(x.mean()) if n else math.nan
    if n < 2:
        return {"n": n, "mean": mean, "sd": math.nan, "ci_low": math.nan, "ci_high": math.nan}
    sd = float(x.std(ddof=1))
    half = float(student.ppf(0.5 + confidence / 2, n - 1)) * sd / math.sqrt(n)
    return {"n": n, "mean": mean, "sd": sd, "ci_low": mean - half, "ci_high": mean + half}


# ----------------------------------------------------------------------------- inputs


@dataclass(frozen=True)
class _Key:
    """manifest.csv: blind id -> levels of the design's factors."""

    path: str
    factors: tuple[str, ...]
    levels: Mapping[str, tuple[str, ...]]
    order: Mapping[str, int]


def _read_key(path: Path) -> _Key:
    if not path.is_file():
        raise InputError(path, "manifest.csv (the unblinding key) not found")
    rows = _read_csv(path)
    if not rows:
        raise InputError(path, "has no stimuli")
    cols = set(rows[0])
    for c in ("blind_id", "factors"):
        if c not in cols:
            raise InputError(
                path, f"missing column {c!r} (is this a `smear stimuli` manifest.csv?)"
            )
    factors = tuple(f for f in rows[0]["factors"].split(";") if f)
    if not factors:
        raise InputError(path, "the factors column names no factor")
    missing = [f for f in factors if f not in cols]
    if missing:
        raise InputError(path, f"missing factor columns: {', '.join(missing)}")
    levels: dict[str, tuple[str, ...]] = {}
    order: dict[str, int] = {}
    for j, row in enumerate(rows):
        bid = row["blind_id"]
        if bid in levels:
            raise InputError(path, f"blind id {bid} is given twice")
        levels[bid] = tuple(row[f] for f in factors)
        try:
            order[bid] = int(row.get("condition", j))
        except ValueError:
            order[bid] = j
    return _Key(str(path), factors, levels, order)


def _read_csv(path: Path) -> list[dict[str, str]]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(path, f"cannot be read: {err}") from None
    try:
        reader = csv.DictReader(io.StringIO(text))
        rows = [dict(r) for r in reader]
    except csv.Error as err:
        raise InputError(path, f"invalid CSV: {err}") from None
    if reader.fieldnames is None:
        raise InputError(path, "is empty")
    for j, r in enumerate(rows):
        if None in r or any(v is None for v in r.values()):
            raise InputError(path, f"row {j + 1}: {len(reader.fieldnames)} columns expected")
    return rows


def _read_responses(
    path: Path, trials: TrialList, seen: dict[str, str]
) -> tuple[str, list[dict[str, Any]]]:
    if not path.is_file():
        raise InputError(path, "responses file not found")
    rows = _read_csv(path)
    if not rows:
        raise InputError(path, "has no responses")
    missing = [c for c in REQUIRED_COLUMNS if c not in rows[0]]
    if missing:
        raise InputError(
            path,
            f"missing columns: {', '.join(missing)} (the experiment page writes "
            f"{', '.join(REQUIRED_COLUMNS)}, ...)",
        )
    pids = sorted({r["participant"].strip() for r in rows})
    if len(pids) > 1:
        raise InputError(path, f"rows of several participants: {', '.join(pids)}")
    pid = pids[0]
    if pid not in trials.participants:
        raise InputError(
            path,
            f"participant {pid!r} is not in {trials.path} "
            f"(participants: {', '.join(trials.participants)})",
        )
    named = _NAME.match(path.name)
    if named and named.group(1) != pid:
        raise InputError(
            path, f"the file name says participant {named.group(1)}, its rows are participant {pid}"
        )
    if pid in seen:
        raise InputError(path, f"participant {pid} is already given by {seen[pid]}")
    seen[pid] = str(path)
    for col, want in (("design", trials.design), ("task", trials.task)):
        got = {r[col] for r in rows} if col in rows[0] else {want}
        if got != {want}:
            raise InputError(
                path, f"{col} {', '.join(sorted(got))}, but the study's {col} is {want}"
            )
    specs = trials.participants[pid]
    all_ids = {t.id for ts in trials.participants.values() for t in ts}
    done: set[int] = set()
    out = []
    for j, r in enumerate(rows):
        where = f"row {j + 1}"
        try:
            number = int(r["trial"])
        except ValueError:
            raise InputError(
                path, f"{where}: trial must be an integer, got {r['trial']!r}"
            ) from None
        if not 1 <= number <= len(specs):
            raise InputError(
                path,
                f"{where}: participant {pid} has trials 1 to {len(specs)}, got trial {number}",
            )
        spec = specs[number - 1]
        if r["id"] not in all_ids:
            raise InputError(path, f"{where}: unknown trial id {r['id']!r} (not in {trials.path})")
        if r["id"] != spec.id:
            raise InputError(
                path,
                f"{where}: trial {number} of participant {pid} is {spec.id!r} in trials.json, "
                f"got {r['id']!r}",
            )
        if number in done:
            raise InputError(path, f"{where}: trial {number} is given twice")
        done.add(number)
        for side in ("left", "right"):
            want = getattr(spec, side) or ""
            if r[side] != want:
                raise InputError(
                    path,
                    f"{where}: {side} is {r[side]!r}, trial {number} of participant {pid} "
                    f"shows {want!r} (trials.json)",
                )
        response = _response(path, where, r["response"], trials)
        try:
            rt = float(r["rt_ms"])
        except ValueError:
            rt = math.nan
        if not (math.isfinite(rt) and rt >= 0):
            raise InputError(path, f"{where}: rt_ms must be a number >= 0, got {r['rt_ms']!r}")
        out.append({"spec": spec, "response": response, "rt_ms": rt})
    out.sort(key=lambda x: x["spec"].trial)
    return pid, out


def _response(path: Path, where: str, value: str, trials: TrialList) -> Any:
    if trials.task == "rating":
        assert trials.rating is not None
        lo, hi = trials.rating["min"], trials.rating["max"]
        try:
            v = int(value)
        except ValueError:
            v = None
        if v is None or not lo <= v <= hi:
            raise InputError(
                path, f"{where}: response must be a rating {lo} to {hi}, got {value!r}"
            )
        return v
    choices = CHOICES[trials.task]
    if value not in choices:
        raise InputError(path, f"{where}: response must be {' or '.join(choices)}, got {value!r}")
    return "left" if value == choices[0] else "right"


# ----------------------------------------------------------------------------- analysis


def analyze(
    study_dir: str | os.PathLike[str],
    responses: Sequence[str | os.PathLike[str]],
    out: str | os.PathLike[str] | None = None,
) -> dict[str, Any]:
    """Join response files with the unblinding key; write tables, a plot and a manifest.

    Parameters
    ----------
    study_dir : path-like
        The study folder (``trials.json``, ``manifest.csv``).
    responses : sequence of path-like
        ``responses_participant_<N>.csv`` files saved by the experiment page, at most one
        per participant.
    out : path-like, optional
        The analysis folder (default ``STUDY_DIR/analysis``).

    Returns
    -------
    dict
        ``out_dir`` (Path), ``task``, ``participants`` (list of str), ``responses`` (rows
        used), ``incomplete`` (participants whose file stops early), ``files`` (name ->
        Path) and ``tables`` (name -> pandas DataFrame, as written).

    Raises
    ------
    InputError
        A bad input, naming the file (see the module notes).
    """
    t0 = time.perf_counter()
    study = Path(study_dir)
    if not study.is_dir():
        raise InputError(study, "study folder not found")
    if not responses:
        raise InputError(study, "no responses file given")
    trials = read_trial_list(study / "trials.json")
    key = _read_key(study / "manifest.csv")
    unknown = sorted(trials.blind_ids() - set(key.levels))
    if unknown:
        raise InputError(
            key.path, f"blind ids of {trials.path} missing here: {', '.join(unknown[:5])}"
        )
    seen: dict[str, str] = {}
    by_participant: dict[str, list[dict[str, Any]]] = {}
    paths = [Path(r) for r in responses]
    for p in paths:
        pid, rows = _read_responses(p, trials, seen)
        by_participant[pid] = rows
    incomplete = sorted(
        pid for pid, rows in by_participant.items() if len(rows) < len(trials.participants[pid])
    )
    tables: dict[str, pd.DataFrame] = {}
    long = _long_table(trials, key, by_participant)
    tables["responses"] = long
    if trials.task == "rating":
        tables["ratings"] = _ratings(key, by_participant)
        compared: tuple[str, ...] = key.factors
    else:
        compared = _compared_factors(key, by_participant)
        tables["choices"] = _choices(key, compared, by_participant)
        tables["bradley_terry"] = _bt_table(key, compared, by_participant)
    tables["catch"] = _catch(by_participant)

    final = Path(out) if out is not None else study / "analysis"
    files: dict[str, Path] = {}
    with staged_output(final, owned=ANALYSIS_OUTPUTS, command="analyze") as stage:
        for name, df in tables.items():
            write_text(stage / f"{name}.csv", df.to_csv(index=False, lineterminator="\n"))
            files[name] = final / f"{name}.csv"
        _plot(stage / "analysis.png", trials.task, tables)
        files["plot"] = final / "analysis.png"
        manifest = base_manifest("analyze")
        manifest.update(
            {
                "study_dir": str(study.resolve()),
                "task": trials.task,
                "design": trials.design,
                "inputs": {
                    "trials.json": _sha256(study / "trials.json"),
                    "manifest.csv": _sha256(study / "manifest.csv"),
                    "responses": [{"path": str(p.resolve()), "sha256": _sha256(p)} for p in paths],
                },
                "participants": sorted(by_participant),
                "responses": len(long),
                "incomplete": incomplete,
                "factors": list(key.factors),
                "compared_factors": list(compared),
                "settings": {
                    "confidence": CONFIDENCE,
                    "interval": "Wilson score (proportions), Student t (mean ratings)",
                    "bradley_terry": {
                        "method": "MM (Hunter 2004)",
                        "tol": BT_TOL,
                        "prior_when_no_mle": BT_PRIOR,
                        "se": "pseudo-inverse of the Fisher information (log-strengths)",
                    },
                },
                "outputs": sorted(f.name for f in files.values()),
                "timings_s": {"total": time.perf_counter() - t0},
            }
        )
        write_json(stage / "manifest.json", manifest)
    files["manifest"] = final / "manifest.json"
    return {
        "out_dir": final,
        "task": trials.task,
        "participants": sorted(by_participant),
        "responses": len(long),
        "incomplete": incomplete,
        "files": files,
        "tables": tables,
    }


def _label(factors: Sequence[str], levels: Sequence[str]) -> str:
    return ", ".join(f"{f}={v}" for f, v in zip(factors, levels, strict=True))


def _levels(key: _Key, bid: str) -> dict[str, str]:
    return dict(zip(key.factors, key.levels[bid], strict=True))


def _long_table(
    trials: TrialList, key: _Key, by_participant: Mapping[str, list[dict[str, Any]]]
) -> pd.DataFrame:
    rows = []
    for pid, resp in by_participant.items():
        for r in resp:
            t: TrialSpec = r["spec"]
            row: dict[str, Any] = {
                "participant": pid,
                "trial": t.trial,
                "id": t.id,
                "kind": t.kind,
                "left": t.left or "",
                "right": t.right or "",
                "expected": t.expected or "",
                "rt_ms": r["rt_ms"],
            }
            if trials.task == "rating":
                row["stimulus"] = t.stimulus
                row["rating"] = r["response"]
                row.update(_levels(key, t.stimulus))
            else:
                side = r["response"]
                assert t.left is not None and t.right is not None
                row["response"] = side
                row["chosen"] = t.left if side == "left" else t.right
                for s, bid in (("left", t.left), ("right", t.right)):
                    row.update({f"{s}_{f}": v for f, v in _levels(key, bid).items()})
            rows.append(row)
    return pd.DataFrame(rows)


def _pair_trials(by_participant: Mapping[str, list[dict[str, Any]]]) -> list[tuple[str, str, str]]:
    """(left, right, chosen) of every pair trial (catch trials left out)."""
    out = []
    for resp in by_participant.values():
        for r in resp:
            t: TrialSpec = r["spec"]
            if t.kind == "pair" and t.left != t.right:
                assert t.left is not None and t.right is not None
                out.append((t.left, t.right, t.left if r["response"] == "left" else t.right))
    return out


def _compared_factors(
    key: _Key, by_participant: Mapping[str, list[dict[str, Any]]]
) -> tuple[str, ...]:
    differ: set[str] = set()
    for a, b, _ in _pair_trials(by_participant):
        differ.update(
            f for f, x, y in zip(key.factors, key.levels[a], key.levels[b], strict=True) if x != y
        )
    return tuple(f for f in key.factors if f in differ) or key.factors


def _split(key: _Key, compared: Sequence[str], bid: str) -> tuple[str, str]:
    """(condition label, stratum label) of a stimulus."""
    lv = _levels(key, bid)
    held = [f for f in key.factors if f not in compared]
    return (
        _label(compared, [lv[f] for f in compared]),
        _label(held, [lv[f] for f in held]) if held else "all",
    )


def _choices(
    key: _Key, compared: Sequence[str], by_participant: Mapping[str, list[dict[str, Any]]]
) -> pd.DataFrame:
    pairs: dict[tuple[str, str], list[int]] = {}
    conds: dict[str, list[int]] = {}
    for left, right, chosen in _pair_trials(by_participant):
        a, b = sorted((left, right), key=lambda s: (key.order[s], s))
        pairs.setdefault((a, b), [0, 0])
        pairs[a, b][0] += chosen == a
        pairs[a, b][1] += 1
        for s in (a, b):
            conds.setdefault(s, [0, 0])
            conds[s][0] += chosen == s
            conds[s][1] += 1
    rows = []

    def row(scope: str, bid: str, versus: str | None, k: int, n: int) -> dict[str, Any]:
        cond, stratum = _split(key, compared, bid)
        lo, hi = wilson_interval(k, n)
        out: dict[str, Any] = {
            "scope": scope,
            "stratum": stratum,
            "condition": cond,
            "versus": _split(key, compared, versus)[0] if versus else "",
            "blind_id": bid,
            "versus_blind_id": versus or "",
        }
        out.update(_levels(key, bid))
        out.update({"chosen": k, "shown": n, "proportion": k / n, "ci_low": lo, "ci_high": hi})
        return out

    for (a, b), (k, n) in sorted(
        pairs.items(), key=lambda x: (key.order[x[0][0]], key.order[x[0][1]])
    ):
        rows.append(row("pair", a, b, k, n))
    for s, (k, n) in sorted(conds.items(), key=lambda x: key.order[x[0]]):
        rows.append(row("condition", s, None, k, n))
    columns = [
        "scope",
        "stratum",
        "condition",
        "versus",
        "blind_id",
        "versus_blind_id",
        *key.factors,
        "chosen",
        "shown",
        "proportion",
        "ci_low",
        "ci_high",
    ]
    return pd.DataFrame(rows, columns=columns)


def _bt_table(
    key: _Key, compared: Sequence[str], by_participant: Mapping[str, list[dict[str, Any]]]
) -> pd.DataFrame:
    from scipy.stats import norm

    z = float(norm.ppf(0.5 + CONFIDENCE / 2))
    strata: dict[str, list[tuple[str, str, str]]] = {}
    for left, right, chosen in _pair_trials(by_participant):
        strata.setdefault(_split(key, compared, left)[1], []).append((left, right, chosen))
    rows = []
    for stratum in sorted(strata, key=lambda s: min(key.order[x[0]] for x in strata[s])):
        items = sorted({x for t in strata[stratum] for x in t[:2]}, key=lambda s: key.order[s])
        index = {s: i for i, s in enumerate(items)}
        W = np.zeros((len(items), len(items)))
        for left, right, chosen in strata[stratum]:
            loser = right if chosen == left else left
            W[index[chosen], index[loser]] += 1
        fit = bradley_terry(W)
        for i, s in enumerate(items):
            row: dict[str, Any] = {
                "stratum": stratum,
                "condition": _split(key, compared, s)[0],
                "blind_id": s,
            }
            row.update(_levels(key, s))
            se = float(fit.se[i])
            row.update(
                {
                    "wins": float(W[i].sum()),
                    "comparisons": float(W[i].sum() + W[:, i].sum()),
                    "strength": float(fit.strength[i]),
                    "log_strength": float(fit.log_strength[i]),
                    "se_log_strength": se,
                    "ci_low": math.exp(fit.log_strength[i] - z * se)
                    if math.isfinite(se)
                    else math.nan,
                    "ci_high": math.exp(fit.log_strength[i] + z * se)
                    if math.isfinite(se)
                    else math.nan,
                    "component": int(fit.component[i]),
                    "estimate": "regularized" if fit.regularized else "mle",
                    "iterations": fit.iterations,
                    "converged": fit.converged,
                }
            )
            rows.append(row)
    columns = [
        "stratum",
        "condition",
        "blind_id",
        *key.factors,
        "wins",
        "comparisons",
        "strength",
        "log_strength",
        "se_log_strength",
        "ci_low",
        "ci_high",
        "component",
        "estimate",
        "iterations",
        "converged",
    ]
    return pd.DataFrame(rows, columns=columns)


def _ratings(key: _Key, by_participant: Mapping[str, list[dict[str, Any]]]) -> pd.DataFrame:
    values: dict[str, list[float]] = {}
    for resp in by_participant.values():
        for r in resp:
            t: TrialSpec = r["spec"]
            if t.kind == "stimulus":
                values.setdefault(t.stimulus, []).append(float(r["response"]))
    rows = []
    for s in sorted(values, key=lambda s: key.order[s]):
        row: dict[str, Any] = {"condition": _label(key.factors, key.levels[s]), "blind_id": s}
        row.update(_levels(key, s))
        row.update(_mean_ci(values[s]))
        rows.append(row)
    columns = ["condition", "blind_id", *key.factors, "n", "mean", "sd", "ci_low", "ci_high"]
    return pd.DataFrame(rows, columns=columns)


def _catch(by_participant: Mapping[str, list[dict[str, Any]]]) -> pd.DataFrame:
    rows: list[dict[str, Any]] = []
    total = dict.fromkeys(("n_catch", "n_scored", "n_correct", "n_same", "same_chose_left"), 0)
    for pid in sorted(
        by_participant, key=lambda p: (not p.isdigit(), int(p) if p.isdigit() else 0, p)
    ):
        c = dict.fromkeys(total, 0)
        for r in by_participant[pid]:
            t: TrialSpec = r["spec"]
            if t.kind != "catch":
                continue
            c["n_catch"] += 1
            if t.expected in ("left", "right"):
                c["n_scored"] += 1
                c["n_correct"] += r["response"] == t.expected
            elif t.expected == "same" or t.left == t.right:
                c["n_same"] += 1
                c["same_chose_left"] += r["response"] == "left"
        for k in total:
            total[k] += c[k]
        rows.append({"participant": pid, **c})
    rows.append({"participant": "all", **total})
    for r in rows:
        n, k = r["n_scored"], r["n_correct"]
        r["accuracy"] = k / n if n else math.nan
        r["ci_low"], r["ci_high"] = wilson_interval(k, n)
    return pd.DataFrame(
        rows,
        columns=[
            "participant",
            "n_catch",
            "n_scored",
            "n_correct",
            "accuracy",
            "ci_low",
            "ci_high",
            "n_same",
            "same_chose_left",
        ],
    )


def _plot(path: Path, task: str, tables: Mapping[str, pd.DataFrame]) -> None:
    from matplotlib.figure import Figure

    if task == "rating":
        df = tables["ratings"]
        panels = [("all", df, "mean", "mean rating (95% CI)")]
    else:
        df = tables["choices"]
        df = df[df["scope"] == "condition"]
        panels = [
            (s, g, "proportion", "proportion chosen (Wilson 95% CI)")
            for s, g in df.groupby("stratum", sort=False)
        ]
    heights = [max(1, len(panel[1])) for panel in panels] or [1]
    fig = Figure(figsize=(7, 1.2 + 0.35 * sum(heights) + 0.5 * len(heights)), layout="constrained")
    axes = fig.subplots(len(heights), 1, squeeze=False, gridspec_kw={"height_ratios": heights})
    for ax, (stratum, g, col, xlabel) in zip(axes[:, 0], panels, strict=False):
        y = np.arange(len(g))
        x = g[col].to_numpy(dtype=float)
        lo = np.nan_to_num(x - g["ci_low"].to_numpy(dtype=float), nan=0.0)
        hi = np.nan_to_num(g["ci_high"].to_numpy(dtype=float) - x, nan=0.0)
        ax.errorbar(x, y, xerr=[lo, hi], fmt="o", capsize=3, color="tab:blue")
        ax.set_yticks(y, list(g["condition"]))
        ax.invert_yaxis()
        ax.set_xlabel(xlabel)
        if task != "rating":
            ax.axvline(0.5, color="0.6", lw=0.8, ls="--")
            ax.set_xlim(-0.03, 1.03)
        if stratum != "all":
            ax.set_title(stratum, fontsize=9)
    if not panels:
        axes[0, 0].text(0.5, 0.5, "no pair trials", ha="center", va="center")
    fig.savefig(path, dpi=100)


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()
