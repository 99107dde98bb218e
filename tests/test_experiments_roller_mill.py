"""The roller mill: its rolls against the statics and nip condition of roll crushing, and the
milling run's bookkeeping (feed, product, fines, hold-up, sizes, drive energy)."""
import json
import math

import numpy as np
import pytest

import graindem as gd
from graindem.experiments import run_experiment
from graindem.experiments.roller_mill import SIEVES_MM, _passing, _quantile_mm, add_rolls, nip_angle

# Small rolls and a sphere that touches both with tan β = 0.2 (β from the line of the roll
# centres to the contact normal): R = 5 mm, gap 2 mm, cos β = (R + gap/2) / (R + r).
R, GAP, TAN_BETA = 5e-3, 2e-3, 0.2
BETA = math.atan(TAN_BETA)
RADIUS = (R + 0.5 * GAP) / math.cos(BETA) - R
OMEGA = 2 * math.pi   # 60 rpm: the roll surface moves 31 mm/s


def sphere_on_rolls(friction, speed_ratio=1.0):
    """An unbreakable sphere at rest touching both rolls (no rolling friction: only the
    sliding contact loads the rolls), the rolls turning down into the nip."""
    ball = gd.Material("ball", 1300.0, 1e7, 0.3)
    iron = gd.Material("iron", 7500.0, 4.5e10, 0.25)
    sim = gd.Simulation(gravity=(0.0, 0.0, -9.81), seed=1)
    sim.set_interaction(ball, iron, restitution=0.5, friction=friction)
    rolls = add_rolls(sim, 2 * R, 10e-3, GAP, OMEGA, speed_ratio, iron)
    z = (R + 0.5 * GAP) * TAN_BETA
    sim.add_sphere((0.0, 0.0, z), RADIUS, ball)
    return sim, rolls, z


def test_nip_angle_is_where_the_sphere_first_touches_both_rolls():
    assert nip_angle(R, GAP, 2 * RADIUS) == pytest.approx(BETA, rel=1e-12)
    assert nip_angle(R, GAP, GAP) == 0.0


@pytest.mark.parametrize("friction, drawn_in", [(0.75 * TAN_BETA, False), (1.25 * TAN_BETA, True)])
def test_a_sphere_is_drawn_into_the_nip_only_when_friction_exceeds_tan_beta(friction, drawn_in):
    # The classical nip condition of roll crushers: each roll pushes the sphere up with N sin β
    # and its friction pulls it down with at most μ N cos β. The margins (0.75 and 1.25 of the
    # threshold) leave room for the contacts' deformation, which moves β by ~1e-4 here.
    sim, _, z0 = sphere_on_rolls(friction)
    lowest = z0
    for _ in range(100):
        sim.run(duration=1e-3)
        lowest = min(lowest, float(sim.positions()[0, 2]))
    if drawn_in:
        assert lowest < -RADIUS, f"the sphere went through the nip (lowest centre {lowest * 1e3:.3f} mm)"
    else:
        assert lowest > z0 - 0.01 * RADIUS, f"the sphere stayed on the rolls (lowest centre {lowest * 1e3:.3f} mm)"


def test_roll_loads_of_a_sphere_held_on_the_rolls_are_those_of_statics():
    # Held below the nip condition, the sphere sits while both rolls slide under it: each
    # contact carries N along the normal and μN along the surface, 2N (sin β − μ cos β) = m g.
    # Each roll then feels a separating force N (cos β + μ sin β) and a torque μ N R against
    # its turning; the drive supplies μ N R ω. Sliding friction does not depend on the speed, so
    # the slow roll (half the speed here) carries the same loads at half the power. The sphere's
    # indentation (~1e-7 m) changes β and the lever by ~1e-4; the contact damping has died out
    # after 50 ms: 0.5 % tolerance.
    mu = 0.5 * TAN_BETA
    sim, rolls, _ = sphere_on_rolls(mu, speed_ratio=2.0)
    sim.run(duration=0.05)
    n = float(sim.masses()[0]) * 9.81 / (2 * (math.sin(BETA) - mu * math.cos(BETA)))
    loads = rolls.loads()
    for side, omega in (("fast", OMEGA), ("slow", 0.5 * OMEGA)):
        assert loads[f"force_{side}_N"] == pytest.approx(n * (math.cos(BETA) + mu * math.sin(BETA)), rel=5e-3)
        assert loads[f"torque_{side}_Nm"] == pytest.approx(mu * n * R, rel=5e-3)
        assert loads[f"power_{side}_W"] == pytest.approx(mu * n * R * omega, rel=5e-3)
    assert np.linalg.norm(sim.velocities()[0]) < 1e-4


def mill_config(**mill):
    return {
        "mill": {"roll_diameter": "250 mm", "roll_length": "20 mm", "gap": "1.75 mm", "fast_speed": "400 rpm",
                 "speed_ratio": 1.25, "feed_rate": "20 kg/h", "grains": 4, "max_overlap": 0.8, **mill},
        "grains": {"shape": "wheat", "length": "6.35 mm", "width": "3.50 mm", "thickness": "2.83 mm"},
        "wheat": {"density": "3050 kg/m^3", "shear_modulus": "6.484e7 Pa", "poisson": 0.42, "breakage": True,
                  "tavares": {"e_inf": "73.4 J/kg", "d0": "5.34 mm", "phi": 12.63, "sigma": 0.32, "gamma": 5.0,
                              "a": 0.5, "b": 0.1808, "d_min": "0.3 mm"}},
        "wall": {"density": "7500 kg/m^3", "shear_modulus": "4.5e10 Pa", "poisson": 0.25},
        "contact": {"wheat_wheat": {"restitution": 0.405, "friction": 0.322, "rolling_friction": 0.039},
                    "wheat_wall": {"restitution": 0.399, "friction": 0.426, "rolling_friction": 0.179}},
    }


def test_milling_run_accounts_for_every_kilogram_and_writes_its_folder(tmp_path):
    r = run_experiment("roller_mill", mill_config(), seed=0, out_dir=tmp_path)
    assert r["stopped_by"] is None and r["emptied"] and r["grains_fed"] == 4
    assert r["mass_balance_kg"] == pytest.approx(0.0, abs=1e-15)
    assert r["product_mass_kg"] == pytest.approx(r["feed_mass_kg"], rel=1e-12) and r["holdup_kg"] == 0.0
    assert r["breakage_events"] >= 1 and r["grains_broken"] >= 1 and r["fines_kg"] > 0
    assert r["around_rolls_kg"] == 0.0 and r["through_nip_kg"] == pytest.approx(r["product_mass_kg"], rel=1e-12)
    for passing in (r["feed_passing"], r["product_passing"]):
        known = [x for x in passing if x is not None]
        assert len(passing) == len(SIEVES_MM) and np.all(np.diff(known) >= 0) and known[-1] == pytest.approx(1.0)
    # with fines, the sieves finer than d_min (0.3 mm) are unknown
    assert [x is None for x in r["product_passing"]] == [s < 0.3 for s in SIEVES_MM]
    assert r["product_d50_mm"] < r["feed_d50_mm"] and r["reduction_ratio"] > 1
    assert r["drive_energy_J"] > 0 and r["specific_energy_kWh_per_t"] > 0 and r["peak_force_N"] > 0
    product = np.genfromtxt(tmp_path / "product.csv", delimiter=",", names=True, dtype=None, encoding="utf-8")
    fines = r["fines_kg"]
    assert product["mass_kg"].sum() + fines == pytest.approx(r["feed_mass_kg"], rel=1e-12)
    for name in ("roll_loads.csv", "size_distribution.png", "roll_loads.png"):
        assert (tmp_path / name).is_file()
    assert json.loads((tmp_path / "run.json").read_text())["state"] == "complete"


def test_spheres_that_fit_the_gap_pass_untouched():
    # 1.9 mm spheres dropped on the middle of a 4 mm gap touch neither roll: no load, no
    # breakage, and the product is the feed. Fed one every ~80 ms, each is out (~35 ms) before
    # the next comes: the mill empties between them and goes on feeding.
    cfg = mill_config(gap="4 mm", feed_width="0 mm", grains=3, feed_rate="0.5 kg/h")
    cfg["grains"] = {"shape": "sphere", "diameter": "1.9 mm"}
    r = run_experiment("roller_mill", cfg, seed=0)
    assert r["emptied"] and r["grains_fed"] == 3 and r["breakage_events"] == 0 and r["fines_kg"] == 0.0
    assert r["product_passing"] == r["feed_passing"] and r["product_d50_mm"] == pytest.approx(1.9, rel=1e-9)
    assert r["feed_passing"][SIEVES_MM.index(1.4)] == 0.0 and r["feed_passing"][SIEVES_MM.index(2.0)] == 1.0
    assert r["drive_energy_J"] == 0.0 and r["peak_force_N"] is None


def test_sizes_passing_and_quantiles_follow_the_mass():
    # 1 kg at 0.4 mm, 2 kg at 1.2 mm, 1 kg of fines below d_min = 0.3 mm: 4 kg
    passing = _passing([0.4, 1.2], [1.0, 2.0], 1.0, 4.0, 0.3)
    expected = {0.25: None, 0.355: 0.25, 0.5: 0.5, 1.0: 0.5, 1.4: 1.0, 5.6: 1.0}
    assert {s: passing[SIEVES_MM.index(s)] for s in expected} == expected
    assert _passing([0.4], [1.0], 0.0, 1.0, 0.3)[0] == 0.0   # no fines: the fine sieves are known
    assert _quantile_mm([3.0], [1.0], 0.0, 0.3, 0.5) == pytest.approx(3.0)
    assert _quantile_mm([3.0], [1.0], 0.0, 0.0, 0.1) == pytest.approx(3.0)   # held at the ends
    assert _quantile_mm([1.0, 4.0], [1.0, 1.0], 0.0, 0.3, 0.5) == pytest.approx(2.0)
    # half the mass in fines: the median is at d_min
    assert _quantile_mm([2.0], [1.0], 1.0, 0.3, 0.5) == pytest.approx(0.3)


@pytest.mark.parametrize("field, value, message", [
    ("speed_ratio", 0.5, "mill.speed_ratio"),
    ("fast_speed", "0 rpm", "mill.fast_speed"),
    ("feed_height", "5 mm", "mill.feed_height"),
    ("feed_height", "200 mm", "mill.feed_height"),
    ("gap", "-1 mm", "mill.gap"),
    ("roll_gap", "1 mm", "roll_gap"),
])
def test_bad_mill_settings_are_refused_by_name(field, value, message):
    cfg = mill_config()
    cfg["mill"][field] = value
    with pytest.raises(ValueError, match=message):
        run_experiment("roller_mill", cfg)


def test_run_until_covers_its_duration_when_the_time_step_shrinks():
    # A smaller sphere added after the first chunk (as breakage adds fragments) shortens the
    # default time step ~10x; the run still covers the whole duration, to within a step.
    from graindem.experiments.running import run_until

    wheat = gd.Material("wheat", 1300.0, 6.484e7, 0.42)
    sim = gd.Simulation(gravity=(0.0, 0.0, 0.0), seed=1)
    sim.set_interaction(wheat, wheat, restitution=0.5, friction=0.3)
    sim.add_sphere((0.0, 0.0, 0.0), 2e-3, wheat)
    first_dt = sim.dt

    def shrink(s):
        if s.count == 1:
            s.add_sphere((0.1, 0.0, 0.0), 0.2e-3, wheat)

    run_until(sim, 2000 * first_dt, 100 * first_dt, sample=shrink)
    assert sim.dt < 0.2 * first_dt
    assert sim.time == pytest.approx(2000 * first_dt, abs=sim.dt)
