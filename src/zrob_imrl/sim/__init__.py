"""Physics of the built-in simulated rig: the arms (Pendubot model with drum contact) and the microphone.

    from zrob_imrl.sim import simulate, render
    result = simulate(plan)                      # default arms, drum and integrator
    audio = render(result.hits, duration=1.5, t_start=-0.3)
"""

from .acoustics import AcousticParams, hit_templates, render
from .arm import (DEFAULT_ARMS, ArmParams, ArmTrace, DrumParams, Hit, SimParams, SimResult,
                  default_arm, hold_angle, simulate, simulate_arm, static_phi)

__all__ = ["DEFAULT_ARMS", "AcousticParams", "ArmParams", "ArmTrace", "DrumParams", "Hit",
           "SimParams", "SimResult", "default_arm", "hit_templates", "hold_angle", "render", "simulate",
           "simulate_arm", "static_phi"]
