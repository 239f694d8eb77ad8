"""The report from archives only: Table I against the stored metrics, the files it writes, the
archive table read back with plain h5py, the figures, the claim rules on hand-made numbers, and
the errors. One small real archive (short Exp. I and Exp. II, UBF and WIN, both costs, two seeds,
plus one failed run) is shared by the module; the report is made with the simulator disabled.
"""

from __future__ import annotations

import csv
import math
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest

import ubfmpc.experiment
from ubfmpc import report as rp
from ubfmpc.archive import Archive, ArchiveError, list_runs, load_run
from ubfmpc.config import load_config, reference_of, resolved_dict
from ubfmpc.experiment import run_experiment
from ubfmpc.metrics import compute_metrics
from ubfmpc.paper import TABLE1, TABLE1_ORDER

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
# Exp. I shortened to one segment (2.2 s), Exp. II to a 1 s move and a 1.5 s hold; WIN with a
# 10-sample window keeps the 8 WIN runs at a few seconds in all.
EXP1 = ["reference.points=[[0,0,0],[0.08,0.05,0.1]]", "reference.segment_time=1.0"]
EXP2 = ["reference.hold=1.5", "reference.segment_time=1.0", "reference.lead_in=0.2"]
FAST = ["estimator.win.window=10"]
SEEDS = (0, 1)
#: The fixture's shortened experiments play the paper's settings (the defaults would exclude
#: them: their turning points and timing are not configs/exp1.yaml's).
PAPER = [
    resolved_dict(load_config(CONFIGS / "exp1.yaml", [*EXP1, *FAST])),
    resolved_dict(load_config(CONFIGS / "exp2.yaml", [*EXP2, *FAST])),
]


def make_report(*args, **kwargs):
    return rp.make_report(*args, paper_configs=PAPER, **kwargs)


STEMS = ("fig2-wireframe", "fig3-inputs", "fig4-outputs", "estimation-bands")


def _run(archive: Path, exp: str, overrides: list[str]) -> str:
    cfg = load_config(CONFIGS / f"{exp}.yaml", [*overrides, *FAST])
    result = run_experiment(cfg)
    metrics = compute_metrics(result, cfg.sampling_period, reference_of(cfg).hold_start)
    with Archive(archive, "a") as a:
        return a.add_run(result, config=resolved_dict(cfg), metrics=metrics)


def _no_simulation(*args, **kwargs):
    raise AssertionError("the report must not simulate")


@pytest.fixture(scope="module")
def archive(tmp_path_factory) -> dict:
    base = tmp_path_factory.mktemp("report")
    path = base / "sweep.h5"
    ids = {}
    for exp, ov in (("exp1", EXP1), ("exp2", EXP2)):
        for est in ("ubf", "win"):
            for cost in ("incf", "stcf"):
                for seed in SEEDS:
                    over = [*ov, f"estimator.kind={est}", f"controller.cost={cost}", f"seed={seed}"]
                    ids[(exp, est, cost, seed)] = _run(path, exp, over)
    # a run that fails at its first estimate: noise beyond the bound, empty intersections raise
    failed = _run(
        path,
        "exp1",
        [*EXP1, "sensor.noise_bound=[5e-3,5e-3,5e-3]", "estimator.ubf.on_empty=raise", "seed=9"],
    )
    return {"path": path, "ids": ids, "failed": failed, "base": base}


@pytest.fixture(scope="module")
def made(archive) -> tuple[rp.Report, Path, Path]:
    """The report of a copy of the archive, made with ``run_experiment`` disabled."""
    path = archive["base"] / "reported.h5"
    shutil.copy(archive["path"], path)
    out = archive["base"] / "out"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(ubfmpc.experiment, "run_experiment", _no_simulation)
        report = make_report(path, out)
    return report, path, out


# --------------------------------------------------------------------------- Table I
def _stored_rmse(path: Path) -> dict[tuple[str, str], np.ndarray]:
    """(estimator, cost) → (n, 3) rmse_y of the complete Exp. I runs, read independently."""
    out: dict[tuple[str, str], list[np.ndarray]] = {}
    for info in list_runs(path):
        if info.failed or info.name != "exp1":
            continue
        out.setdefault((info.estimator, info.cost), []).append(np.asarray(info.metrics["rmse_y"]))
    return {k: np.array(v) for k, v in out.items()}


def test_table1_is_mean_and_std_of_the_stored_metrics(made, archive):
    report, _, _ = made
    stored = _stored_rmse(archive["path"])
    rows = {(r["estimator"], r["cost"], r["output"]): r for r in report.table1_rows}
    assert [(r["estimator"], r["cost"]) for r in report.table1_rows[::3]] == list(TABLE1_ORDER)
    for combo in TABLE1_ORDER:
        values = stored[combo]
        assert values.shape == (len(SEEDS), 3)
        for i in range(3):
            row = rows[(*combo, i + 1)]
            assert row["n"] == len(SEEDS)
            assert row["mean"] == pytest.approx(np.mean(values[:, i]), rel=1e-12)
            assert row["std"] == pytest.approx(np.std(values[:, i], ddof=1), rel=1e-12)
            assert row["paper"] == TABLE1[combo][i]
            # magnitude as the paper's (docs/model.md): RMSE of ~1e-3 m with r = 1e-3 noise
            assert 2e-4 < row["mean"] < 5e-3


def test_table1_grid_puts_the_paper_beside_ours(made):
    report, _, _ = made
    header, body = report.table1_grid()
    assert header == ["i", "UBF & InCF", "UBF & StCF", "WIN & InCF", "WIN & StCF"]
    assert [r[0] for r in body] == ["1", "2", "3", "n"]
    assert body[0][1].endswith("(1.01)") and " ± " in body[0][1]
    assert body[2][4].endswith("(0.66)")
    assert body[3][1:] == [str(len(SEEDS))] * 4


def test_table1_files_exist_and_parse(made):
    report, _, out = made
    rows = {(r["estimator"], r["cost"], r["output"]): r for r in report.table1_rows}
    with open(out / "table1.csv", newline="", encoding="utf-8") as fh:
        parsed = list(csv.DictReader(fh))
    assert len(parsed) == len(rows)
    for rec in parsed:
        row = rows[(rec["estimator"], rec["cost"], int(rec["output"]))]
        assert float(rec["mean"]) == row["mean"]  # repr round-trips the float exactly
        assert float(rec["std"]) == row["std"]
        assert float(rec["paper"]) == row["paper"]
        assert int(rec["n"]) == row["n"]
        assert rec["unit"] == ("rad" if rec["output"] == "3" else "m")
    md = (out / "table1.md").read_text(encoding="utf-8").splitlines()
    assert md[0].startswith("| i | UBF & InCF | UBF & StCF | WIN & InCF | WIN & StCF |")
    assert len(md) == 2 + 4 and all(line.count("|") == 6 for line in md)
    tex = (out / "table1.tex").read_text(encoding="utf-8")
    assert r"\begin{tabular}{lrrrr}" in tex and r"\end{table}" in tex
    assert r"UBF \& InCF" in tex and r"\pm" in tex and "(1.01)" in tex
    assert tex.count(r"\\") == 5  # header, three outputs, n


def test_archive_table_matches_with_plain_h5py(made):
    report, path, _ = made
    with h5py.File(path, "r") as f:
        table = f["tables/table1"][()]
        runs_before = sorted(f["runs"])
    assert len(table) == len(report.table1_rows)
    for rec, row in zip(table, report.table1_rows, strict=True):
        assert rec["estimator"].decode() == row["estimator"]
        assert rec["cost"].decode() == row["cost"]
        assert rec["output"] == row["output"] and rec["n"] == row["n"]
        assert rec["mean"] == row["mean"] and rec["std"] == row["std"]
        assert rec["paper"] == row["paper"]
    # the only write: the runs are as they were
    assert len(runs_before) == 4 * 2 * len(SEEDS) + 1


# --------------------------------------------------------------------------- runs, figures, md
def test_failed_run_is_listed_and_excluded(made, archive):
    report, _, out = made
    assert archive["failed"] in {e.run_id for e in report.failed}
    assert archive["failed"] not in {e.run_id for e in report.runs}
    assert {e.run_id for e in report.runs} == set(archive["ids"].values())
    text = (out / "report.md").read_text(encoding="utf-8")
    failed_part = text.split("## Failed runs")[1]
    assert archive["failed"] in failed_part and "EmptyIntersectionError" in failed_part
    runs_part = text.split("## Runs used")[1].split("## Failed runs")[0]
    assert archive["failed"] not in runs_part
    for rid in archive["ids"].values():
        assert rid in runs_part


def test_runs_are_classified_by_their_stored_config(made, archive):
    report, _, _ = made
    by_id = {e.run_id: e for e in report.runs}
    for (exp, est, cost, seed), rid in archive["ids"].items():
        key = rp.group_key(by_id[rid])
        assert (key.experiment, key.estimator, key.cost, by_id[rid].seed) == (
            "I" if exp == "exp1" else "II",
            est,
            cost,
            seed,
        )


def test_every_figure_is_written_as_png_and_pdf(made):
    report, _, out = made
    assert {f for f in report.figures if not f.startswith("study-")} == set(STEMS)
    for stem in report.figures:
        png, pdf = out / f"{stem}.png", out / f"{stem}.pdf"
        assert report.figures[stem] == [png, pdf]
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert pdf.read_bytes()[:5] == b"%PDF-"
    assert not list(out.glob(".*tmp"))  # no temporary files left behind


def test_report_md_holds_table_claims_figures_and_provenance(made, archive):
    report, path, out = made
    text = (out / "report.md").read_text(encoding="utf-8")
    assert "| i | UBF & InCF |" in text
    for claim in report.claims:
        assert f"### ({claim.key})" in text and f"**{claim.verdict}**" in text
        assert claim.rule in text
    for stem in STEMS:
        assert f"]({stem}.png)" in text and f"({stem}.pdf)" in text
    assert str(path) in text
    commit = load_run(archive["path"], next(iter(archive["ids"].values()))).provenance.git_commit
    assert commit in text and report.provenance["runs_git_commits"]


# --------------------------------------------------------------------------- claims on the runs
def test_claims_are_checked_and_follow_their_rule(made):
    report, _, _ = made
    assert [c.key for c in report.claims] == ["a", "b", "c", "d", "e", "f"]
    # (f) needs the misspecified-bound study, which the fixture does not hold
    f = report.claims[-1]
    assert f.verdict == "cannot be checked" and "misspecified.yaml" in f.notes[0]
    rows = {(r["estimator"], r["cost"], r["output"]): r for r in report.table1_rows}
    for claim in report.claims[:-1]:
        assert claim.verdict != "cannot be checked", claim
        deciding = [c for c in claim.comparisons if c.decides]
        assert all(c.holds is not None for c in deciding)
        expected = "holds" if all(c.holds for c in deciding) else "does not hold"
        assert claim.verdict == expected
        for c in deciding:
            assert c.n_pairs == len(SEEDS) and c.paired
    # claim (b)'s numbers are Table I's
    b = report.claims[1]
    first = b.comparisons[0]  # InCF, y1, UBF vs WIN
    assert first.a.mean == rows[("ubf", "incf", 1)]["mean"]
    assert first.b.mean == rows[("win", "incf", 1)]["mean"]
    assert first.holds == (0.8 <= first.a.mean / first.b.mean <= 1.25)


# --------------------------------------------------------------------------- the rules, by hand
def _m(**values) -> dict:
    return {k: np.asarray(v, dtype=float) for k, v in values.items()}


def _groups(spec: dict) -> dict:
    """(experiment, estimator, cost) → {seed: metrics} as the rules consume them."""
    return {rp.GroupKey(*k): sorted(v.items()) for k, v in spec.items()}


def test_compare_pairs_seeds_and_counts_agreement():
    a = {0: 1.0, 1: 2.0, 2: 4.0}
    b = {0: 2.0, 1: 4.0, 2: 2.0, 3: 100.0}  # seed 3 has no partner
    c = rp.compare("x", "m", "<", ("A", a), ("B", b))
    assert c.paired and c.n_pairs == 3
    assert c.agree == pytest.approx(2 / 3)
    assert c.pair_ratio.mean == pytest.approx((0.5 + 0.5 + 2.0) / 3)
    assert c.pair_ratio.std == pytest.approx(np.std([0.5, 0.5, 2.0], ddof=1))
    assert c.a.mean == pytest.approx(7 / 3) and c.b.mean == pytest.approx(27.0)
    assert c.holds  # decided on the means: 7/3 < 27
    unpaired = rp.compare("x", "m", ">", ("A", {0: 3.0, 1: 5.0}), ("B", {7: 4.0}))
    assert not unpaired.paired and unpaired.n_pairs == 2 and unpaired.agree == 0.5
    assert unpaired.holds is False  # equal means (4 and 4) do not satisfy a strict ">"
    assert rp.compare("x", "m", ">", ("A", {0: 3.0, 1: 5.5}), ("B", {7: 4.0})).holds is True


def test_compare_without_a_side_cannot_decide():
    c = rp.compare("x", "m", "<", ("UBF", {0: 1.0}), ("WIN", {}))
    assert c.holds is None and c.missing == "WIN" and c.n_pairs == 0
    assert math.isnan(c.agree)


def test_stat_uses_the_sample_std_and_drops_nan():
    st = rp.Stat.of([1.0, 2.0, math.nan, 3.0])
    assert (st.mean, st.n) == (2.0, 3) and st.std == pytest.approx(1.0)
    one = rp.Stat.of([5.0])
    assert one.mean == 5.0 and math.isnan(one.std) and one.n == 1
    assert rp.Stat.of([]).n == 0


def test_claim_a_smoother_control():
    smooth, rough = _m(du_rms=[1, 1, 1, 1]), _m(du_rms=[3, 3, 3, 3])
    both = {
        ("I", "ubf", "incf"): {0: smooth, 1: smooth},
        ("I", "win", "incf"): {0: rough, 1: rough},
        ("I", "ubf", "stcf"): {0: smooth},
        ("I", "win", "stcf"): {0: rough},
    }
    claim = rp.claim_smoother_control(_groups(both))
    assert claim.verdict == "holds" and not claim.notes
    assert claim.comparisons[0].ratio_of_means == pytest.approx(1 / 3)
    swapped = {**both, ("I", "ubf", "stcf"): {0: rough}, ("I", "win", "stcf"): {0: smooth}}
    assert rp.claim_smoother_control(_groups(swapped)).verdict == "does not hold"
    # the mean over the four inputs decides (3.25 > 3), though three inputs are smoother
    mixed = {("I", "ubf", "incf"): {0: _m(du_rms=[0, 0, 0, 13])}, ("I", "win", "incf"): {0: rough}}
    assert rp.claim_smoother_control(_groups(mixed)).verdict == "does not hold"
    # only StCF present: decided on StCF, InCF named as not checked
    stcf_only = {k: v for k, v in both.items() if k[2] == "stcf"}
    partial = rp.claim_smoother_control(_groups(stcf_only))
    assert partial.verdict == "holds (partial: 1 of 2 comparisons could be made)"
    assert len(partial.notes) == 1 and "InCF" in partial.notes[0]
    # no WIN at all, or only Exp. II runs: cannot be checked
    no_win = {k: v for k, v in both.items() if k[1] == "ubf"}
    assert rp.claim_smoother_control(_groups(no_win)).verdict == "cannot be checked"
    exp2 = {("II", k[1], k[2]): v for k, v in both.items()}
    assert rp.claim_smoother_control(_groups(exp2)).verdict == "cannot be checked"
    assert rp.claim_smoother_control({}).verdict == "cannot be checked"


def _rmse_groups(
    ubf: list[float], win: list[float], exp: str = "I", ubf_true: list[float] | None = None
) -> dict:
    """Both costs with the same numbers; the noise-free RMSE equal to the measured one unless
    ``ubf_true`` says otherwise for UBF."""
    ubf_m = _m(rmse_y=ubf, rmse_y_true=ubf if ubf_true is None else ubf_true)
    return _groups(
        {(exp, "ubf", c): {0: ubf_m} for c in ("incf", "stcf")}
        | {(exp, "win", c): {0: _m(rmse_y=win, rmse_y_true=win)} for c in ("incf", "stcf")}
    )


def test_claim_b_comparable_rmse_uses_the_stated_tolerance():
    assert rp.TOLERANCE == (0.8, 1.25)
    assert rp.claim_comparable_rmse(_rmse_groups([1.0, 1.0, 1.0], [1.1, 0.9, 1.0])).verdict == (
        "holds"
    )
    # the bounds belong to the interval: 0.8 and 1.25 are still comparable
    edge = rp.claim_comparable_rmse(_rmse_groups([0.8, 1.25, 1.0], [1.0, 1.0, 1.0]))
    assert edge.verdict == "holds"
    # one output out of tolerance (ψ 30 % larger) breaks the claim, measured and noise-free
    out = rp.claim_comparable_rmse(_rmse_groups([1.0, 1.0, 1.3], [1.0, 1.0, 1.0]))
    assert out.verdict == "does not hold"
    assert [c.holds for c in out.comparisons] == [True, True, False] * 4
    assert len(out.comparisons) == 12


def test_claim_b_is_judged_on_the_noise_free_output_too():
    """Comparable measured RMSE (the noise floor in every cell) but UBF's noise-free ψ RMSE half
    of WIN's: the claim does not hold, and the failing comparisons are the noise-free ones."""
    b = rp.claim_comparable_rmse(
        _rmse_groups([1.0, 1.0, 1.0], [1.0, 1.0, 1.0], ubf_true=[1.0, 1.0, 0.5])
    )
    assert b.verdict == "does not hold"
    failed = [c for c in b.comparisons if not c.holds]
    assert failed and all(c.metric.startswith("rmse_y_true") for c in failed)
    assert all("noise-free" in c.what for c in failed)
    assert "noise-free output C x" in b.rule and "eq. 31" in b.rule


def test_claim_c_incf_larger_on_outputs_1_and_2_only():
    def groups(incf: list[float], stcf: list[float]) -> dict:
        return _groups(
            {("I", e, "incf"): {0: _m(rmse_y=incf), 1: _m(rmse_y=incf)} for e in ("ubf", "win")}
            | {("I", e, "stcf"): {0: _m(rmse_y=stcf), 1: _m(rmse_y=stcf)} for e in ("ubf", "win")}
        )

    # ψ (output 3) smaller with InCF does not matter: the claim is about outputs 1–2
    claim = rp.claim_incf_larger_rmse(groups([1.0, 0.9, 0.5], [0.7, 0.7, 0.7]))
    assert claim.verdict == "holds" and len(claim.comparisons) == 4
    assert all(c.agree == 1.0 and c.n_pairs == 2 for c in claim.comparisons)
    assert rp.claim_incf_larger_rmse(groups([1.0, 0.6, 0.5], [0.7, 0.7, 0.7])).verdict == (
        "does not hold"
    )
    only_ubf = {k: v for k, v in groups([1, 1, 1], [0.5, 0.5, 0.5]).items() if k.estimator == "ubf"}
    partial = rp.claim_incf_larger_rmse(only_ubf)
    assert partial.verdict == "holds (partial: 2 of 4 comparisons could be made)"
    assert len(partial.notes) == 2  # WIN y1, y2 not checked


def test_claim_d_decided_by_hold_std_with_p2p_supporting():
    def groups(ubf_std, win_std, ubf_p2p, win_p2p) -> dict:
        g = {}
        for c in ("incf", "stcf"):
            g[("II", "ubf", c)] = {0: _m(hold_std=ubf_std, hold_p2p=ubf_p2p)}
            g[("II", "win", c)] = {0: _m(hold_std=win_std, hold_p2p=win_p2p)}
        return _groups(g)

    good = rp.claim_better_stabilisation(groups([1, 1, 9], [2, 2, 2], [5, 5, 5], [9, 9, 9]))
    assert good.verdict == "holds"
    assert sum(c.decides for c in good.comparisons) == 4  # 2 costs × outputs 1–2
    # p2p going the other way is shown but does not decide
    p2p_bad = rp.claim_better_stabilisation(groups([1, 1, 1], [2, 2, 2], [9, 9, 9], [5, 5, 5]))
    assert p2p_bad.verdict == "holds"
    assert [c.holds for c in p2p_bad.comparisons if not c.decides] == [False] * 4
    assert rp.claim_better_stabilisation(
        groups([3, 1, 1], [2, 2, 2], [1] * 3, [2] * 3)
    ).verdict == ("does not hold")
    # NaN hold metrics (a run without a hold) count as missing
    nan = [math.nan] * 3
    assert rp.claim_better_stabilisation(groups(nan, [2] * 3, nan, [2] * 3)).verdict == (
        "cannot be checked"
    )
    # Exp. I runs do not enter claim (d)
    exp1 = {
        rp.GroupKey("I", k.estimator, k.cost): v
        for k, v in groups([1] * 3, [2] * 3, [1] * 3, [2] * 3).items()
    }
    assert rp.claim_better_stabilisation(exp1).verdict == "cannot be checked"


# --------------------------------------------------------------------------- skips and errors
def _subset(source: Path, dest: Path, keep) -> None:
    """Copy the complete runs of ``source`` for which ``keep(StoredRun)`` into a new archive."""
    with Archive(source, "r") as src, Archive(dest, "w") as out:
        for rid in src.run_ids():
            stored = src.load_run(rid)
            if keep(stored):
                out.add_run(stored.result, config=stored.config, metrics=stored.metrics)


def test_figures_and_claims_skip_when_runs_are_missing(archive, tmp_path):
    path = tmp_path / "ubf-only.h5"
    _subset(
        archive["path"],
        path,
        lambda s: (
            s.result.status == "complete"
            and s.result.name == "exp1"
            and s.result.estimator == "ubf"
        ),
    )
    report = make_report(path, tmp_path / "out", formats=("csv",))
    paper_figures = {f for f in report.figures if not f.startswith("study-")}
    assert paper_figures == {"fig2-wireframe", "fig3-inputs", "estimation-bands"}
    assert any(n.startswith("fig4-outputs skipped") for n in report.notes)
    assert any("Fig. 3 lacks WIN & StCF, WIN & InCF" in n for n in report.notes)
    verdicts = {c.key: c.verdict for c in report.claims}
    assert verdicts["a"] == verdicts["b"] == verdicts["d"] == "cannot be checked"
    assert verdicts["c"] != "cannot be checked"
    rows = {(r["estimator"], r["cost"]): r for r in report.table1_rows}
    assert rows[("win", "incf")]["n"] == 0 and math.isnan(rows[("win", "incf")]["mean"])
    written = sorted(
        p.name for p in (tmp_path / "out").iterdir() if p.suffix in (".md", ".csv", ".tex")
    )
    assert written == ["report.md", "study.csv", "study.md", "table1.csv"]  # formats=("csv",)
    assert "fig4-outputs skipped" in (tmp_path / "out" / "report.md").read_text(encoding="utf-8")


def test_extra_variants_get_their_own_columns(archive, tmp_path):
    path = tmp_path / "joint.h5"
    _subset(
        archive["path"], path, lambda s: s.result.name == "exp1" and s.result.status == "complete"
    )
    _run(path, "exp1", [*EXP1, "estimator.ubf.update=joint", "seed=0"])
    _run(path, "exp1", [*EXP1, "estimator.kind=kf", "controller.cost=stcf", "seed=0"])
    report = make_report(path, tmp_path / "out", formats=())
    header, body = report.table1_grid()
    assert header[5:] == ["UBF joint & InCF", "KF & StCF"]
    assert body[3][5:] == ["1", "1"]
    extra = [r for r in report.table1_rows if r["estimator"] in ("ubf-joint", "kf")]
    assert len(extra) == 6 and all(math.isnan(r["paper"]) for r in extra)
    assert all(r["n"] == 1 and math.isnan(r["std"]) for r in extra)
    # the joint UBF is not the paper's UBF: claims keep comparing ubf (paper update) with win
    assert report.claims[0].comparisons[0].a.n == len(SEEDS)


def test_missing_or_foreign_archive_raises_archive_error(tmp_path):
    with pytest.raises(ArchiveError, match="no such file"):
        rp.make_report(tmp_path / "nope.h5", tmp_path / "out")
    foreign = tmp_path / "foreign.h5"
    with h5py.File(foreign, "w") as f:
        f["x"] = 1
    with pytest.raises(ArchiveError, match="not a ubfmpc archive"):
        rp.make_report(foreign, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_archive_without_complete_runs_is_a_report_error(archive, tmp_path):
    path = tmp_path / "failed-only.h5"
    with Archive(archive["path"], "r") as src, Archive(path, "w") as out:
        stored = src.load_run(archive["failed"])
        out.add_run(stored.result, config=stored.config, metrics=stored.metrics)
    with pytest.raises(rp.ReportError, match="none complete"):
        make_report(path, tmp_path / "out")
    empty = tmp_path / "empty.h5"
    Archive(empty, "w").close()
    with pytest.raises(rp.ReportError, match="no runs"):
        rp.make_report(empty, tmp_path / "out")
    assert issubclass(rp.ReportError, ValueError)


def test_unwritable_out_dir_fails_before_writing_anything(archive, tmp_path):
    path = tmp_path / "copy.h5"
    shutil.copy(archive["path"], path)
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    for out in (blocker, blocker / "sub"):
        with pytest.raises(rp.ReportError, match="a-file"):
            make_report(path, out)
    with h5py.File(path, "r") as f:
        assert "tables" not in f  # the archive was not touched either
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a-file", "copy.h5"]
    with pytest.raises(rp.ReportError, match="formats"):
        make_report(path, tmp_path / "out", formats=("html",))


def test_fig3_window_centres_on_the_largest_input_activity(archive):
    result = load_run(archive["path"], archive["ids"][("exp1", "win", "incf", 0)]).result
    calm = result.u.copy()
    burst = result.u.copy()
    k = 120  # a step while the reference moves (t = 1.2 s: mid-segment)
    assert np.any(result.w[k + 1] != result.w[k])
    burst[k - 5 : k + 5, 1] += np.array([1.0, -1.0] * 5)
    from dataclasses import replace

    t0, t1 = rp.fig3_window([replace(result, u=calm), replace(result, u=burst)], width=0.5)
    assert t1 - t0 == pytest.approx(0.5)
    assert t0 <= result.t[k] <= t1


def test_runs_off_the_papers_settings_are_never_pooled_into_table_1(archive, tmp_path):
    """A UBF & InCF run at another horizon is not one of Table I's replicates: it stays out of
    Table I (n = the seeds at the paper's settings) and forms its own group of the study."""
    path = tmp_path / "pooled.h5"
    _subset(
        archive["path"],
        path,
        lambda s: s.result.name == "exp1" and s.result.status == "complete",
    )
    _run(path, "exp1", [*EXP1, "controller.horizon=5", "seed=5"])  # UBF & InCF, another N
    report = make_report(path, tmp_path / "out", formats=(), table_in_archive=False)
    assert report.table1_rows[0]["n"] == len(SEEDS)
    assert "controller.horizon" in report.study.axes
    by_n = [r for r in report.study_rows if r["metric"] == "rmse_y" and r["component"] == "x_TCP"]
    assert {r["controller.horizon"] for r in by_n} == {5, 10}
    assert sum(r["n"] for r in by_n if r["controller.horizon"] == 5) == 1
    with h5py.File(path, "r") as f:
        assert "tables" not in f  # table_in_archive=False: the archive is only read


def test_claim_e_increment_penalty_within_the_band():
    def groups(incf_du, incf_rmse) -> dict:
        base = _m(du_rms=[1.0] * 4, rmse_y=[1.0, 1.0, 1.0])
        other = _m(du_rms=[incf_du] * 4, rmse_y=incf_rmse)
        return _groups(
            {("I", e, "stcf"): {0: base} for e in ("ubf", "win")}
            | {("I", e, "incf"): {0: other} for e in ("ubf", "win")}
        )

    assert rp.claim_incf_no_influence(groups(1.1, [1.2, 0.9, 1.0])).verdict == "holds"
    # the paper's own Table I: InCF 46 % above StCF on x — outside the ≈ band
    claim = rp.claim_incf_no_influence(groups(1.0, [1.46, 1.3, 1.0]))
    assert claim.verdict == "does not hold" and "Table I" in claim.notes[-1]


def test_claim_f_from_the_misspecified_bound_study():
    def m(rmse, enc, r_hat=None):
        out = _m(rmse_y=[rmse] * 3, enclosure_rate=[enc] * 3 + [0.5] * 3)
        return out if r_hat is None else {**out, **_m(r_hat_ratio=[r_hat] * 3)}

    cells = [(r, rho) for r in (0.5, 1.0, 2.0) for rho in (0.1, 1.0)]
    seeds = (0, 1)
    win = {("win", *c): [(s, m(1.0, 0.98, 0.93)) for s in seeds] for c in cells}
    # UBF: its box breaks where r is too small, its tracking where ρ is
    ubf = {("ubf", *c): [(s, m(2.0 if c[1] < 1 else 1.0, 0.2 if c[0] < 1 else 1.0))
                         for s in seeds] for c in cells}  # fmt: skip
    claim = rp.claim_unknown_bounds({**win, **ubf}, [0, 1, 2])
    assert claim.verdict == "holds"
    assert any("cannot show" in n and "ρ̂ = θ ρ̄" in n for n in claim.notes)
    deciding = {c.what.split(":")[0] for c in claim.comparisons if c.decides}
    assert deciding == {"WIN, mean rmse_y", "WIN, enclosure of the measured states"} | {
        f"WIN's r̂ / true bound at r = {r:g}×, ρ = {rho:g}×" for r, rho in cells
    }
    # UBF as robust in tracking as WIN: the claim holds for the estimate only
    ubf_calm = {k: [(s, m(1.0, v[0][1]["enclosure_rate"][0])) for s, _ in v]
                for k, v in ubf.items()}  # fmt: skip
    assert rp.claim_unknown_bounds({**win, **ubf_calm}, [0, 1, 2]).verdict == (
        "holds (partial: for the estimate, not for tracking)"
    )
    # WIN's bound estimate off the truth: the paper's reason fails
    off = {**win, ("win", 2.0, 1.0): [(s, m(1.0, 0.98, 1.6)) for s in seeds]}
    assert rp.claim_unknown_bounds({**off, **ubf}, [0, 1, 2]).verdict == "does not hold"
    worse = {**win, ("win", 2.0, 0.1): [(s, m(1.5, 0.98, 0.93)) for s in seeds]}
    assert rp.claim_unknown_bounds({**worse, **ubf}, [0, 1, 2]).verdict == "does not hold"
    assert rp.claim_unknown_bounds({}, [0, 1, 2]).verdict == "cannot be checked"


def test_non_finite_metrics_are_counted_and_said(archive, tmp_path):
    path = tmp_path / "nan.h5"
    shutil.copy(archive["path"], path)
    rid = archive["ids"][("exp1", "ubf", "incf", 0)]
    with h5py.File(path, "a") as f:
        del f[f"runs/{rid}/metrics/rmse_y"]
        f[f"runs/{rid}"].create_dataset("metrics/rmse_y", data=np.array([np.nan, 1e-3, np.inf]))
    report = make_report(path, tmp_path / "out", formats=(), table_in_archive=False)
    assert any(n.startswith("1 run(s) hold NaN or ±inf in rmse_y") for n in report.notes)
    row = next(r for r in report.table1_rows if (r["estimator"], r["cost"], r["output"])
               == ("ubf", "incf", 1))  # fmt: skip
    assert row["n"] == len(SEEDS) - 1  # the NaN is left out, and n says so
