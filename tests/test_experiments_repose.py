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


SEEDS = (1, 2, 3)
# Rolling friction's effect on the lower cone is about the size of the seed scatter of a pile
# this small, so those two cases get ten seeds (each run takes a few seconds).
ROLLING_SEEDS = tuple(range(1, 11))


@pytest.fixture(scope="module")
def runs():
    """One frictionless run and several seeds of each frictional case: a pile of ~140 spheres
    scatters by 2-5 deg from seed to seed, more than some of the effects compared below."""
    out = {"frictionless": [run_experiment("repose", spheres(0.0, 0.0))]}
    cases = {"low_sliding": ((0.1, 0.0), SEEDS), "sliding": ((0.5, 0.0), ROLLING_SEEDS),
             "sliding_rolling": ((0.5, 0.3), ROLLING_SEEDS)}
    for name, (mu, seeds) in cases.items():
        out[name] = [run_experiment("repose", spheres(*mu), seed=s) for s in seeds]
    return out


def mean_pile_angle(results, pile):
    return sum(r["angles_deg"][r["piles"].index(pile)] for r in results) / len(results)


def test_result_contract_and_mass(runs):
    for r in (r for rs in runs.values() for r in rs):
        for key in ("angle_deg", "angles_deg", "angle_uncertainty_deg", "mass_upper_kg", "mass_lower_kg",
                    "time_to_rest_s", "n_grains"):
            assert key in r
        check_mass(r)


def test_frictionless_spheres_make_a_flat_pile(runs):
    assert runs["frictionless"][0]["angle_deg"] < 10.0


def test_angle_rises_with_sliding_and_rolling_friction(runs):
    # Sliding friction is what holds the slope left in the upper box (at mu = 0.1 it empties
    # flat); rolling friction is what steepens the free cone in the lower box. Measured, means
    # over seeds: upper 0 deg (mu = 0.1, seeds 1-3) -> 7.8 deg (mu = 0.5, seeds 1-10; every
    # seed 4.9-10.3); lower 22.8 -> 27.2 deg with rolling friction (seeds 1-10, seed SD 2.2 and
    # 5.1 deg, so the difference of the means is 4.4 +- 1.8 deg). The bounds ask for about half
    # of each effect. Three seeds were not enough for the second: an engine change that only
    # moved the last bits of the forces turned their means from 19.0 -> 24.2 into 24.7 -> 23.9.
    upper = {k: mean_pile_angle(runs[k], "upper") for k in ("low_sliding", "sliding")}
    lower = {k: mean_pile_angle(runs[k], "lower") for k in ("sliding", "sliding_rolling")}
    assert upper["low_sliding"] + 3.0 < upper["sliding"], upper
    assert lower["sliding"] + 2.5 < lower["sliding_rolling"], lower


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
