"""The public Python API (DESIGN.md) exercised through `graindem`, against hand-derived results."""
from __future__ import annotations

import math
import os
import struct
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import graindem as gd

WHEAT = gd.Material("wheat", density=1300.0, shear_modulus=6.484e7, poisson=0.42)
IRON = gd.Material("iron", density=7500.0, shear_modulus=4.5e10, poisson=0.25)
G = 9.81
R = 2e-3


def rayleigh(m: gd.Material, r: float) -> float:
    # Written out here rather than taken from Material.rayleigh_time, so the test is independent.
    return math.pi * r * math.sqrt(m.density / m.shear_modulus) / (0.1631 * m.poisson + 0.8766)


def new_sim(gravity=(0.0, 0.0, -G), seed=1) -> gd.Simulation:
    sim = gd.Simulation(gravity=gravity, seed=seed)
    sim.set_interaction(WHEAT, WHEAT, restitution=0.405, friction=0.322, rolling_friction=0.039, rolling_model="cdt")
    sim.set_interaction(WHEAT, IRON, restitution=0.399, friction=0.426, rolling_friction=0.179, rolling_model="cdt")
    return sim


def small_bed(n: int, seed: int = 3) -> gd.Simulation:
    """n spheres with random velocities and spins dropped into a narrow box: after 8000 steps
    (0.05 s) about one contact per sphere, still sliding and rolling."""
    sim = new_sim(seed=seed)
    rng = np.random.default_rng(seed)
    side = 4
    a = 2.2 * R
    for k in range(n):
        layer, cell = divmod(k, side * side)
        iy, ix = divmod(cell, side)
        c = ((ix + 0.5) * a, (iy + 0.5) * a, (layer + 0.5) * a)
        c = tuple(np.add(c, rng.uniform(-0.05 * R, 0.05 * R, 3)))
        sim.add_sphere(c, R, WHEAT, velocity=rng.uniform(-0.2, 0.2, 3), angular_velocity=rng.uniform(-50, 50, 3))
    sim.add_box((0.0, 0.0, 0.0), (side * a, side * a, 1.0), IRON)
    return sim


def resting_sphere(settle: float = 0.02):
    """A sphere lowered onto a plane, left until its oscillation has died away.

    Damping ratio about 0.25 (e = 0.399) at a contact frequency of about 1e4 rad/s (Hertz
    stiffness at the static overlap of ~0.1 µm): after 0.02 s the oscillation has decayed by
    ~e^-60, far below the 1e-6 the tests below resolve."""
    sim = new_sim()
    plane = sim.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material=IRON)
    sim.add_sphere(center=(0, 0, R), radius=R, material=WHEAT)
    sim.run(duration=settle)
    return sim, plane


# ---------------------------------------------------------------- errors name field and range

@pytest.mark.parametrize("radius", [0.0, -1e-3, float("nan"), 1e3])
def test_bad_radius_names_field_and_range(radius):
    sim = new_sim()
    with pytest.raises(ValueError, match=r"radius = .* allowed range \[.*\] m"):
        sim.add_sphere(center=(0, 0, 0), radius=radius, material=WHEAT)


def test_dt_above_rayleigh_is_refused_with_the_limit():
    sim = new_sim()
    sim.add_sphere(center=(0, 0, 0), radius=R, material=WHEAT)
    tr = rayleigh(WHEAT, R)
    with pytest.raises(ValueError, match=r"dt = .* above the Rayleigh time .*allowed: \(0, .*\] s"):
        sim.dt = 1.5 * tr
    sim.dt = 0.5 * tr  # below the limit: accepted
    assert sim.dt == 0.5 * tr


@pytest.mark.parametrize("skin", [-1e-4, float("nan"), float("inf")])
def test_bad_skin_names_the_value_and_what_is_allowed(skin):
    sim = gd.Simulation()
    with pytest.raises(ValueError, match=r"skin = .* m must be >= 0 and finite"):
        sim.skin = skin


def test_gravity_turned_mid_run_acts_from_the_next_step_and_is_checkpointed(tmp_path):
    # A free sphere under velocity Verlet: exact in a constant field, and the first step after
    # the change still half-kicks with the force computed before it, (g1 - g2)·dt/2 in all.
    sim = gd.Simulation(gravity=(0.0, 0.0, -G), seed=1)
    sim.add_sphere(center=(0, 0, 0), radius=R, material=WHEAT)
    sim.run(steps=100)
    dt, g2 = sim.dt, (3.0, 0.0, -4.0)
    sim.gravity = g2
    assert sim.gravity == g2
    sim.run(steps=50)
    expected = np.multiply((0.0, 0.0, -G), 100 * dt + 0.5 * dt) + np.multiply(g2, 50 * dt - 0.5 * dt)
    np.testing.assert_allclose(sim.velocities()[0], expected, rtol=1e-12, atol=1e-15)
    sim.save(tmp_path / "turned.ckpt")
    assert gd.Simulation.load(tmp_path / "turned.ckpt").gravity == g2
    with pytest.raises(ValueError, match=r"gravity = .*nan.* must be three finite numbers"):
        sim.gravity = (0.0, float("nan"), -G)


def test_dt_set_then_smaller_sphere_added_is_refused_at_run():
    sim = new_sim()
    sim.add_sphere(center=(0, 0, 0), radius=R, material=WHEAT)
    sim.dt = 0.9 * rayleigh(WHEAT, R)
    sim.add_sphere(center=(0, 0, 0.1), radius=R / 4, material=WHEAT)
    with pytest.raises(ValueError, match=r"dt = .* above the Rayleigh time"):
        sim.run(steps=1)


def test_missing_interaction_pair_names_both_materials():
    sim = gd.Simulation(gravity=(0, 0, -G), seed=1)
    sim.set_interaction(WHEAT, WHEAT, restitution=0.4, friction=0.3)
    sim.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material=IRON)
    sim.add_sphere(center=(0, 0, 0.01), radius=R, material=WHEAT)
    with pytest.raises(ValueError, match=r"no interaction set between materials '(wheat|iron)' and '(iron|wheat)'.*set_interaction"):
        sim.run(steps=1)


def test_unknown_rolling_model_lists_the_allowed_ones():
    sim = gd.Simulation()
    with pytest.raises(ValueError, match=r"rolling_model = 'sticky'.*'cdt'.*'epsd'"):
        sim.set_interaction(WHEAT, IRON, restitution=0.4, friction=0.3, rolling_friction=0.1, rolling_model="sticky")


@pytest.mark.parametrize("field,value", [("restitution", 1.5), ("restitution", 0.0), ("friction", -0.1),
                                         ("rolling_friction", -1.0)])
def test_bad_interaction_value_names_field_and_range(field, value):
    params = dict(restitution=0.4, friction=0.3, rolling_friction=0.05)
    params[field] = value
    with pytest.raises(ValueError, match=rf"{field} = .* allowed range \["):
        gd.Simulation().set_interaction(WHEAT, IRON, **params)


@pytest.mark.parametrize("field,value", [("density", -1.0), ("density", 0.0), ("shear_modulus", 0.0),
                                         ("shear_modulus", 1e16), ("poisson", 0.5), ("poisson", -1.0),
                                         ("density", float("nan"))])
def test_bad_material_value_names_field_and_range(field, value):
    props = dict(density=1300.0, shear_modulus=6.484e7, poisson=0.42)
    props[field] = value
    bad = gd.Material("bad", **props)
    with pytest.raises(ValueError, match=rf"Material\.{field} = .* allowed range \["):
        gd.Simulation().add_sphere(center=(0, 0, 0), radius=R, material=bad)


def test_excessive_overlap_stops_the_run_naming_step_time_and_body():
    sim = new_sim()
    sim.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material=IRON)
    body = sim.add_sphere(center=(0, 0, 0.2 * R), radius=R, material=WHEAT)  # overlap 0.8 R > 0.5 R
    with pytest.raises(gd.SimulationError, match=rf"overlap .* body id {body} and wall 0 .* step \d+, time "):
        sim.run(steps=1)


def test_run_duration_without_particles_gives_a_clear_error():
    # dt is 0 until a particle is added: run(duration=) once divided by it (ZeroDivisionError).
    sim = gd.Simulation()
    sim.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material=IRON)
    with pytest.raises(ValueError, match="needs a time step.*sim.dt"):
        sim.run(duration=0.1)


def test_no_self_interaction_needed_for_a_material_with_one_body():
    # One wheat sphere hitting one iron sphere (Chung & Ooi test 8 set-up): only wheat-iron can
    # occur. The check once asked for wheat-wheat as soon as there were two bodies in all.
    sim = gd.Simulation(gravity=(0, 0, 0))
    sim.set_interaction(WHEAT, IRON, restitution=0.5, friction=0.3)
    sim.add_sphere(center=(0, 0, 0.01), radius=R, material=WHEAT, velocity=(0, 0, -1))
    sim.add_sphere(center=(0, 0, 0), radius=5e-3, material=IRON)
    sim.run(steps=10)


# ---------------------------------------------------------------- time step and running

def test_default_dt_is_a_fifth_of_the_smallest_rayleigh_time():
    sim = new_sim()
    sim.add_sphere(center=(0, 0, 0), radius=R, material=WHEAT)
    # Relative 1e-12: the same formula in the same order, only rounding may differ.
    assert sim.dt == pytest.approx(0.2 * rayleigh(WHEAT, R), rel=1e-12)
    # A smaller sphere of a stiffer material sets the step from then on.
    sim.add_sphere(center=(0, 0, 0.1), radius=1e-3, material=IRON)
    expected = 0.2 * min(rayleigh(WHEAT, R), rayleigh(IRON, 1e-3))
    assert expected < 0.2 * rayleigh(WHEAT, R)
    assert sim.dt == pytest.approx(expected, rel=1e-12)


def test_run_steps_and_duration():
    sim = new_sim()
    sim.add_sphere(center=(0, 0, 0), radius=R, material=WHEAT)
    assert sim.run(steps=10) == 10
    assert sim.step == 10
    assert sim.time == pytest.approx(10 * sim.dt, rel=1e-12)
    duration = 1e-3
    done = sim.run(duration=duration)
    assert done == round(duration / sim.dt)
    assert sim.time == pytest.approx((10 + done) * sim.dt, rel=1e-12)
    for bad in (dict(), dict(steps=1, duration=1e-3), dict(steps=-1), dict(duration=-1.0)):
        with pytest.raises(ValueError):
            sim.run(**bad)


def test_observable_shapes_and_ids():
    sim = new_sim()
    ids = [sim.add_sphere(center=(0.01 * k, 0, 0), radius=R, material=WHEAT) for k in range(5)]
    sim.add_clump(gd.Clump([(-1e-3, 0, 0, 1.5e-3), (1e-3, 0, 0, 1.5e-3)]), center=(0, 0.02, 0), material=WHEAT)
    n = 6
    assert sim.count == n
    assert sorted(sim.ids()[:5]) == sorted(ids) and len(set(sim.ids())) == n
    for arr in (sim.positions(), sim.velocities(), sim.angular_velocities()):
        assert arr.shape == (n, 3) and arr.dtype == np.float64
    assert sim.masses().shape == (n,) and sim.radii().shape == (n,)
    np.testing.assert_allclose(sim.masses()[:5], WHEAT.density * 4 / 3 * math.pi * R**3, rtol=1e-12)


def test_free_fall_matches_the_parabola():
    # Velocity Verlet integrates a constant force exactly: what remains is rounding, ~1e-13
    # over these 8400 steps. A first-order integrator would be off by ~g t dt / 2, ~4e-5 relative.
    g = (0.0, 0.0, -G)
    x0, v0 = np.array([0.0, 0.0, 0.5]), np.array([0.3, -0.1, 1.0])
    sim = new_sim(gravity=g)
    sim.add_sphere(center=x0, radius=R, material=WHEAT, velocity=v0)
    sim.run(duration=0.05)
    t = sim.time
    disp = v0 * t + 0.5 * np.array(g) * t**2
    assert np.linalg.norm(sim.positions()[0] - x0 - disp) <= 1e-9 * np.linalg.norm(disp)
    assert np.linalg.norm(sim.velocities()[0] - v0 - np.array(g) * t) <= 1e-9 * np.linalg.norm(v0)


# ---------------------------------------------------------------- walls

def test_constant_wall_velocity_displacement():
    sim = new_sim(gravity=(0, 0, 0))
    plane = sim.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material=IRON)
    sim.add_sphere(center=(0, 0, 0.5), radius=R, material=WHEAT)  # far from the plane: the real step loop
    v = np.array([0.01, 0.0, -0.002])
    plane.velocity = v
    np.testing.assert_array_equal(plane.velocity, v)
    sim.run(steps=1000)
    # Sum of 1000 equal increments: rounding only.
    np.testing.assert_allclose(plane.displacement, v * sim.time, rtol=1e-12, atol=0)


def test_piecewise_linear_wall_profile_displacement():
    sim = new_sim(gravity=(0, 0, 0))
    plane = sim.add_plane(point=(0, 0, 0), normal=(0, 0, 1), material=IRON)
    sim.add_sphere(center=(0, 0, 0.5), radius=R, material=WHEAT)
    # Knots at whole steps: the step's midpoint velocity integrates each linear piece exactly.
    sim.dt = 1e-5
    knots = [(0.0, (0, 0, 0)), (0.01, (0, 0, -0.02)), (0.02, (0, 0, -0.02)), (0.03, (0, 0, 0.01))]
    plane.set_velocity_profile(knots)
    sim.run(steps=1500)  # t = 0.015, on the plateau
    np.testing.assert_allclose(plane.velocity, (0, 0, -0.02), rtol=1e-9)
    sim.run(steps=2500)  # t = 0.04, past the last knot: the last velocity is held
    # Areas by hand: ramp 0.01 x (-0.02)/2, plateau 0.01 x (-0.02), ramp from -0.02 to 0.01 over
    # 0.01 (mean -0.005), then 0.01 s at +0.01.
    expected = -0.0001 - 0.0002 - 0.00005 + 0.0001
    assert sim.time == pytest.approx(0.04, rel=1e-9)
    np.testing.assert_allclose(plane.displacement, (0, 0, expected), rtol=1e-9, atol=1e-15)


def test_wall_force_equals_weight_of_a_resting_sphere():
    sim, plane = resting_sphere()
    weight = sim.masses()[0] * G
    # The particle pushes the plane down with its weight once the oscillation is damped out.
    np.testing.assert_allclose(plane.force, (0, 0, -weight), rtol=0, atol=1e-6 * weight)
    assert abs(sim.velocities()[0, 2]) < 1e-6


def test_wall_removal_releases_the_particle():
    sim, plane = resting_sphere()
    x0, v0 = sim.positions()[0], sim.velocities()[0]
    plane.remove()
    assert not plane.enabled
    t0 = sim.time
    sim.run(duration=0.02)
    t = sim.time - t0
    # From removal on only gravity acts: the free-fall parabola, rounding aside.
    expected = x0 + v0 * t - np.array([0, 0, 0.5 * G * t**2])
    np.testing.assert_allclose(sim.positions()[0], expected, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(plane.force, (0, 0, 0))


# ---------------------------------------------------------------- restart and determinism

def test_checkpoint_continues_bit_identically(tmp_path):
    sim = small_bed(50)
    sim.run(steps=8000)  # the bed is forming: ~50 contacts, still moving
    pairs, _ = sim.contact_statistics()
    assert pairs > 20, "the save point must carry contact history"
    path = tmp_path / "bed.ckpt"
    sim.save(path)
    sim.run(steps=2000)
    restored = gd.Simulation.load(path, materials=[WHEAT, IRON])
    restored.run(steps=2000)
    assert restored.step == sim.step and restored.time == sim.time
    for name in ("ids", "positions", "velocities", "angular_velocities", "orientations"):
        a, b = getattr(sim, name)(), getattr(restored, name)()
        assert (a == b).all(), name


def test_results_do_not_depend_on_thread_count():
    runs = []
    for threads in (1, 2):
        sim = small_bed(200)
        sim.threads = threads
        sim.loop_pieces = (16, 16)  # so that a bed this small is split between the threads
        sim.run(steps=8000)
        runs.append(sim)
    one, two = runs
    assert one.contact_statistics()[0] > 100
    for name in ("ids", "positions", "velocities", "angular_velocities"):
        assert (getattr(one, name)() == getattr(two, name)()).all(), name


def test_loop_pieces_are_checked():
    sim = small_bed(10)
    assert sim.loop_pieces == (8192, 1024)
    with pytest.raises(ValueError, match="loop_pieces pairs = 0 must be an integer >= 1"):
        sim.loop_pieces = (0, 16)
    sim.loop_pieces = (64, 32)
    assert sim.loop_pieces == (64, 32)


@pytest.mark.parametrize("seed", [-5, 2**70 + 3])
def test_checkpoint_keeps_the_seed_as_given(tmp_path, seed):
    # The core folds seeds into 64 bits; such seeds once came back folded from a checkpoint.
    sim = gd.Simulation(seed=seed)
    sim.add_sphere(center=(0, 0, 0), radius=R, material=WHEAT)
    sim.save(tmp_path / "s.ckpt")
    assert gd.Simulation.load(tmp_path / "s.ckpt").seed == seed


# ---------------------------------------------------------------- output

def test_vtk_output_parses_with_expected_arrays(tmp_path):
    sim = small_bed(20)
    sim.write_vtk(tmp_path, every=10, prefix="bed")
    sim.run(steps=30)
    pvd = ET.parse(tmp_path / "bed.pvd").getroot()
    datasets = pvd.findall("./Collection/DataSet")
    assert len(datasets) == 2 * 4  # particles and walls for the frame at enable time and 3 more
    times = sorted({float(d.get("timestep")) for d in datasets})
    np.testing.assert_allclose(times, [k * 10 * sim.dt for k in range(4)], rtol=1e-9, atol=1e-15)
    particle_files = [d.get("file") for d in datasets if d.get("part") == "0"]
    for name in (d.get("file") for d in datasets):
        assert (tmp_path / name).is_file()
    piece = ET.parse(tmp_path / particle_files[-1]).getroot().find("./UnstructuredGrid/Piece")
    assert int(piece.get("NumberOfPoints")) == sim.count
    arrays = {a.get("Name"): a for a in piece.findall("./PointData/DataArray")}
    assert {"id", "radius", "velocity", "angular_velocity", "fracture_energy", "damage"} <= set(arrays)
    radii = np.array(arrays["radius"].text.split(), dtype=float)
    np.testing.assert_array_equal(radii, R)
    velocity = np.array(arrays["velocity"].text.split(), dtype=float).reshape(-1, 3)
    ids = np.array(arrays["id"].text.split(), dtype=np.int64)
    order = np.argsort(sim.ids())
    np.testing.assert_array_equal(velocity[np.argsort(ids)], sim.velocities()[order])


# ---------------------------------------------------------------- STL

# A 10 mm cube, in millimetres, with outward normals: (normal, three vertices counter-clockwise
# seen from outside).
_C = [(0, 0, 0), (10, 0, 0), (10, 10, 0), (0, 10, 0), (0, 0, 10), (10, 0, 10), (10, 10, 10), (0, 10, 10)]
_FACES = [((0, 0, -1), (0, 3, 2, 1)), ((0, 0, 1), (4, 5, 6, 7)), ((0, -1, 0), (0, 1, 5, 4)),
          ((0, 1, 0), (2, 3, 7, 6)), ((-1, 0, 0), (0, 4, 7, 3)), ((1, 0, 0), (1, 2, 6, 5))]


def cube_facets(flip_normals=False, inside_out=False):
    facets = []
    for n, (a, b, c, d) in _FACES:
        for tri in ((a, b, c), (a, c, d)):
            if inside_out:
                tri, n_ = tri[::-1], tuple(-x for x in n)
            else:
                n_ = n
            if flip_normals:
                n_ = tuple(-x for x in n_)
            facets.append((n_, [_C[i] for i in tri]))
    return facets


def write_ascii_stl(path, facets):
    lines = ["solid cube"]
    for n, tri in facets:
        lines += [f"  facet normal {n[0]} {n[1]} {n[2]}", "    outer loop"]
        lines += [f"      vertex {v[0]} {v[1]} {v[2]}" for v in tri]
        lines += ["    endloop", "  endfacet"]
    path.write_text("\n".join(lines + ["endsolid cube"]) + "\n")


def write_binary_stl(path, facets):
    # The header must not start with "solid", or readers take the file for ASCII.
    data = b"binary cube".ljust(80, b" ") + struct.pack("<I", len(facets))
    for n, tri in facets:
        data += struct.pack("<12fH", *n, *(x for v in tri for x in v), 0)
    path.write_bytes(data)


WRITERS = {"ascii": write_ascii_stl, "binary": write_binary_stl}


@pytest.mark.parametrize("kind", WRITERS)
def test_stl_in_millimetres_loads_with_scale(tmp_path, kind):
    path = tmp_path / f"cube_{kind}.stl"
    WRITERS[kind](path, cube_facets())
    sim = new_sim()
    sim.add_stl(path, scale=0.001, material=IRON, require_closed=True)
    # A sphere set on the top face (z = 10 mm once scaled) stays there, up to its overlap
    # (~1 µm under its own weight); at the wrong scale it would fall through or sit deep inside.
    sim.add_sphere(center=(0.005, 0.005, 0.010 + R), radius=R, material=WHEAT)
    sim.run(duration=0.01)
    z = sim.positions()[0, 2]
    assert 0.010 + R - 1e-5 < z <= 0.010 + R


@pytest.mark.parametrize("kind", WRITERS)
@pytest.mark.parametrize("defect,message", [(dict(flip_normals=True), "flipped normals"),
                                            (dict(inside_out=True), "inward normals")])
def test_stl_with_wrong_normals_is_refused(tmp_path, kind, defect, message):
    path = tmp_path / f"bad_{kind}.stl"
    WRITERS[kind](path, cube_facets(**defect))
    with pytest.raises(ValueError, match=message):
        new_sim().add_stl(path, scale=0.001, material=IRON)


# ---------------------------------------------------------------- clump mass properties

def test_two_sphere_union_volume_and_centre_against_closed_form():
    r1, r2, d = 1.0e-3, 0.7e-3, 1.2e-3
    clump = gd.Clump([(0, 0, 0, r1), (d, 0, 0, r2)])
    lens = math.pi * (r1 + r2 - d) ** 2 * (d * d + 2 * d * r2 - 3 * r2**2 + 2 * d * r1 + 6 * r1 * r2 - 3 * r1**2) / (12 * d)
    volume = 4 / 3 * math.pi * (r1**3 + r2**3) - lens
    # The lens is two caps cut by the radical plane; a cap of height h of a sphere of radius r has
    # volume pi h^2 (3r - h)/3 and its centroid 3(2r - h)^2 / (4(3r - h)) from the sphere's centre.
    xp = (d * d + r1 * r1 - r2 * r2) / (2 * d)
    h1, h2 = r1 - xp, r2 - (d - xp)
    cap = lambda r, h: math.pi * h * h * (3 * r - h) / 3  # noqa: E731
    arm = lambda r, h: 3 * (2 * r - h) ** 2 / (4 * (3 * r - h))  # noqa: E731
    moment = 4 / 3 * math.pi * r2**3 * d - cap(r1, h1) * arm(r1, h1) - cap(r2, h2) * (d - arm(r2, h2))
    assert cap(r1, h1) + cap(r2, h2) == pytest.approx(lens, rel=1e-12)  # the two formulas agree
    # Clump documents ~1e-5 relative accuracy at resolution 400; 3e-5 leaves room for the grid.
    assert clump.volume == pytest.approx(volume, rel=3e-5)
    # Summing the spheres would count the lens (5 % of the union, 1800 x the tolerance) twice.
    assert clump.volume < 4 / 3 * math.pi * (r1**3 + r2**3) - 0.9 * lens
    np.testing.assert_allclose(clump.center_of_mass, (moment / volume, 0, 0), rtol=3e-5, atol=3e-5 * d)


def test_a_clump_is_fixed_so_its_cached_mass_properties_hold():
    # Its mass properties are computed once and reused by every body made from it.
    given = np.array([(-1e-3, 0, 0, 1.5e-3), (1e-3, 0, 0, 1.5e-3)])
    clump = gd.Clump(given)
    given[0, 3] = 1e-2  # the caller's array is not the clump's
    assert clump.spheres[0, 3] == 1.5e-3
    with pytest.raises(ValueError, match="read-only"):
        clump.spheres[0, 3] = 1e-2
    with pytest.raises(AttributeError):
        clump.spheres = given
    # A body takes the clump's properties: the mass is the union's volume times the density.
    sim = new_sim()
    sim.add_clump(clump, center=(0, 0, 0), material=WHEAT)
    assert sim.masses()[0] == pytest.approx(clump.volume * WHEAT.density, rel=1e-12)


def _mc_union(spheres: np.ndarray, n: int, seed: int):
    """Monte Carlo volume, first and second moments of a union of spheres, with standard errors."""
    rng = np.random.default_rng(seed)
    lo = (spheres[:, :3] - spheres[:, 3:]).min(axis=0)
    hi = (spheres[:, :3] + spheres[:, 3:]).max(axis=0)
    box = np.prod(hi - lo)
    sums = {}
    chunk = 500_000
    for _ in range(n // chunk):
        p = rng.uniform(lo, hi, size=(chunk, 3))
        d2 = ((p[:, None, :] - spheres[None, :, :3]) ** 2).sum(axis=2)
        inside = (d2 <= spheres[None, :, 3] ** 2).any(axis=1).astype(float)
        r2 = (p**2).sum(axis=1)
        # Integrands of volume, x, and inertia about the origin I = (r^2 delta - x x^T).
        f = {"V": inside, **{f"x{i}": inside * p[:, i] for i in range(3)}}
        for i in range(3):
            for j in range(3):
                f[f"I{i}{j}"] = inside * ((r2 if i == j else 0.0) - p[:, i] * p[:, j])
        for k, v in f.items():
            s, s2 = sums.get(k, (0.0, 0.0))
            sums[k] = (s + v.sum(), s2 + (v * v).sum())
    m = n // chunk * chunk
    mean = {k: box * s / m for k, (s, s2) in sums.items()}
    se = {k: box * math.sqrt(max(s2 / m - (s / m) ** 2, 0.0) / m) for k, (s, s2) in sums.items()}
    return mean, se


def test_ellipsoid_clump_mass_properties_against_monte_carlo():
    clump = gd.Clump.ellipsoid(6.35e-3, 3.5e-3, 2.83e-3, 5)
    mean, se = _mc_union(clump.spheres, 3_000_000, seed=7)
    # 5 standard errors of the MC estimate (~6e-4 relative on the volume): a chance failure is
    # below 1e-6; the engine's own quadrature error (~1e-5) is negligible beside it.
    k = 5.0
    assert abs(clump.volume - mean["V"]) < k * se["V"]
    com = np.array([mean[f"x{i}"] for i in range(3)]) / mean["V"]
    # The clump is symmetric about its centre: centre of mass at the origin, both estimates.
    np.testing.assert_allclose(clump.center_of_mass, 0.0, atol=1e-12)
    np.testing.assert_allclose(com, 0.0, atol=k * max(se[f"x{i}"] for i in range(3)) / mean["V"])
    inertia = clump.inertia
    for i in range(3):
        for j in range(3):
            assert abs(inertia[i, j] - mean[f"I{i}{j}"]) < k * se[f"I{i}{j}"], (i, j)
    # A sum over spheres would count the overlaps twice: far outside these bounds.
    spheres_sum = (4 / 3 * math.pi * clump.spheres[:, 3] ** 3).sum()
    assert spheres_sum - mean["V"] > 100 * se["V"]


def test_ellipsoid_builder_reports_its_fit():
    length, width, thickness = 6.35e-3, 3.5e-3, 2.83e-3
    clump = gd.Clump.ellipsoid(length, width, thickness, 5)
    assert len(clump.spheres) == 5
    assert abs(clump.fit.volume_error) < 1e-3
    assert clump.volume == pytest.approx(math.pi / 6 * length * width * thickness, rel=1e-3)
    # The end spheres touch the tips by construction: the length is exact up to the root finder.
    assert abs(clump.fit.length_error) < 1e-9
    assert clump.extent()[0] == pytest.approx(length, rel=1e-9)


# A parent that starts the engine's threads (by a run, or by a simulation's own pool), forks,
# and runs in the child; in a fresh interpreter, so that no earlier test has started them.
FORKED_RUN = """
import os, signal, sys, time
import graindem as gd
wheat = gd.Material("wheat", density=1300.0, shear_modulus=6.484e7, poisson=0.42)
def new():
    sim = gd.Simulation()
    sim.set_interaction(wheat, wheat, restitution=0.4, friction=0.3, rolling_friction=0.0)
    sim.add_plane((0, 0, 0), (0, 0, 1), wheat)
    sim.add_sphere(center=(0, 0, 4e-3), radius=2e-3, material=wheat)
    return sim
sim = new()
if sys.argv[1] == "run":
    sim.run(steps=10)
else:
    sim.threads = 2
read, write = os.pipe()
pid = os.fork()
if pid == 0:
    try:
        sim.run(steps=10)
        message = "ran"
    except RuntimeError as exc:
        message = str(exc)
    os.write(write, message.encode())
    os._exit(0)
os.close(write)
deadline = time.monotonic() + 30
while os.waitpid(pid, os.WNOHANG) == (0, 0):
    if time.monotonic() > deadline:
        os.kill(pid, signal.SIGKILL)
        sys.exit("the forked child hung")
    time.sleep(0.05)
print(os.read(read, 4096).decode())
sim.run(steps=10)   # the parent's engine is unharmed
"""


@pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")
@pytest.mark.parametrize("started_by", ["run", "threads"])
def test_a_run_forked_after_the_engine_threads_started_is_refused_not_hung(started_by):
    # A fork copies no thread: a child's run would wait for ever on the parent's engine threads.
    done = subprocess.run([sys.executable, "-c", FORKED_RUN, started_by], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "forked" in done.stdout and "'spawn'" in done.stdout, done.stdout
