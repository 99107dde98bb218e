"""Walls beyond the plane: cylinders, rectangles, rotation about an axis, and the torque walls report."""
import math

import numpy as np
import pytest

import graindem as gd

R = 2e-3
WHEAT = gd.Material("wheat", density=1300.0, shear_modulus=6.484e7, poisson=0.42)
STEEL = gd.Material("steel", density=7800.0, shear_modulus=1e15, poisson=0.3)


def sim_with(gravity, restitution=0.3, friction=0.3):
    sim = gd.Simulation(gravity=gravity, seed=1)
    sim.set_interaction(WHEAT, STEEL, restitution=restitution, friction=friction)
    sim.set_interaction(WHEAT, WHEAT, restitution=restitution, friction=friction)
    return sim


def weight():
    return 1300.0 * 4 / 3 * math.pi * R**3 * 9.81


def test_sphere_at_rest_against_the_inside_of_a_cylinder_loads_it_with_its_weight():
    # Gravity across the axis: the sphere settles on the lateral surface from inside.
    sim = sim_with((-9.81, 0, 0))
    sim.add_sphere((-0.005, 0, 0.01), R, WHEAT)
    cyl = sim.add_cylinder((0, 0, 0), (0, 0, 1), 0.01, 0.02, STEEL)
    sim.run(duration=0.3)
    # Damped to rest: the load is the weight (1e-4 relative: residual motion after 0.3 s).
    assert cyl.force == pytest.approx([-weight(), 0, 0], rel=1e-4, abs=1e-6 * weight())
    x = sim.positions()[0, 0]
    assert -0.01 + R - 0.05 * R < x < -0.01 + R, "the sphere rests on the inner surface"


def test_capped_cylinder_holds_a_sphere_on_its_end_disc():
    sim = sim_with((0, 0, -9.81))
    sim.add_sphere((0.003, 0, 0.005), R, WHEAT)
    cyl = sim.add_cylinder((0, 0, 0), (0, 0, 1), 0.01, 0.02, STEEL, capped=True)
    sim.run(duration=0.3)
    assert cyl.force[2] == pytest.approx(-weight(), rel=1e-4)
    assert 0 < sim.positions()[0, 2] < R


def test_wall_torque_about_its_pivot_is_lever_cross_load():
    sim = sim_with((0, 0, -9.81))
    x0 = 0.03
    sim.add_sphere((x0, 0, R), R, WHEAT)
    plane = sim.add_plane((0, 0, 0), (0, 0, 1), STEEL)
    sim.run(duration=0.2)
    load = plane.force
    assert load[2] == pytest.approx(-weight(), rel=1e-4)
    # The sphere presses at (x0, 0, ~0); torque about the pivot (the plane's point, the origin).
    assert plane.torque == pytest.approx(np.cross([x0, 0, 0], load), rel=1e-3, abs=1e-9)


def test_a_rotating_plane_turns_its_normal_by_omega_t():
    sim = sim_with((0, 0, 0), friction=0.0)
    probe = sim.add_sphere((1.0, 1.0, 1.0), R, WHEAT)  # far away: only gives the run a time step
    plane = sim.add_plane((0, 0, 0), (0, 0, 1), STEEL)
    omega = 0.5
    plane.set_rotation((0, 0, 0), (0, omega, 0))
    sim.run(duration=1.0)
    angle = omega * sim.time
    plane.set_rotation((0, 0, 0), (0, 0, 0))
    normal = np.array([math.sin(angle), 0.0, math.cos(angle)])
    # A sphere just touching the turned plane is pushed along its normal.
    sim.set_body_state(probe, position=normal * 0.999 * R, velocity=(0, 0, 0))
    sim.run(steps=1)
    f = -plane.force
    assert np.linalg.norm(f) > 0
    assert f / np.linalg.norm(f) == pytest.approx(normal, abs=1e-6)


def test_moving_plane_drags_a_resting_sphere_by_friction():
    # A plate sliding under a sphere: the contact uses the wall's velocity, so friction starts it
    # moving the plate's way (and spinning it: it ends up rolling at 2/7 of the plate speed).
    sim = sim_with((0, 0, -9.81), friction=0.5)
    sim.add_sphere((0, 0, R), R, WHEAT)
    plate = sim.add_plane((0, 0, 0), (0, 0, 1), STEEL)
    sim.run(duration=0.05)
    plate.velocity = (0.1, 0, 0)
    sim.run(duration=0.3)
    v = sim.velocities()[0, 0]
    assert v == pytest.approx(2 / 7 * 0.1, rel=0.02)


def slide(add_wall, start=(0.002, 0.002), duration=0.03) -> gd.Simulation:
    """A sphere launched sliding, without spin, over a wall lying in z = 0."""
    sim = sim_with((0, 0, -9.81))
    add_wall(sim)
    sim.add_sphere(center=(*start, R), radius=R, material=WHEAT, velocity=(0.3, 0.05, 0.0))
    sim.run(duration=duration)
    return sim


def test_a_sphere_slides_over_a_rectangle_as_over_its_plane():
    rect = lambda sim: sim.add_rectangle((0, 0, 0), (0.02, 0, 0), (0, 0.01, 0), STEEL)
    plane = lambda sim: sim.add_plane((0, 0, 0), (0, 0, 1), STEEL)
    on_rect, on_plane = slide(rect), slide(plane)
    x, y, _ = on_rect.positions()[0]
    # The path crosses the rectangle's diagonal (y = x/2, from above it to below), where a
    # two-triangle mesh changes face, and stays over the face. Over the face the rectangle's
    # contact is the plane's (the same corner, the same arithmetic), so the runs agree to the bit.
    assert y < x / 2 and x < 0.02 - R and y < 0.01 - R
    for get in ("positions", "velocities", "angular_velocities"):
        np.testing.assert_array_equal(getattr(on_rect, get)(), getattr(on_plane, get)())
    # Past an edge there is nothing: a sphere beyond it falls freely.
    off = slide(rect, start=(0.02 + 1.01 * R, 0.005), duration=0.02)
    assert off.positions()[0, 2] == pytest.approx(R - 0.5 * 9.81 * off.time**2, rel=1e-9)


def test_a_rectangle_needs_perpendicular_edges():
    sim = sim_with((0, 0, -9.81))
    with pytest.raises(ValueError, match=r"edge_b = \[0.001, 0.01, 0.0\] must be perpendicular to edge_a"):
        sim.add_rectangle((0, 0, 0), (0.01, 0, 0), (0.001, 0.01, 0), STEEL)
    with pytest.raises(ValueError, match=r"edge_a = \[0.0, 0.0, 0.0\] must be a non-zero vector"):
        sim.add_rectangle((0, 0, 0), (0, 0, 0), (0, 0.01, 0), STEEL)


def stacked_boxes(sim):
    """The repose test's two boxes as boxes: an upper one open at both ends on a longer lower one."""
    upper = sim.add_box((0, 0, 0.03), (0.04, 0.01, 0.08), STEEL, open_faces=("-z", "+z"))
    lower = sim.add_box((-0.03, 0, 0), (0.04, 0.01, 0.03), STEEL, open_faces=("+z",))
    return upper, lower


def test_a_box_side_ends_at_the_box_edges():
    # A sphere sliding (no friction) along the lower box's floor passes under the upper box's
    # left side at x = 0: that side ends at the upper box's open bottom, 30 mm up.
    sim = sim_with((0, 0, -9.81), friction=0.0)
    sim.add_sphere((0.01, 0.005, R), R, WHEAT, velocity=(-0.2, 0, 0))
    upper, lower = stacked_boxes(sim)
    sim.run(duration=0.1)
    assert sim.positions()[0, 0] == pytest.approx(0.01 - 0.2 * sim.time, rel=1e-9)
    assert sim.positions()[0, 0] < -0.009
    # At rest against the side y = 0 that both boxes have, a sphere loads the lower box's side
    # with its weight and the upper box not at all (not half each, as two planes would).
    sim = sim_with((0, -9.81, 0))
    sim.add_sphere((0.02, R, 0.015), R, WHEAT)
    upper, lower = stacked_boxes(sim)
    sim.run(duration=0.3)
    assert list(upper.force) == [0.0, 0.0, 0.0]
    assert lower.force == pytest.approx([0, -weight(), 0], rel=1e-4, abs=1e-6 * weight())
