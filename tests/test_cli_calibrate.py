import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from graindem.cli import build_parser, main, register_subcommand

EXAMPLE = Path(__file__).resolve().parent.parent / "examples" / "zhoumai22"


@pytest.fixture(scope="module")
def outputs(tmp_path_factory):
    out = tmp_path_factory.mktemp("calib")
    assert main(["calibrate", str(EXAMPLE), "--out", str(out)]) == 0
    return out


def test_outputs_written(outputs):
    for name in ("reproduction.csv", "reproduction.json", "results.json", "published/anova_table5.csv",
                 "published/rsm_contours.png", "published/size_effect_eq3.png", "synthetic/probability_plots.png",
                 "synthetic/drop_weight_gamma.png", "synthetic/repose_fit.png"):
        assert (outputs / name).stat().st_size > 0, name
    meta = json.loads((outputs / "reproduction.json").read_text())["meta"]
    assert len(meta["inputs_sha256"]) == 64 and meta["graindem_version"]
    assert not list(outputs.rglob("*.tmp"))


def test_eq15_coefficients_against_independent_least_squares(outputs):
    t4 = pd.read_csv(EXAMPLE / "published" / "box_behnken_aor.csv")
    c1, c2, c3 = (t4[c].to_numpy() for c in ("restitution_c1", "static_friction_c2", "rolling_friction_c3"))
    X = np.column_stack([np.ones(len(t4)), c1, c2, c3, c1 * c2, c1 * c3, c2 * c3, c1**2, c2**2, c3**2])
    beta = np.linalg.lstsq(X, t4["angle_deg"].to_numpy(), rcond=None)[0]
    table = pd.read_csv(outputs / "reproduction.csv")
    b3 = table[table.quantity == "coefficient b3 (c3)"].iloc[0]
    assert b3["graindem"] == pytest.approx(beta[3], rel=1e-8)
    assert not b3["reproduces"]          # Eq 15 prints 29.27 for a fitted 292.5


def test_sections_kept_apart_and_known_outcomes(outputs):
    table = pd.read_csv(outputs / "reproduction.csv")
    assert set(table.section) == {"published data", "synthetic data"}
    row = lambda q: table[table.quantity == q].iloc[0]  # noqa: E731
    assert row("experimental angle of repose, mean")["graindem"] == pytest.approx(29.9799)
    assert row("weighted E50 (arithmetic, printed weights)")["graindem"] == pytest.approx(
        0.15 * 2710.97 + 0.28 * 2120.32 + 0.32 * 1965.70 + 0.25 * 1804.21)
    assert row("impact energy Ek (e = 1)")["graindem"] == pytest.approx(0.032 * 9.8 * 0.03 / 0.035e-3)
    assert row("relative error, fracture force")["reproduces"]
    synthetic = table[table.section == "synthetic data"]
    assert synthetic[synthetic.quantity == "damage coefficient gamma"]["graindem"].iloc[0] == pytest.approx(5, abs=0.5)


def test_bad_study_errors_name_the_field(tmp_path, capsys):
    (tmp_path / "calibrate.toml").write_text('[published]\nresults = "nope.toml"\n')
    assert main(["calibrate", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "[published] results" in err and "nope.toml" in err and "file not found" in err
    assert main(["calibrate", str(tmp_path / "missing")]) == 2
    assert "no calibrate.toml" in capsys.readouterr().err


def test_subcommands_can_be_registered():
    register_subcommand("dummy-test", lambda sub: sub.add_parser("dummy-test").set_defaults(func=lambda a: 0))
    assert build_parser().parse_args(["dummy-test"]).command == "dummy-test"
    with pytest.raises(ValueError, match="already registered"):
        register_subcommand("calibrate", lambda sub: None)
