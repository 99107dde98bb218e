"""Two-box angle of repose at small sizes: spheres, soft so the time step is large."""
import pytest

from graindem.experiments import run_experiment


def spheres(friction, rolling, seed=1):
    contact = {"restitution": 0.4, "friction": friction, "rolling_friction": rolling}
    return {
        "repose": {"mass": "9 g", "upper_length": "60 mm", "lower_length": "60 mm", "depth": "12 mm",
                   "upper_height": "40 mm", "lower_height": "30 mm", "opening": "15 mm",
                   "max_settle_time": "0.8 s", "max_flow_time": "1.5 s", "rest_speed": "5 mm/s"},
        "grains": {"shape": "sphere", "diameter": "4 mm"},
        "wheat": {"density": "1350 kg/m^3", "shear_modulus": "1e6 Pa", "poisson": 0.3},
        "wall": {"density": "7500 kg/m^3", "shear_modulus": "1e8 Pa", "poisson": 0.3},
        "contact": {"wheat_wheat": contact, "wheat_wall": contact},
    }


def check_mass(r, mass=9e-3):
    total = r["mass_upper_kg"] + r["mass_lower_kg"] + r["mass_outside_kg"] + r["fines_mass_kg"]
    assert total == pytest.approx(r["mass_created_kg"], rel=1e-12)
    assert r["mass_created_kg"] >= mass


@pytest.fixture(scope="module")
def runs():
    return {name: run_experiment("repose", spheres(*mu)) for name, mu in
            {"frictionless": (0.0, 0.0), "low_sliding": (0.1, 0.0), "sliding": (0.5, 0.0),
             "sliding_rolling": (0.5, 0.3)}.items()}


def test_result_contract_and_mass(runs):
    for r in runs.values():
        for key in ("angle_deg", "angles_deg", "angle_uncertainty_deg", "mass_upper_kg", "mass_lower_kg",
                    "time_to_rest_s", "n_grains"):
            assert key in r
        check_mass(r)


def test_frictionless_spheres_make_a_flat_pile(runs):
    assert runs["frictionless"]["angle_deg"] < 10.0


def test_angle_rises_with_sliding_and_rolling_friction(runs):
    a = {k: r["angle_deg"] for k, r in runs.items()}
    assert a["low_sliding"] < a["sliding"] < a["sliding_rolling"], a


def test_run_folder(tmp_path):
    r = run_experiment("repose", {**spheres(0.3, 0.1), "quick": 0.5}, seed=2, out_dir=tmp_path)
    check_mass(r, mass=4.5e-3)   # quick 0.5: half the mass
    for name in ("run.json", "result.json", "timeseries.csv", "side_view.png", "surface_profiles.csv"):
        assert (tmp_path / name).is_file()


def test_fill_places_wheat_grains_without_overlaps():
    # the engine's own orientations rebuild the spheres, so this also pins the quaternion convention
    import numpy as np

    import graindem as gd
    from graindem.experiments import repose
    from graindem.experiments.grains import GrainFactory
    from graindem.experiments.physics import read_physics

    cfg = {**spheres(0.3, 0.1), "grains": {"spheres_per_grain": 3}}
    factory = GrainFactory(cfg)
    p = repose._read(cfg, factory.max_length())
    physics = read_physics(cfg)
    sim = gd.Simulation(gravity=(0.0, 0.0, -9.81), seed=0)
    ids, *_ = repose._fill(sim, factory, np.random.default_rng(0), p, physics.wheat, 0.0)
    world = [g.spheres_at(c, q) for g, c, q in zip(factory.made, sim.positions(), sim.orientations())]
    owner = np.concatenate([[k] * len(w) for k, w in enumerate(world)])
    s = np.vstack(world)
    gap = np.linalg.norm(s[:, None, :3] - s[None, :, :3], axis=2) - s[:, None, 3] - s[None, :, 3]
    other = owner[:, None] != owner[None, :]
    assert len(ids) == len(factory.made) > 20 and gap[other].min() > -1e-12
