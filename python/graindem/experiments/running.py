"""Pieces every experiment shares: the [output] section, running until a condition."""
from __future__ import annotations

import weakref

import numpy as np

import graindem as gd
from graindem.core_share import current_share
from graindem.experiments.config import Field, read_section
from graindem.experiments.grains import GrainFactory
from graindem.experiments.physics import read_physics
from graindem.progress import Progress

__all__ = ["OUTPUT_FIELDS", "read_output", "read_run_sections", "start_run", "run_until"]

OUTPUT_FIELDS = {
    "vtk_interval": Field(dimension="time", unit="s", min=0.0, max=1e3, default=0.0,
                          help="simulated time between ParaView frames (0: none)"),
    "threads": Field(kind="integer", min=0, max=1024, default=0, help="0: every core the run may use (in a local campaign, its share, which grows as the other runs end); results do not depend on it"),
}


def read_output(config: dict) -> dict:
    return read_section(config, "output", OUTPUT_FIELDS)


def read_run_sections(config: dict, factory=None):
    """The sections every experiment reads besides its own, checked: materials and contacts,
    grains (`factory`, if already made) and output. Returns (physics, factory, output)."""
    physics = read_physics(config)
    factory = factory if factory is not None else GrainFactory(config)
    return physics, factory, read_output(config)


def start_run(config: dict, seed: int, folder, section: str, p: dict, factory=None, **extra):
    """What every experiment starts with: its materials, grains (`factory`, if already made)
    and output settings read from the config; the parameters used recorded in the run folder
    (if any): its own section `p`, the grains, any `extra` sections, output, materials and
    contacts; a random stream and a simulation under gravity with the contacts set.
    Returns (physics, factory, output, rng, sim)."""
    physics, factory, output = read_run_sections(config, factory)
    if folder is not None:
        folder.record_parameters({section: p, "grains": factory.cfg, **extra, "output": output, "wheat": physics.wheat,
                                  "wall": physics.wall, "wheat_wheat": physics.wheat_wheat,
                                  "wheat_wall": physics.wheat_wall})
    sim = gd.Simulation(gravity=(0.0, 0.0, -9.81), seed=seed)
    physics.apply(sim)
    return physics, factory, output, np.random.default_rng(seed), sim


# The runs set to every core they may use (threads = 0): in a local campaign that share of the
# cores grows as the stage's other runs end, and run_until follows it.
_sharing: weakref.WeakSet = weakref.WeakSet()


def setup_output(sim: gd.Simulation, output: dict, folder) -> None:
    """Threads, and VTU/PVD frames into the run folder when asked for (needs sim.dt set)."""
    sim.threads = output["threads"]
    if output["threads"] == 0:
        _sharing.add(sim)
    if folder is not None and output["vtk_interval"] > 0:
        sim.write_vtk(folder.vtk_dir(), every=max(1, int(round(output["vtk_interval"] / sim.dt))))


def run_until(sim: gd.Simulation, duration: float, interval: float, stop=None, sample=None,
              progress: bool = False, label: str = "run") -> bool:
    """Run for up to `duration` s; every `interval` s call sample(sim), then stop(sim).

    Runs in chunks of `interval`, each one engine call, and reads the simulation between them.
    The chunks are counted in the current time step: breakage makes it shorter (it follows the
    smallest fragment), and a run counted in the steps of its start would end early. Returns
    True when stop() ended it."""
    start = sim.time
    end = start + duration
    total = max(1, int(round(duration / sim.dt)))   # for the progress bar, in the first step
    bar = Progress(total, label) if progress else None

    def steps_left() -> int:
        return int(round((end - sim.time) / sim.dt))

    try:
        while True:
            _follow_core_share(sim)
            every = max(1, int(round(interval / sim.dt)))
            sim.run(steps=min(every, max(1, steps_left())))
            if bar is not None:
                done = min(total, int(round(total * (sim.time - start) / duration))) if duration > 0 else total
                bar.update(done, f"t = {sim.time:.4g} s, kinetic energy {sim.kinetic_energy():.3g} J")
            if sample is not None:
                sample(sim)
            if stop is not None and stop(sim):
                return True
            if steps_left() < 1:
                return False
    finally:
        if bar is not None:
            bar.close()


def _follow_core_share(sim: gd.Simulation) -> None:
    """A run on every core it may use takes its campaign's current share of them."""
    share = current_share() if sim in _sharing else None
    if share is not None and share != sim.threads:
        sim.threads = share

