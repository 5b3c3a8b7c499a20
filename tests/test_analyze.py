"""Study analysis: Wilson intervals, Bradley-Terry by MM, joins with the key, refusals."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pytest
import study_fixture as sf
from scipy.optimize import minimize

from harness.errors import InputError
from harness.workflows.analyze import analyze, bradley_terry, wilson_interval

N05, O05, Z05 = sf.IDS["none", "0.5"], sf.IDS["ours", "0.5"], sf.IDS["noise", "0.5"]
RANK = {O05: 0, Z05: 1, N05: 2}  # ours > noise > none


def prefer(t: dict) -> str:
    """A consistent observer: catch trials right, identical ones "left", else the better."""
    if t["kind"] == "catch":
        return t["expected"] if t["expected"] in ("left", "right") else "left"
    return "left" if RANK[t["left"]] < RANK[t["right"]] else "right"


# ----------------------------------------------------------------------------- Wilson


@pytest.mark.parametrize(
    ("k", "n", "lo", "hi"),
    [
        # by hand with z = 1.959964: center = (p + z^2/2n) / (1 + z^2/n),
        # half = z / (1 + z^2/n) * sqrt(p(1-p)/n + z^2/4n^2)
        (8, 10, 0.490163, 0.943317),  # center 0.716740, half 0.226577
        (5, 10, 0.236592, 0.763408),  # center 0.5, half 0.263408
        (0, 10, 0.0, 0.277532),  # center = half = 0.138766
        (10, 10, 0.722468, 1.0),
        (1, 1, 0.206549, 1.0),  # center 0.602455 (p + 1.920765) / 4.841459, half 0.397545
    ],
)
def test_wilson_by_hand(k: int, n: int, lo: float, hi: float) -> None:
    got = wilson_interval(k, n)
    assert got == pytest.approx((lo, hi), abs=2e-6)


def test_wilson_edges() -> None:
    assert all(math.isnan(x) for x in wilson_interval(0, 0))
    lo99, hi99 = wilson_interval(8, 10, confidence=0.99)
    lo95, hi95 = wilson_interval(8, 10)
    assert lo99 < lo95 and hi99 > hi95
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


# ----------------------------------------------------------------------------- Bradley-Terry


def test_bt_two_items_closed_form() -> None:
    # P(0 beats 1) = g0 / (g0 + g1) = wins / total = 0.9, so g0 / g1 = 9, and with
    # geometric mean 1: g0 = 3, g1 = 1/3. Fisher information of theta0 - theta1 is
    # n p (1 - p) = 0.9; under theta0 + theta1 = 0, se(theta0) = 1 / (2 sqrt(0.9)).
    fit = bradley_terry(np.array([[0.0, 9.0], [1.0, 0.0]]))
    assert fit.converged and not fit.regularized
    assert fit.strength == pytest.approx([3.0, 1 / 3], rel=1e-9)
    p = fit.strength[0] / fit.strength.sum()
    assert p == pytest.approx(0.9, rel=1e-9)
    assert fit.se == pytest.approx([1 / (2 * math.sqrt(0.9))] * 2, rel=1e-6)


def _neg_loglik(phi: np.ndarray, W: np.ndarray) -> float:
    theta = np.array([phi[0], phi[1], -phi[0] - phi[1]])
    d = theta[:, None] - theta[None, :]
    return float(np.sum(W * np.logaddexp(0.0, -d)))  # -log sigma(theta_i - theta_j)


def test_bt_three_items_against_direct_likelihood() -> None:
    W = np.array([[0.0, 7.0, 5.0], [3.0, 0.0, 6.0], [5.0, 4.0, 0.0]])
    fit = bradley_terry(W)
    assert fit.converged and not fit.regularized
    assert float(np.prod(fit.strength)) == pytest.approx(1.0, rel=1e-12)
    # the maximum likelihood found by a general optimizer on theta with sum zero
    res = minimize(_neg_loglik, np.zeros(2), args=(W,), method="BFGS", options={"gtol": 1e-10})
    theta = np.array([res.x[0], res.x[1], -res.x.sum()])
    assert fit.log_strength == pytest.approx(theta, abs=1e-6)
    # standard errors: cov(theta) = A H^-1 A^T with H the finite-difference Hessian of the
    # negative log-likelihood in phi (theta = A phi)
    h = 1e-4
    H = np.zeros((2, 2))
    for a in range(2):
        for b in range(2):
            ea, eb = np.eye(2)[a] * h, np.eye(2)[b] * h
            H[a, b] = (
                _neg_loglik(res.x + ea + eb, W)
                - _neg_loglik(res.x + ea - eb, W)
                - _neg_loglik(res.x - ea + eb, W)
                + _neg_loglik(res.x - ea - eb, W)
            ) / (4 * h * h)
    A = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]])
    se = np.sqrt(np.diag(A @ np.linalg.inv(H) @ A.T))
    assert fit.se == pytest.approx(se, rel=1e-4)


def test_bt_no_mle_is_regularized_and_components_apart() -> None:
    # 0 never loses: no MLE; 0.5 extra wins each way make it finite, still ranked first
    fit = bradley_terry(np.array([[0.0, 4.0, 3.0], [0.0, 0.0, 2.0], [0.0, 1.0, 0.0]]))
    assert fit.regularized and fit.converged
    assert np.all(np.isfinite(fit.log_strength)) and np.argmax(fit.strength) == 0
    # two pairs never compared with each other: two components, each of geometric mean 1
    W = np.zeros((4, 4))
    W[0, 1], W[1, 0], W[2, 3], W[3, 2] = 3, 1, 1, 1
    fit = bradley_terry(W)
    assert list(fit.component) == [0, 0, 1, 1]
    assert fit.strength[:2] == pytest.approx([math.sqrt(3), 1 / math.sqrt(3)])
    assert fit.strength[2:] == pytest.approx([1.0, 1.0])


# ----------------------------------------------------------------------------- joins


def _responses(study: Path, data: dict, choose=prefer) -> list[Path]:
    return [
        sf.write_responses(study / f"responses_participant_{p}.csv", data, p, choose)
        for p in data["participants"]
    ]


@pytest.mark.parametrize("task", ["2afc", "sequential"])
def test_choices_join_the_key(tmp_path: Path, task: str) -> None:
    data = sf.write_study(tmp_path, task=task, videos=False)
    first, second = data["choices"]

    def choose(t: dict) -> str:
        return first if prefer(t) == "left" else second

    result = analyze(tmp_path, _responses(tmp_path, data, choose))
    out = tmp_path / "analysis"
    assert result["out_dir"] == out
    for name in ("responses.csv", "choices.csv", "bradley_terry.csv", "catch.csv", "analysis.png"):
        assert (out / name).is_file(), name
    assert not (out / "ratings.csv").exists()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["command"] == "analyze" and manifest["compared_factors"] == ["style"]
    assert manifest["participants"] == ["1", "2"] and manifest["incomplete"] == []

    with open(out / "choices.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    cond = {r["condition"]: r for r in rows if r["scope"] == "condition"}
    # 6 pair trials (each style pair twice, both ways round); ours always chosen, noise
    # beats none: ours 4/4, noise 2/4, none 0/4
    assert {k: (int(v["chosen"]), int(v["shown"])) for k, v in cond.items()} == {
        "style=none": (0, 4),
        "style=ours": (4, 4),
        "style=noise": (2, 4),
    }
    assert {r["stratum"] for r in rows} == {"intensity=0.5"}
    assert float(cond["style=ours"]["ci_low"]) == pytest.approx(wilson_interval(4, 4)[0])
    pair = {(r["condition"], r["versus"]): r for r in rows if r["scope"] == "pair"}
    assert pair["style=none", "style=ours"]["chosen"] == "0"
    assert pair["style=ours", "style=noise"]["shown"] == "2"
    assert all(r["intensity"] == "0.5" for r in rows)

    bt = {r["condition"]: r for r in result["tables"]["bradley_terry"].to_dict("records")}
    assert (
        bt["style=ours"]["strength"] > bt["style=noise"]["strength"] > bt["style=none"]["strength"]
    )
    assert bt["style=ours"]["estimate"] == "regularized"  # ours never lost: no MLE
    assert math.prod(r["strength"] for r in bt.values()) == pytest.approx(1.0)

    catch = {r["participant"]: r for r in result["tables"]["catch"].to_dict("records")}
    assert (catch["2"]["n_scored"], catch["2"]["n_correct"]) == (1, 1)
    assert (catch["1"]["n_same"], catch["1"]["same_chose_left"]) == (1, 1)
    assert catch["all"]["n_catch"] == 2

    long = result["tables"]["responses"]
    assert len(long) == 8 and set(long["response"]) <= {"left", "right"}
    row = long[(long["participant"] == "1") & (long["trial"] == 1)].iloc[0]
    assert (row["left_style"], row["right_style"], row["chosen"]) == ("ours", "none", O05)


def test_ratings(tmp_path: Path) -> None:
    data = sf.write_study(tmp_path, task="rating", videos=False)
    score = {N05: 2, O05: 6, Z05: 4}
    files = [
        sf.write_responses(
            tmp_path / "responses_participant_1.csv", data, "1", lambda t: score[t["left"]]
        ),
        sf.write_responses(
            tmp_path / "responses_participant_2.csv", data, "2", lambda t: score[t["left"]] + 1
        ),
    ]
    result = analyze(tmp_path, files, out=tmp_path / "elsewhere")
    assert (tmp_path / "elsewhere" / "ratings.csv").is_file()
    assert not (tmp_path / "elsewhere" / "choices.csv").exists()
    rows = {r["style"]: r for r in result["tables"]["ratings"].to_dict("records")}
    ours = rows["ours"]
    assert (ours["n"], ours["mean"]) == (2, 6.5)
    assert ours["sd"] == pytest.approx(math.sqrt(0.5))
    # t(0.975, 1) = 12.7062: half width 12.7062 * sqrt(0.5) / sqrt(2) = 6.35310
    assert (ours["ci_low"], ours["ci_high"]) == pytest.approx(
        (6.5 - 6.35310, 6.5 + 6.35310), abs=1e-4
    )
    assert ours["condition"] == "style=ours, intensity=0.5"


def test_incomplete_session_is_used(tmp_path: Path) -> None:
    data = sf.write_study(tmp_path, videos=False)
    data["participants"]["1"] = data["participants"]["1"][:2]  # the browser closed early
    f = sf.write_responses(tmp_path / "responses_participant_1.csv", data, "1", prefer)
    result = analyze(tmp_path, [f])
    assert result["incomplete"] == ["1"] and result["responses"] == 2


# ----------------------------------------------------------------------------- refusals


def _rewrite(path: Path, edit) -> Path:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    rows, cols = edit(rows)
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, quoting=csv.QUOTE_ALL)
        w.writeheader()
        w.writerows(rows)
    return path


def _cols(rows):
    return list(rows[0])


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda rows: (
                [{k: v for k, v in r.items() if k != "rt_ms"} for r in rows],
                [c for c in _cols(rows) if c != "rt_ms"],
            ),
            "missing columns: rt_ms",
        ),
        (
            lambda rows: (
                [{**r, "id": "zzz"} if r["trial"] == "2" else r for r in rows],
                _cols(rows),
            ),
            "unknown trial id 'zzz'",
        ),
        (
            lambda rows: (
                [{**r, "id": "t04"} if r["trial"] == "1" else r for r in rows],
                _cols(rows),
            ),
            "trial 1 of participant 1 is 't01' in trials.json, got 't04'",
        ),
        (
            lambda rows: (
                [{**r, "left": N05} if r["trial"] == "1" else r for r in rows],
                _cols(rows),
            ),
            "left is",
        ),
        (
            lambda rows: (
                [{**r, "response": "up"} if r["trial"] == "1" else r for r in rows],
                _cols(rows),
            ),
            "response must be left or right",
        ),
        (
            lambda rows: (
                [{**r, "rt_ms": "-3"} if r["trial"] == "1" else r for r in rows],
                _cols(rows),
            ),
            "rt_ms must be a number >= 0",
        ),
        (lambda rows: (rows + rows[:1], _cols(rows)), "trial 1 is given twice"),
        (
            lambda rows: (
                [{**r, "trial": "9"} if r["trial"] == "1" else r for r in rows],
                _cols(rows),
            ),
            "participant 1 has trials 1 to 4, got trial 9",
        ),
        (
            lambda rows: ([{**r, "participant": "7"} for r in rows], _cols(rows)),
            "participant '7' is not in",
        ),
        (
            lambda rows: ([{**r, "participant": "2"} for r in rows], _cols(rows)),
            "the file name says participant 1, its rows are participant 2",
        ),
        (
            lambda rows: ([{**r, "design": "other"} for r in rows], _cols(rows)),
            "design other, but the study's design is study-test",
        ),
        (lambda rows: ([], _cols(rows)), "has no responses"),
    ],
)
def test_bad_responses_name_the_file(tmp_path: Path, edit, message: str) -> None:
    data = sf.write_study(tmp_path, videos=False)
    f = _rewrite(
        sf.write_responses(tmp_path / "responses_participant_1.csv", data, "1", prefer), edit
    )
    with pytest.raises(InputError) as err:
        analyze(tmp_path, [f])
    assert err.value.path == str(f)
    assert message in err.value.problem
    assert not (tmp_path / "analysis").exists()


def test_other_refusals(tmp_path: Path) -> None:
    data = sf.write_study(tmp_path, videos=False)
    files = _responses(tmp_path, data)
    # the same participant twice (a browser's "responses_participant_1 (1).csv")
    again = tmp_path / "responses_participant_1 (1).csv"
    again.write_bytes(files[0].read_bytes())
    with pytest.raises(
        InputError, match=r"participant 1 is already given by .*responses_participant_1\.csv"
    ):
        analyze(tmp_path, [files[0], again])
    with pytest.raises(InputError, match="responses file not found"):
        analyze(tmp_path, [tmp_path / "nope.csv"])
    # a stimulus of the trial lists missing from the key
    key = tmp_path / "manifest.csv"
    lines = key.read_text().splitlines()
    key.write_text("\n".join(line for line in lines if not line.startswith(Z05)) + "\n")
    with pytest.raises(InputError, match=f"blind ids of .* missing here: {Z05}") as err:
        analyze(tmp_path, files)
    assert err.value.path == str(key)
    key.unlink()
    with pytest.raises(InputError, match="unblinding key"):
        analyze(tmp_path, files)
    (tmp_path / "trials.json").unlink()
    with pytest.raises(InputError, match=r"trials\.json not found"):
        analyze(tmp_path, files)


def test_bad_trial_list(tmp_path: Path) -> None:
    data = sf.write_study(tmp_path, videos=False)
    data["participants"]["1"][1]["trial"] = 5
    (tmp_path / "trials.json").write_text(json.dumps(data))
    with pytest.raises(InputError, match=r"participants\.1\[1\]: trial must be 2"):
        analyze(tmp_path, [tmp_path / "x.csv"])
    data["participants"]["1"][1]["trial"] = 2
    data["choices"] = ["first", "second"]
    (tmp_path / "trials.json").write_text(json.dumps(data))
    with pytest.raises(InputError, match=r'choices must be \["left", "right"\]'):
        analyze(tmp_path, [tmp_path / "x.csv"])
