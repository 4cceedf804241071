"""chargedem: fast, validated discrete-element simulation of charged granular matter.

SI units throughout: lengths [m], masses [kg], times [s], forces [N], charges [C].

Quick start::

    from chargedem import Config, Simulation
    sim = Simulation(Config())          # the paper's reference bed
    sim.prepare()                       # insert, settle, compress to phi, hold
    sim.start_shear()                   # walls at +-v_w along x
    sim.step(10_000)
"""

from chargedem._core import __version__
from chargedem.config import Config, ConfigError
from chargedem.simulation import CheckpointError, Simulation

__all__ = ["Config", "ConfigError", "Simulation", "CheckpointError", "__version__"]
