"""``aif-cmab run --log``, ``log``, ``fit`` and ``ope`` end to end on a tiny run, and their one-line refusals."""

import numpy as np
import pytest
import xarray as xr

from evaluation.cli import main


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    folder = tmp_path_factory.mktemp("logs")
    argv = ["run", "--instance", "gaussian", "--runs", "3", "--steps", "20", "--policies", "aif,egreedy,ts"]
    assert main(argv + ["--out", str(folder / "r.nc"), "--log", str(folder / "logs"), "--quiet"]) == 0
    return folder


def test_run_writes_a_log_per_policy_that_fit_and_ope_read(logged, capsys):
    logs = logged / "logs"
    assert sorted(p.name for p in logs.iterdir()) == ["aif.nc", "egreedy.nc", "ts.nc"]
    assert main(["log", "show", str(logs / "aif.nc")]) == 0
    assert "3 runs x 20 steps, 10 sites" in capsys.readouterr().out
    out = logged / "fit"
    assert main(["fit", str(logs / "aif.nc"), "--warmup", "100", "--samples", "100", "--out", str(out), "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "gamma" in text and "p_target" in text and "most probable target" in text
    tree = xr.open_datatree(out / "fit.nc")
    assert tree["posterior"]["gamma"].shape == (2, 100, 1) and (out / "fit.png").stat().st_size > 0
    ope = logged / "ope"
    assert (
        main(["ope", str(logs / "egreedy.nc"), "--policy", "aif:gamma=10", "--policy", "ts", "--policy-draws", "16", "--out", str(ope)])
        == 0
    )
    text = capsys.readouterr().out
    assert "aif:gamma=10" in text and "truth" in text and "realised regret" in text
    ds = xr.open_dataset(ope / "ope.nc")
    assert ds["value"].dims == ("policy", "estimator") and np.all(np.isfinite(ds["truth"].values))


def test_a_csv_log_converts_and_fits(tmp_path, capsys):
    rng = np.random.default_rng(0)
    rows = ["step,site,chosen,outcome,propensity,x0"]
    for t in range(12):
        chosen = rng.integers(3)
        for k in range(3):
            outcome = rng.choice(["a", "b"]) if k == chosen else ""
            rows.append(f"{t},{k},{int(k == chosen)},{outcome},{1 / 3:.17f},{rng.normal():.4f}")
    csv = tmp_path / "log.csv"
    csv.write_text("\n".join(rows) + "\n")
    log = tmp_path / "log.nc"
    assert main(["log", "convert", str(csv), "--labels", "a,b", "--target", "b", "--out", str(log)]) == 0
    assert "1 runs x 12 steps, 3 sites, 1 features" in capsys.readouterr().out
    assert main(["ope", str(log), "--policy", "egreedy", "--out", str(tmp_path / "ope")]) == 0
    assert "n/a" in capsys.readouterr().out  # no truth without a simulator
    fit = tmp_path / "fit"
    assert main(["fit", str(log), "--prior", "dirichlet", "--warmup", "100", "--samples", "100", "--out", str(fit), "--quiet"]) == 0
    assert "most preferred label" in capsys.readouterr().out and (fit / "fit.nc").exists()


def test_a_csv_log_of_label_indices_converts_and_a_repeated_column_is_refused(tmp_path):
    """Indices in the outcome column, empty at the sites not chosen (as the format asks): pandas read them as floats,
    and "1.0" was refused as an unknown label."""
    from evaluation.logs.csv_log import log_from_csv

    rows = ["step,site,chosen,outcome,target,x0", "0,0,1,1,0,0.5", "0,1,0,,0,0.2", "1,0,0,,1,0.1", "1,1,1,2,1,0.3"]
    csv = tmp_path / "log.csv"
    csv.write_text("\n".join(rows) + "\n")
    log = log_from_csv(csv, labels=["a", "b", "c"])
    np.testing.assert_array_equal(log["observed"].values, [[1, 2]])
    np.testing.assert_array_equal(log["choice"].values, [[0, 1]])
    np.testing.assert_array_equal(log["preference"].values.argmax(-1), [[0, 1]])
    csv.write_text("step,site,chosen,outcome,x0,x0\n0,0,1,a,0.5,1\n0,1,0,,0.2,1\n")  # pandas took the second x0 as x0.1
    with pytest.raises(ValueError, match="column\\(s\\) x0 appear more than once in the header"):
        log_from_csv(csv, labels=["a", "b"], target="a")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["log", "convert", "{folder}/none.csv", "--labels", "a", "--out", "{folder}/x.nc"], "--labels names 1 label(s)"),
        (["log", "convert", "{folder}/none.csv", "--labels", "a,b,a", "--out", "{folder}/x.nc"], "--labels lists a twice"),
        (["fit", "{logs}/aif.nc", "--warmup", "0"], "--warmup must be"),
        (["fit", "{logs}/aif.nc", "--prior-var", "-1"], "--prior-var must be positive"),
        (["fit", "{logs}/aif.nc", "--model", "logistic_arm"], "cannot tell one preference"),
        (["fit", "{logs}/aif.nc", "--backend", "magic"], "unknown back-end"),
        (["fit", "{logs}/aif.nc", "--prior", "dirichlet", "--concentration", "1,2,3"], "for a log over 14 labels"),
        (["fit", "{logs}/aif.nc", "--prior", "dirichlet", "--concentration", "-1"], "must be positive and finite"),
        (["fit", "{folder}/r.nc"], "marked as a results file"),
        (["fit", "{folder}/missing.nc"], "no such decision log"),
        (["ope", "{logs}/ts.nc", "--policy", "aif"], "recorded no propensities"),
        (["ope", "{logs}/aif.nc", "--policy", "nope"], "unknown policy"),
        (["ope", "{logs}/aif.nc", "--policy", "aif:gama=3"], "--policy aif:gama=3"),
        (["ope", "{logs}/aif.nc", "--policy", "aif", "--policy", "aif"], "repeated"),
        (["log", "convert", "{folder}/none.csv", "--labels", "a,b", "--out", "{folder}/x.nc"], "no such CSV log"),
        (["log", "convert", "{folder}/r.nc", "--labels", "a,b", "--p-target", "1.5", "--out", "{folder}/x.nc"], "--p-target must be"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(logged, capsys, argv, message):
    argv = [a.format(folder=logged, logs=logged / "logs") for a in argv]
    out = logged / "refused"
    if argv[0] in ("fit", "ope"):
        argv += ["--out", str(out)]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert not out.exists() and not (logged / "x.nc").exists()
