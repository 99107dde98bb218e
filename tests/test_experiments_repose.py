"""Two-box angle of repose at small sizes: spheres, soft so the time step is large."""
import numpy as np
import pandas as pd
import pytest

import graindem as gd
from graindem.experiments import run_experiment
from graindem.experiments.repose import pile_angles


def spheres(friction, rolling, seed=1, opening="15 mm"):
    contact = {"restitution": 0.4, "friction": friction, "rolling_friction": rolling}
    return {
        "repose": {"mass": "9 g", "upper_length": "60 mm", "lower_length": "60 mm", "depth": "12 mm",
                   "upper_height": "40 mm", "lower_height": "30 mm", "opening": opening,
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
# The effects compared below are a few times the seed scatter of piles this small, so those
# cases get ten seeds (each run takes one to four seconds).
MORE_SEEDS = tuple(range(1, 11))
# Rolling friction is compared on the lower cone with a slot 7.5 sphere diameters wide: through
# the 15 mm slot (3.75 diameters) rolling-resistant spheres arch and jam, so 1-3 g of the 9 g
# reached the lower box and its "cone" was a few dozen spheres, whose angle swung by 10-40 deg
# from seed to seed and whose ten-seed means moved by 6 deg when an engine change moved only
# the last bits of the forces.
WIDE = "30 mm"


@pytest.fixture(scope="module")
def runs():
    """One frictionless run and several seeds of each frictional case: a pile of ~140 spheres
    scatters by 2-5 deg from seed to seed, more than some of the effects compared below."""
    out = {"frictionless": [run_experiment("repose", spheres(0.0, 0.0))]}
    cases = {"low_sliding": ((0.1, 0.0), SEEDS, "15 mm"), "sliding": ((0.5, 0.0), MORE_SEEDS, "15 mm"),
             "sliding_wide": ((0.5, 0.0), MORE_SEEDS, WIDE), "sliding_rolling_wide": ((0.5, 0.3), MORE_SEEDS, WIDE)}
    for name, (mu, seeds, opening) in cases.items():
        out[name] = [run_experiment("repose", spheres(*mu, opening=opening), seed=s) for s in seeds]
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
    # over seeds: upper 0 deg (mu = 0.1, seeds 1-3) -> 7.4 deg (mu = 0.5, seeds 1-10; every
    # seed 3.6-10.7); lower cone through the wide slot 8.5 -> 17.6 deg with rolling friction
    # (seeds 1-10, seed SD 2.4 and 2.5 deg: the difference of the means is 9.1 +- 1.1 deg;
    # 7.9-8.3 and 4.9-5.6 g reached the lower box). The bounds ask for about half of each effect.
    upper = {k: mean_pile_angle(runs[k], "upper") for k in ("low_sliding", "sliding")}
    lower = {k: mean_pile_angle(runs[k], "lower") for k in ("sliding_wide", "sliding_rolling_wide")}
    assert upper["low_sliding"] + 3.0 < upper["sliding"], upper
    assert lower["sliding_wide"] + 4.5 < lower["sliding_rolling_wide"], lower


def test_run_folder(tmp_path):
    config = {**spheres(0.3, 0.1), "quick": 0.5}
    r = run_experiment("repose", config, seed=2, out_dir=tmp_path)
    check_mass(r, mass=4.5e-3)   # quick 0.5: half the mass
    for name in ("run.json", "result.json", "timeseries.csv", "side_view.png", "history.png", "surface_profiles.csv"):
        assert (tmp_path / name).is_file()
    # the piles at rest, continued from their checkpoint: measured as the run measured them
    end = gd.Simulation.load(tmp_path / "end_state.ckpt")
    assert end.time == r["simulated_time_s"] and end.count == r["n_bodies_end"]
    angles = pile_angles(end.positions(), config, r["grain_length_m"], r["grain_thickness_m"])
    assert [angles["upper"], angles["lower"]] == r["angles_deg"]
    # the piles' angles as they form: none before the baffle is out, the result's at the end
    series = pd.read_csv(tmp_path / "timeseries.csv")
    flowing = (series["phase"] == "flow").to_numpy()
    angles = series[["angle_upper_deg", "angle_lower_deg"]].to_numpy()
    assert flowing.any() and not flowing.all()
    assert np.isnan(angles[~flowing]).all() and np.isfinite(angles[flowing]).all()
    assert angles[-1].tolist() == r["angles_deg"]


def test_fill_places_wheat_grains_without_overlaps():
    # the engine's own orientations rebuild the spheres, so this also pins the quaternion convention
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


def test_line_fit_is_scipys_linregress():
    from scipy import stats

    from graindem.experiments.repose import _line_fit

    rng = np.random.default_rng(3)
    for n in (3, 7, 40):
        x = np.sort(rng.random(n)) * 0.05
        y = 0.4 * x + rng.normal(scale=1e-3, size=n)
        ref = stats.linregress(x, y)
        assert _line_fit(x, y) == pytest.approx((ref.slope, ref.intercept, ref.stderr), rel=1e-9)
