"""`graindem study` refuses a bad setting of any stage it will run before the first stage starts."""
import math
import re

import cloudpickle
import pytest

from graindem.cli import main
from graindem.study import STAGES, StudyContext, check_study_file, load_study_file, run_study_file
from graindem.study_settings import SETTINGS
from test_study import LAB, run_quick_study

cloudpickle.register_pickle_by_value(__import__(__name__))

# name -> (text of examples/zhoumai22/study.toml, what it becomes, the message that refuses it)
CHANGES = {
    "verification replicates": ("replicates = 5 ", "replicates = -2 ",
                                "[verification] replicates = -2; allowed: int in [1, 100]"),
    "mill replicates": ("replicates = 3\n\n[mill.experiment.mill]", 'replicates = "x"\n\n[mill.experiment.mill]',
                        "[mill] replicates = 'x'; allowed: int in [1, 100]"),
    "compression speed": ('speed = "15 mm/min"', 'speed = "0 mm/min"',
                          ("the compression stage's compression runs would refuse their config "
                           "([compression.experiment], [wheat], [wall]): compression.speed = '0 mm/min' is out of "
                           "range; allowed: (")),
    "mill gap": ('gap = "1.75 mm"', 'gap = "-1 mm"',
                 ("the mill stage's roller_mill runs would refuse their config ([mill.experiment], [wheat], "
                  "[wall]): mill.gap = '-1 mm' is out of range; allowed: [0, 50] mm")),
    "confidence": ("confidence = 0.95", "confidence = 1.5", "[doe] confidence = 1.5; allowed: float in (0, 1)"),
    "target": ('target = "lab"', 'target = "lba"', "[doe] target = 'lba'; allowed: 'lab' or float in (0, 90)"),
    "tavares a": ("a = 0.50", "a = 0", "[tavares] a = 0; allowed: float in (0, 1]"),
    "experimental grain": ('experimental_grain = "median"', 'experimental_grain = "C9-99"',
                           "[compression] experimental_grain = 'C9-99'; allowed: 'median' or one of C1-01, "),
    "ranges": ("[0.02, 0.06]]", "[0.06, 0.02]]",
               "[doe] ranges = [[0.2, 0.6], [0.25, 0.45], [0.06, 0.02]]; allowed: a list of 3 [low, high] pairs"),
    "wheat density": ('density = "3050 kg/m^3"', 'density = "0 kg/m^3"',
                      "wheat.density = '0 kg/m^3' is out of range; allowed: (1, 30000] kg/m^3"),
}


def study_with(folder, *changes):
    """The bundled study, its lab folder made absolute, with each (old, new) text change made once."""
    text = (LAB / "study.toml").read_text().replace('lab = "."', f'lab = "{LAB.as_posix()}"')
    for old, new in changes:
        assert old in text, old
        text = text.replace(old, new, 1)
    path = folder / "study.toml"
    path.write_text(text)
    return path


@pytest.fixture
def runs(tmp_path):
    """A runner for the study that leaves a file for each run it is asked for (it would be called in
    worker processes), and the folder of those files."""
    calls = tmp_path / "calls"
    calls.mkdir()

    def runner(kind, params, seed):
        (calls / f"{kind}-{seed}").touch()
        return {}

    return runner, calls


def refused(message, call):
    """call() raises a ValueError carrying `message` word for word."""
    with pytest.raises(ValueError, match=re.escape(message)):
        call()


@pytest.mark.parametrize("change", CHANGES)
def test_a_bad_setting_of_any_stage_is_refused_before_the_first_runs(tmp_path, runs, change):
    runner, calls = runs
    old, new, message = CHANGES[change]
    path, out = study_with(tmp_path, (old, new)), tmp_path / "out"
    with pytest.raises(ValueError) as err:
        run_study_file(path, out=out, n_workers=1, runner=runner, progress=False, log=lambda _: None)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value)
    assert not list(calls.iterdir())          # no simulation was run
    assert not (out / "stages").exists() and not (out / "lab").exists()   # nor the lab stage


def test_a_bad_quick_override_is_refused_in_quick_mode(tmp_path, runs):
    runner, calls = runs
    path = study_with(tmp_path, ("verification = { replicates = 2 }", "verification = { replicates = 0 }"))
    refused("[verification] replicates = 0; allowed: int in [1, 100] (the value of [quick] verification.replicates)",
            lambda: run_study_file(path, quick=True, out=tmp_path / "out", n_workers=1, runner=runner,
                                   progress=False, log=lambda _: None))
    assert not list(calls.iterdir()) and not (tmp_path / "out" / "stages").exists()
    check_study_file(path, quick=False, out=tmp_path / "out")   # the full study takes 5 replicates


@pytest.mark.parametrize("old, new, message", [
    ("experiment = { quick = 0.1 }", "experiment = { quick = 3 }",
     "quick = 3: allowed true, false or a scale in (0, 1]"),
    ("spheres_per_grain = 3", "spheres_per_grain = 30", "grains.spheres_per_grain = 30 is out of range"),
])
def test_a_bad_quick_override_of_an_experiment_is_refused_in_quick_mode(tmp_path, old, new, message):
    path = study_with(tmp_path, (old, new))
    refused(message, lambda: check_study_file(path, quick=True, out=tmp_path / "out"))
    check_study_file(path, quick=False, out=tmp_path / "out")


@pytest.mark.parametrize("change, reads, ignores", [
    ("verification replicates", "verify", "tavares"), ("mill gap", "mill", "compression"),
    ("experimental grain", "compression", "mill"), ("confidence", "solve", "rsm"), ("tavares a", "tavares", "verify"),
    ("ranges", "rsm", "tavares"), ("wheat density", "mill", "solve"),
])
def test_only_one_stage_checks_what_that_stage_reads(tmp_path_factory, tmp_path, change, reads, ignores):
    _, out, _ = run_quick_study(tmp_path_factory)   # stored results of every stage, for --only
    old, new, message = CHANGES[change]
    path = study_with(tmp_path, (old, new))
    refused(message, lambda: check_study_file(path, only=reads, out=out))
    check_study_file(path, only=ignores, out=out)


@pytest.mark.parametrize("quick", [False, True])
def test_the_bundled_study_passes_the_checks(tmp_path, quick):
    check_study_file(LAB / "study.toml", quick=quick, out=tmp_path / "out")


def test_a_stage_reads_only_the_settings_it_declares(tmp_path):
    """What the checks before the study see of a stage is what it declares: reading more stops it."""
    path = LAB / "study.toml"
    ctx = StudyContext(path, load_study_file(path), tmp_path)
    ctx.running = next(s for s in STAGES if s.name == "tavares")
    assert ctx.value("tavares.a") == 0.5 and ctx.seed == 2024
    with pytest.raises(RuntimeError, match="stage tavares reads mill.replicates without declaring it"):
        ctx.value("mill.replicates")


@pytest.mark.parametrize("name, value, shown", [
    ("verification.replicates", math.inf, "inf"), ("verification.replicates", 2.5, "2.5"),
    ("verification.replicates", True, "True"), ("doe.confidence", math.nan, "nan"), ("doe.confidence", 0, "0"),
    ("study.seed", "7", "'7'"),
])
def test_a_setting_refuses_what_is_no_number_of_its_range(name, value, shown):
    setting = SETTINGS[name]
    refused(f"s.toml: [{setting.section}] {setting.key} = {shown}; allowed: {setting.allowed()}",
            lambda: setting.read("s.toml", {setting.key: value}))


def test_a_missing_setting_takes_its_default_or_is_refused():
    assert SETTINGS["doe.confidence"].read("s.toml", {}) == 0.95
    refused("s.toml: [verification] replicates is missing; allowed: int in [1, 100]",
            lambda: SETTINGS["verification.replicates"].read("s.toml", {}))


QUICK_TABLES = "compression, doe, mill, repose, study, tavares, verification, wall, wheat"   # all but quick
# name -> (text of examples/zhoumai22/study.toml, what it becomes, the message that refuses it)
UNKNOWN_KEYS = {
    "study table": ("solution_digits = 4", "solution_digit = 4",
                    ("[doe] solution_digit is unknown (did you mean solution_digits?); "
                     "allowed: center, confidence, factors, labels, ranges, solution_digits, target")),
    "no close key": ("replicates = 3\n\n[mill.experiment.mill]", "runs = 3\n\n[mill.experiment.mill]",
                     "[mill] runs is unknown; allowed: experiment, replicates"),
    "quick override": ("verification = { replicates = 2 }", "verification = { replicate = 2 }",
                       ("[quick.verification] replicate is unknown (did you mean replicates?); "
                        "allowed: replicates, seed_offset")),
    "quick table": ("verification = { replicates = 2 }", "verifcation = { replicates = 2 }",
                    f"[quick] verifcation is unknown (did you mean verification?); allowed: {QUICK_TABLES}"),
    "quick of quick": ("doe = { center = 3 }", "quick = { doe = { center = 3 } }",
                       f"[quick] quick is unknown; allowed: {QUICK_TABLES}"),
    "top-level table": ("[verification]", "[verifcation]",
                        ("table [verifcation] is unknown (did you mean verification?); "
                         "allowed: compression, doe, mill, quick, repose, study, tavares, verification, wall, wheat")),
    "no table": ("doe = { center = 3 }", "doe = 3", "[quick] doe = 3; allowed: a table"),
}


@pytest.mark.parametrize("quick", [False, True])
@pytest.mark.parametrize("change", UNKNOWN_KEYS)
def test_an_unknown_key_is_refused_before_the_first_runs(tmp_path, runs, change, quick):
    runner, calls = runs
    old, new, message = UNKNOWN_KEYS[change]
    path, out = study_with(tmp_path, (old, new)), tmp_path / "out"
    refused(f"{path}: {message}", lambda: run_study_file(path, quick=quick, out=out, n_workers=1, runner=runner,
                                                           progress=False, log=lambda _: None))
    assert not list(calls.iterdir()) and not out.exists()


def test_an_experiment_table_that_is_no_table_is_refused(tmp_path):
    path = study_with(tmp_path, ("experiment = { quick = 0.1 }", "experiment = 5"))
    refused(f"{path}: [compression] experiment = 5; allowed: a table",
            lambda: check_study_file(path, quick=True, out=tmp_path / "out"))


@pytest.mark.parametrize("options, checked", [([], "9 stages"), (["--quick"], "9 stages"),
                                              (["--only", "lab"], "1 stage")])
def test_study_check_checks_the_example_and_writes_nothing(tmp_path, capsys, options, checked):
    before = sorted(LAB.rglob("*"))
    out = tmp_path / "out"
    assert main(["study", str(LAB / "study.toml"), "--check", "--out", str(out), *options]) == 0
    assert capsys.readouterr().out == f"study file OK: {checked} checked\n"
    assert not out.exists() and sorted(LAB.rglob("*")) == before


def test_study_check_refuses_a_bad_study_file(tmp_path, capsys):
    old, new, message = UNKNOWN_KEYS["study table"]
    path, out = study_with(tmp_path, (old, new)), tmp_path / "out"
    assert main(["study", str(path), "--check", "--only", "lab", "--out", str(out)]) == 2
    captured = capsys.readouterr()
    assert captured.err == f"graindem study: error: {path}: {message}\n" and captured.out == ""
    assert not out.exists()


@pytest.mark.parametrize("quick_out, quick, expected", [(None, False, "out/study"), (None, True, "out/study-quick"),
                                                        ("q-runs", True, "q-runs"), ("q-runs", False, "out/study")])
def test_quick_mode_writes_where_its_own_study_out_says(tmp_path, quick_out, quick, expected):
    # [quick] study.out names the quick runs' own folder; without it they go to [study] out + "-quick"
    from graindem.study import _open_study

    changes = [("[quick]                  #", f'[quick]\nstudy = {{ out = "{quick_out}" }}\n#')] if quick_out else []
    path = study_with(tmp_path, *changes)
    assert _open_study(path, None, quick, None).out == tmp_path / expected
