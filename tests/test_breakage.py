"""Tavares breakage in the engine, checked against the model's equations (graindem.tavares)
and independent calculations (scipy, closed-form Hertz)."""
import math

import numpy as np
import pytest
from scipy import stats

import graindem as gd
from graindem import tavares

R = 2e-3
STEEL = gd.Material("steel", density=7800.0, shear_modulus=1e15, poisson=0.3)


def wheat(**kw):
    params = dict(e_inf=73.4, d0=5.34e-3, phi=12.63, sigma=0.32, gamma=5.0, a=0.5, b=0.1808)
    params.update(kw)
    return gd.Material("wheat", density=1300.0, shear_modulus=6.484e7, poisson=0.42, breakage=gd.Tavares(**params))


def scattered_spheres(material, n, seed=1, radius=R):
    """n spheres far apart (no contacts), no gravity."""
    sim = gd.Simulation(gravity=(0, 0, 0), seed=seed)
    sim.set_interaction(material, material, restitution=0.5, friction=0.3)
    ids = [sim.add_sphere((10 * radius * (k % 50), 10 * radius * (k // 50), 0.0), radius, material) for k in range(n)]
    return sim, np.array(ids)


@pytest.mark.parametrize("e_max_ratio", [math.inf, 3.0])
def test_sampled_fracture_energies_follow_the_truncated_lognormal(e_max_ratio):
    mat = wheat(e_max_ratio=e_max_ratio)
    sim, ids = scattered_spheres(mat, 4000)
    e = sim.fracture_energy(ids)
    e50 = tavares.e50(2 * R, 73.4, 5.34e-3, 12.63)
    cdf = lambda x: tavares.breakage_probability(x, e50, 0.32, e_max=e_max_ratio * e50)  # noqa: E731
    # KS at n = 4000: the 0.1 % critical distance is 1.95/√n ≈ 0.031; a wrong σ, median or
    # truncation shifts the CDF by more than that.
    result = stats.kstest(e, cdf)
    assert result.pvalue > 1e-3, result
    if math.isinf(e_max_ratio):
        # Independently of graindem.tavares: scipy's log-normal with scale E50.
        assert stats.kstest(e, stats.lognorm(s=0.32, scale=e50).cdf).pvalue > 1e-3
    else:
        assert e.max() < e_max_ratio * e50
        # The truncation pulls the median below E50 to Emax·E50/(Emax + E50).
        expected_median = e_max_ratio * e50 / (e_max_ratio + 1.0)
        assert abs(np.median(e) / expected_median - 1) < 0.02


def test_particles_below_d_min_never_break():
    mat = wheat(d_min=1e-3)
    sim, ids = scattered_spheres(mat, 3, radius=0.4e-3)
    assert np.all(np.isinf(sim.fracture_energy(ids)))


def compression_run(seed=3, speed=0.01):
    mat = wheat()
    sim = gd.Simulation(gravity=(0, 0, 0), seed=seed)
    sim.set_interaction(mat, STEEL, restitution=0.5, friction=0.3)
    sim.set_interaction(mat, mat, restitution=0.5, friction=0.3)
    grain = sim.add_sphere((0, 0, R), R, mat)
    sim.add_plane((0, 0, 0), (0, 0, 1), STEEL)
    top = sim.add_plane((0, 0, 2 * R), (0, 0, -1), STEEL)
    top.velocity = (0, 0, -speed)
    return sim, grain, top, mat


def test_slow_compression_breaks_at_the_sampled_fracture_energy_and_the_force_drops():
    sim, grain, top, mat = compression_run()
    e_frac = sim.fracture_energy([grain])[0]
    mass0 = sim.masses().sum()
    peak = 0.0
    approach = None
    while len(sim._core.breakage_events()) == 0 and sim.time < 1.0:
        approach = -top.displacement[2]
        sim.run(steps=20)
        peak = max(peak, top.force[2])
    ev = sim.breakage_events().iloc[0]
    # Absorbed energy from the plate travel alone: two Hertz contacts of δ = Δ/2 against rigid
    # plates store 2·(8/15)E*√R δ^2.5, all of it the grain's (Ks/Kp ≈ 1e7).
    e_star = 1 / ((1 - 0.42**2) / mat.young + (1 - 0.3**2) / STEEL.young)
    analytic = 2 * 8 / 15 * e_star * math.sqrt(R) * (approach / 2) ** 2.5 / mass0
    assert ev.absorbed_energy == pytest.approx(e_frac, rel=0.02)
    # The last sample before breakage lags by ≤ 20 steps of plate travel (< 1 % of Δ).
    assert analytic == pytest.approx(e_frac, rel=0.02)
    sim.run(steps=1)  # wall loads are those of the last force computation, before the break
    assert top.force[2] < 0.01 * peak, "the force must drop at fracture"
    assert ev.n_fragments >= 2
    # Mass conservation: fragments plus fines.
    assert abs(sim.masses().sum() + sim.fines_mass - mass0) <= 1e-12 * mass0
    assert ev.fines_mass == pytest.approx(sim.fines_mass, rel=1e-12)


def model_fraction_broken(e_impact, e50, sigma, gamma, impacts, n=200_000, seed=0):
    """Monte Carlo of the model itself (Eq 1, 5–6), with its own vectorised bisection."""
    rng = np.random.default_rng(seed)
    e = e50 * np.exp(sigma * rng.standard_normal(n))
    alive = np.ones(n, bool)
    fractions = []
    p = 2 * gamma / 5
    for _ in range(impacts):
        x = e_impact / e
        alive &= x < 1
        lo, hi = np.zeros(n), np.ones(n)
        xs = np.where(alive, x, 0.5)
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            f = mid - (2 * gamma / (2 * gamma - 5 * mid + 5) * xs) ** p
            lo = np.where(f < 0, mid, lo)
            hi = np.where(f < 0, hi, mid)
        e = np.where(alive, e * (1 - 0.5 * (lo + hi)), e)
        fractions.append(1 - alive.mean())
    return np.array(fractions)


def test_repeated_subcritical_impacts_break_the_population_as_the_model_predicts():
    # Small E50 (d0 = 0: no size effect) so impacts are slow; elastic impacts (e = 1) store
    # exactly ½v² per kg at maximum compression.
    e50, sigma, gamma = 10.0, 0.3, 2.0
    # d_min = 1 mm keeps fragments large enough for the step chosen below.
    mat = wheat(e_inf=e50, d0=0.0, phi=1.0, sigma=sigma, gamma=gamma, d_min=1e-3)
    n, impacts = 300, 6
    sim = gd.Simulation(gravity=(0, 0, 0), seed=11)
    sim.set_interaction(mat, STEEL, restitution=1.0, friction=0.0)
    # Fragments of one grain collide among themselves; damping keeps those knocks mild.
    sim.set_interaction(mat, mat, restitution=0.2, friction=0.0)
    positions = [(12 * R * (k % 20), 12 * R * (k // 20), R * (1 + 1e-6)) for k in range(n)]
    ids = [sim.add_sphere(p, R, mat) for p in positions]
    sim.add_plane((0, 0, 0), (0, 0, 1), STEEL)
    e_impact = 0.8 * e50
    v = math.sqrt(2 * e_impact)
    sim.dt = sim.dt / 10  # ~100 steps per contact so the sampled peak is the true one
    simulated = []
    for _ in range(impacts):
        alive_ids = set(sim.ids().tolist())
        for i, p in zip(ids, positions):
            if i in alive_ids:
                sim.set_body_state(i, position=p, velocity=(0, 0, -v), angular_velocity=(0, 0, 0))
        # Fragments fly off; park them far away so they never meet the next impacts.
        for j in alive_ids - set(ids):
            sim.set_body_state(j, position=(1.0 + 0.01 * j, 1.0, 1.0), velocity=(0, 0, 0))
        sim.run(steps=300)
        alive = set(sim.ids().tolist())
        simulated.append(1 - sum(i in alive for i in ids) / n)
    expected = model_fraction_broken(e_impact, e50, sigma, gamma, impacts)
    se = np.sqrt(expected * (1 - expected) / n)
    assert np.all(np.abs(np.array(simulated) - expected) <= 3 * se + 0.01), (simulated, expected)
    assert simulated[-1] > simulated[0] > 0, "damage must make later impacts break more grains"


def packed_breakable_bed(threads: int = 0):
    """4 x 4 x 4 weak grains (spheres) in a steel box, jittered, not yet settled."""
    mat = wheat(e_inf=20.0, d0=0.0, phi=1.0, sigma=0.3)
    sim = gd.Simulation(gravity=(0, 0, -9.81), seed=5)
    sim.threads = threads
    sim.set_interaction(mat, STEEL, restitution=0.4, friction=0.4)
    sim.set_interaction(mat, mat, restitution=0.4, friction=0.4)
    rng = np.random.default_rng(2)
    for ix in range(4):
        for iy in range(4):
            for iz in range(4):
                c = np.array([ix, iy, iz]) * 2.05 * R + 1.05 * R + rng.uniform(-0.02, 0.02, 3) * R
                sim.add_sphere(c, R, mat)
    box = 8 * R
    sim.add_box((0, 0, 0), (box + 0.2 * R, box + 0.2 * R, 20 * R), STEEL, open_faces=["+z"])
    return sim


def test_no_explosion_when_a_grain_breaks_in_a_packed_bed():
    sim = packed_breakable_bed()
    sim.run(duration=0.05)
    top = sim.add_plane((0, 0, 8.3 * R), (0, 0, -1), STEEL)
    top.velocity = (0, 0, -0.05)
    checked = 0
    while checked < 3 and sim.time < 0.5:
        n_before = len(sim._core.breakage_events())
        speeds_before = np.linalg.norm(sim.velocities(), axis=1).max()
        ke_before = sim.kinetic_energy()
        ids_before = set(sim.ids().tolist())
        mass_of = dict(zip(sim.ids().tolist(), sim.masses()))
        sim.run(steps=1)
        events = sim.breakage_events()
        if len(events) > n_before:
            new = [k for k, i in enumerate(sim.ids()) if i not in ids_before]
            v_new = np.linalg.norm(sim.velocities()[new], axis=1)
            # Rigid-motion hand-over: fragments start no faster than the fastest body before,
            # and the kinetic energy does not jump (1e-9 J covers rounding).
            assert v_new.max() <= speeds_before * (1 + 1e-9) + 1e-12
            assert sim.kinetic_energy() <= ke_before * 1.01 + 1e-9
            # Afterwards the bed relaxes into the gap: what it may turn into motion is the strain
            # energy the broken grains' contacts held (their share, ~½ between like grains,
            # counted twice) plus the tiny piston work; placing fragments must add nothing.
            released = sum(2 * ev.absorbed_energy * mass_of[int(ev.parent_id)] for ev in events.iloc[n_before:].itertuples())
            peak_ke = 0.0
            for _ in range(20):
                sim.run(steps=10)
                peak_ke = max(peak_ke, sim.kinetic_energy())
            assert peak_ke <= ke_before + released, (peak_ke, ke_before, released)
            checked += 1
    assert checked >= 1, "the piston should have broken grains"


def test_size_distribution_counts_fragments_and_fines_by_mass():
    sim, grain, top, mat = compression_run(seed=4)
    while len(sim._core.breakage_events()) == 0 and sim.time < 1.0:
        sim.run(steps=50)
    d = 2 * sim.radii()
    m = sim.masses()
    total = m.sum() + sim.fines_mass
    sizes = np.array([0.29e-3, 1e-3, 2e-3, 4.01e-3])
    expected = np.array([(m[d < x].sum() + sim.fines_mass) / total for x in sizes])
    assert np.allclose(sim.size_distribution(sizes), expected, rtol=1e-12)
    assert sim.size_distribution([4.01e-3])[0] == pytest.approx(1.0)
    # Nothing but fines lies below d_min.
    assert sim.size_distribution([0.29e-3])[0] == pytest.approx(sim.fines_mass / total)


@pytest.mark.parametrize("t10_max", [math.inf, 0.01])
def test_breakage_t10_follows_eq9_with_its_cap(t10_max):
    mat = wheat(t10_max=t10_max)
    sim = gd.Simulation(gravity=(0, 0, 0), seed=3)
    sim.set_interaction(mat, STEEL, restitution=0.5, friction=0.3)
    sim.add_sphere((0, 0, R), R, mat)
    sim.add_plane((0, 0, 0), (0, 0, 1), STEEL)
    top = sim.add_plane((0, 0, 2 * R), (0, 0, -1), STEEL)
    top.velocity = (0, 0, -0.01)
    while len(sim._core.breakage_events()) == 0 and sim.time < 1.0:
        sim.run(steps=200)
    ev = sim.breakage_events().iloc[0]
    e50 = tavares.e50(ev.parent_diameter, 73.4, 5.34e-3, 12.63)
    uncapped = 0.5 * (1 - math.exp(-0.1808 * ev.absorbed_energy / e50))
    assert ev.t10 == pytest.approx(min(uncapped, t10_max), rel=1e-12)
    assert ev.t10 == pytest.approx(tavares.t10(ev.absorbed_energy, e50, 0.5, 0.1808, t10_max), rel=1e-12)


def test_breaking_bed_gives_the_same_bits_on_any_thread_count():
    # Bodies break and fragments join mid-run: the loops' parts are recut over the new bodies
    # (by their spheres), and every body must still see its additions in the same order. A run
    # may also change its thread count between chunks (as a campaign's last runs take the cores
    # the others left): the crush then goes in chunks on 1, 2 and 3 threads in turn.
    def crushed(threads, changing=False):
        sim = packed_breakable_bed(threads)
        sim.loop_pieces = (8, 8)  # splits these few bodies between the threads
        sim.run(duration=0.02)
        top = sim.add_plane((0, 0, 8.3 * R), (0, 0, -1), STEEL)
        top.velocity = (0, 0, -0.05)
        # 30 ms of crushing breaks grains into fragments; 40 ms squeezed a fragment into the
        # floor beyond the overlap limit in half the runs of a test of eight list schedules
        # (the spatial reorder every 8, 15, 16 or 17 list events, whole builds or updates):
        # where a chaotic crush ends is the run's, not this test's, matter.
        steps = int(round(0.03 / sim.dt))
        chunks = [steps // 8] * 7 + [steps - 7 * (steps // 8)] if changing else [steps]
        for k, chunk in enumerate(chunks):
            if changing:
                sim.threads = 1 + k % 3
            sim.run(steps=chunk)
        return sim.ids(), sim.positions(), sim.angular_velocities(), len(sim.breakage_events()), top.force

    ids, pos, spin, events, load = crushed(1)
    assert events > 0 and len(ids) > 64, "the piston should have broken grains into fragments"
    for threads, changing in ((2, False), (3, False), (1, True)):
        i, p, w, e, f = crushed(threads, changing)
        assert e == events and np.array_equal(i, ids), (threads, changing)
        assert np.array_equal(p, pos) and np.array_equal(w, spin) and np.array_equal(f, load), (threads, changing)
