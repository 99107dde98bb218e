"""The study pipeline on the zhoumai22 lab data, with tiny real simulations standing in for the
virtual lab tests so every stage runs in seconds."""
import json
import math
import shutil
import sqlite3
from pathlib import Path

import cloudpickle
import numpy as np
import pytest

import graindem as gd
from graindem.experiments import run_experiment
from graindem.experiments.physics import read_physics
from graindem.study import STAGE_NAMES, curve_agreement, run_study_file

LAB = Path(__file__).resolve().parents[1] / "examples" / "zhoumai22"
PILE_HEIGHT = 0.05   # m: the tiny "repose" run reports atan(PILE_HEIGHT / distance rolled)


def tiny_lab(kind, config, seed):
    """Real engine runs, small enough for tests.

    repose: a sphere thrown at 45° onto a wheat floor; restitution, friction and rolling friction
    of the wheat-wheat contact set how far it gets in 0.4 s; the seed varies the throw by 0.5 %.
    compression: a sphere squeezed between two iron plates, elastic (Hertz) to 2 % of its radius.
    roller_mill: the milling experiment itself, with two grains.
    """
    phys = read_physics(config)
    sim = gd.Simulation(gravity=(0, 0, -9.81), seed=seed)
    phys.apply(sim)
    r = 0.002
    if kind == "repose":
        speed = 0.4 * (1.0 + 0.005 * np.random.default_rng(seed).standard_normal())
        sim.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material=phys.wheat)
        sim.add_sphere(center=(0, 0, 1.05 * r), radius=r, material=phys.wheat, velocity=(speed, 0, -speed))
        sim.run(duration=0.4)
        x = float(sim.positions()[0, 0])
        return {"angle_deg": math.degrees(math.atan(PILE_HEIGHT / x)), "angle_uncertainty_deg": 0.0, "n_grains": 1}
    if kind == "compression":
        sim.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material=phys.wall)
        top = sim.add_plane(point=(0, 0, 2 * r), normal=(0, 0, -1), material=phys.wall)
        sim.add_sphere(center=(0, 0, r), radius=r, material=phys.wheat)
        top.velocity = (0, 0, -0.02)
        curve = []
        for _ in range(20):
            sim.run(duration=0.002 * r / 0.02)
            curve.append((-top.displacement[2] * 1e3, top.force[2]))
        curve = np.array(curve)
        energy = float(np.trapezoid(curve[:, 1], curve[:, 0]))   # N mm = mJ
        # even seeds "break" at the end of the squeeze; odd seeds stay whole, as a grain whose
        # fracture energy the loading does not reach
        if seed % 2:
            return {"broken": False, "peak_force_N": float(curve[:, 1].max()), "fracture_energy_mJ": None,
                    "fracture_displacement_mm": None, "grain_fracture_energy_J_per_kg": 5000.0,
                    "curve": curve.tolist()}
        return {"broken": True, "peak_force_N": float(curve[:, 1].max()), "fracture_energy_mJ": energy,
                "fracture_displacement_mm": float(curve[-1, 0]), "curve": curve.tolist()}
    if kind == "roller_mill":   # the real milling run, two grains of it
        return run_experiment("roller_mill", {**config, "quick": False, "mill": {**config["mill"], "grains": 2}}, seed)
    raise ValueError(f"kind = {kind!r}; allowed: repose, compression, roller_mill")


cloudpickle.register_pickle_by_value(__import__(__name__))


def write_study(folder: Path, target_deg: float) -> Path:
    text = (LAB / "study.toml").read_text()
    text = text.replace('lab = "."', f'lab = "{LAB.as_posix()}"').replace('target = "lab"', f"target = {target_deg}")
    path = folder / "study.toml"
    path.write_text(text)
    return path


def centre_angle() -> float:
    """The tiny repose angle at the design centre, run directly (not through the study)."""
    cfg = {"wheat": {"density": "3050 kg/m^3", "shear_modulus": "6.484e7 Pa", "poisson": 0.42},
           "wall": {"density": "7500 kg/m^3", "shear_modulus": "4.5e10 Pa", "poisson": 0.25},
           "contact": {"wheat_wheat": {"restitution": 0.4, "friction": 0.35, "rolling_friction": 0.04},
                       "wheat_wall": {"restitution": 0.4, "friction": 0.4, "rolling_friction": 0.2}}}
    return tiny_lab("repose", cfg, 0)["angle_deg"]


def run_quick_study(tmp_path_factory):
    """The quick study with the tiny runs, once per test session (test_report reads it too)."""
    folder = tmp_path_factory.getbasetemp() / "quick_study"
    path, out = folder / "study.toml", folder / "out"
    if not (folder / "status.json").is_file():
        folder.mkdir(exist_ok=True)
        write_study(folder, round(centre_angle(), 3))
        status = run_study_file(path, quick=True, out=out, n_workers=2, runner=tiny_lab, progress=False)
        (folder / "status.json").write_text(json.dumps(status))
    return path, out, json.loads((folder / "status.json").read_text())


@pytest.fixture
def quick_study(tmp_path_factory):
    return run_quick_study(tmp_path_factory)


def record(out, stage):
    return json.loads((out / "stages" / f"{stage}.json").read_text())


def test_every_stage_runs_in_order(quick_study):
    _, out, first = quick_study
    assert list(first) == list(STAGE_NAMES) and set(first.values()) == {"ran"}
    doe = record(out, "doe")["result"]["design"]
    assert len(doe) == 12 + 3     # quick: the 12 edge midpoints of a 3-factor Box-Behnken and 3 centre runs
    assert len({r["seed"] for r in doe}) == len(doe)


def test_the_solution_reproduces_the_target(quick_study):
    """The target is the tiny run's angle at the design centre; verification runs at the solved
    point must land near it (the only link is the fitted surface)."""
    _, out, _ = quick_study
    solve = record(out, "solve")["result"]
    verify = record(out, "verify")["result"]
    assert abs(solve["predicted_deg"] - solve["target_deg"]) < 1e-6
    # the runs take the solution to 4 significant figures, so that they are the same on any machine
    rounded = {lab: float(f"{v:.4g}") for lab, v in solve["parameters"].items()}
    assert solve["solution_digits"] == 4 and solve["run_parameters"] == rounded
    assert solve["wheat_wheat"] == dict(zip(("restitution", "friction", "rolling_friction"), rounded.values()))
    # each factor moves by at most half a unit of its 4th figure: hundredths of a degree on this surface
    assert abs(solve["run_predicted_deg"] - solve["target_deg"]) < 0.05
    assert verify["relative_error_percent"] < 1.0
    assert len(verify["replicates"]) == 2 and all(r["status"] == "done" for r in verify["replicates"])


def test_wheat_wall_contact_comes_from_the_lab_logs(quick_study):
    _, out, _ = quick_study
    lab = record(out, "lab")["result"]
    # the synthetic logs are generated about Table 1's means (0.399, 0.426, 0.179) within 0.001
    assert lab["wheat_wall"] == pytest.approx({"restitution": 0.399, "friction": 0.426, "rolling_friction": 0.179},
                                              abs=0.001)


def test_unchanged_stages_are_not_rerun(quick_study):
    path, out, _ = quick_study
    assert set(run_study_file(path, quick=True, out=out, runner=tiny_lab, progress=False).values()) == {"unchanged"}


def test_a_changed_section_reruns_its_stage_and_what_follows(quick_study, tmp_path):
    path, original, _ = quick_study
    out = shutil.copytree(original, tmp_path / "out")
    text = path.read_text().replace("compression = { replicates = 1,", "compression = { replicates = 2,")
    changed = tmp_path / "study.toml"
    changed.write_text(text)
    status = run_study_file(changed, quick=True, out=out, n_workers=2, runner=tiny_lab, progress=False)
    assert status["doe"] == "unchanged" and status["tavares"] == "unchanged"
    assert status["compression"] == "ran" and status["report"] == "ran"
    result = record(out, "compression")["result"]
    assert len(result["runs"]) == 2
    # the unbroken grain (odd seed) has no fracture peak: the figures compared are the broken one's
    broken, whole = result["runs"]
    assert broken["broken"] and not whole["broken"] and result["broken"] == 1 and result["finished"] == 2
    assert result["summary"]["peak_force_N"]["simulated_mean"] == broken["peak_force_N"]
    assert result["summary"]["fracture_energy_mJ"]["simulated_mean"] == broken["fracture_energy_mJ"]
    assert result["unbroken"] == {"end_force_N": [whole["peak_force_N"]], "fracture_energy_J_per_kg": [5000.0]}
    assert "1 of 2 simulated grains broke" in (out / "report.html").read_text()


def test_only_one_stage(quick_study, tmp_path):
    path, out, _ = quick_study
    assert run_study_file(path, only="rsm", quick=True, out=out, runner=tiny_lab, progress=False) == {"rsm": "unchanged"}
    with pytest.raises(ValueError, match="stage 'lab' has not been run"):
        run_study_file(path, only="doe", quick=True, out=tmp_path / "empty", runner=tiny_lab, progress=False)
    with pytest.raises(ValueError, match="--only 'fit'; allowed: lab, doe"):
        run_study_file(path, only="fit", quick=True, out=out, runner=tiny_lab, progress=False)


def test_the_mill_runs_the_calibrated_wheat(quick_study):
    """The milling runs take the solved grain-grain contact, the lab's wheat-iron contact and the
    fitted Tavares parameters: the ones stored with the run are those of the stages before."""
    _, out, _ = quick_study
    mill = record(out, "mill")["result"]
    assert mill["finished"] == 1 and mill["runs"][0]["grains_fed"] == 2
    with sqlite3.connect(out / "runs.sqlite") as db:
        (params,) = db.execute("SELECT params FROM runs WHERE kind = 'roller_mill'").fetchone()
    params = json.loads(params)
    assert params["contact"]["wheat_wheat"] == record(out, "solve")["result"]["wheat_wheat"]
    assert params["contact"]["wheat_wall"] == record(out, "lab")["result"]["wheat_wall"]
    assert params["wheat"]["tavares"] == record(out, "tavares")["result"]["engine_parameters"]
    assert params["mill"]["gap"] == "1.75 mm"


def test_compression_matches_hertz(quick_study):
    """The stand-in compression is elastic: its peak must be Hertz's force at the final squeeze
    (two contacts in series, sphere of Table 7 wheat against iron)."""
    _, out, _ = quick_study
    run = record(out, "compression")["result"]["runs"][0]
    nu_w, g_w, nu_i, g_i = 0.42, 6.484e7, 0.25, 4.5e10
    e_star = 1.0 / ((1 - nu_w ** 2) / (2 * g_w * (1 + nu_w)) + (1 - nu_i ** 2) / (2 * g_i * (1 + nu_i)))
    delta = run["fracture_displacement_mm"] * 1e-3 / 2    # each contact takes half the squeeze
    hertz = 4.0 / 3.0 * e_star * math.sqrt(0.002) * delta ** 1.5
    assert run["peak_force_N"] == pytest.approx(hertz, rel=0.05)


def test_curve_agreement_against_known_values():
    x = np.linspace(0, 1, 11)
    assert curve_agreement(x, 2 * x, x, 2 * x) == {"rmse_N": 0.0, "r2": 1.0, "n_points": 11}
    got = curve_agreement(x, 2 * x + 0.1, x, 2 * x)
    assert got["rmse_N"] == pytest.approx(0.1)
    assert got["r2"] == pytest.approx(1 - 11 * 0.01 / np.sum((2 * x - 1) ** 2))


def test_bad_config_names_field_and_range(quick_study, tmp_path):
    path, out, _ = quick_study
    bad = tmp_path / "study.toml"
    bad.write_text(path.read_text().replace("center = 3", "center = 0"))
    with pytest.raises(ValueError, match=r"\[doe\] center = 0; allowed: int in \[1, 50\]"):
        run_study_file(bad, only="doe", quick=True, out=out, runner=tiny_lab, progress=False)
    bad.write_text(path.read_text().replace("solution_digits = 4", "solution_digits = 0"))
    with pytest.raises(ValueError, match=r"\[doe\] solution_digits = 0; allowed: int in \[1, 15\]"):
        run_study_file(bad, only="solve", quick=True, out=shutil.copytree(out, tmp_path / "out"), runner=tiny_lab,
                       progress=False)
