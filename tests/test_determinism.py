"""A seed gives bit-identical runs in any process: the same walk in fresh processes whose heaps are laid out
differently sends the same torques, bit for bit.

Two identical fresh processes lay out their heaps alike (address randomization moves whole pages), so they
would not show arithmetic that depends on where its arrays lie, as SIMD kernels that peel an unaligned head
do. Here each child first allocates and keeps arrays of odd sizes at odd offsets (one child also imports
more modules) and walks once per layout, with more such arrays before each walk. Such arithmetic gives one
of a few results by alignment, so several layouts are needed to catch it: the Python reference core, whose
proxsuite module rounds with its buffers' alignment, fails this; the compiled core, the default, must not.
"""

import pickle
import subprocess
import sys

import numpy as np
import pytest

STEPS = 4  # swings, touchdowns and transfers on both feet
SEED = 3
HEAP_SHIFTS = ((0, 5, 17), (41, 8, 100))  # per child, one walk after each

_CHILD = """
import pickle, sys
import numpy as np
shifts = [int(s) for s in sys.argv[2].split(",")]
if shifts[0]:
    import scipy.spatial  # more modules loaded before the controller's: another heap again
from atlas_env.controller.controller import ControllerConfig
from atlas_env.envs.simulation import AtlasSimulation
from atlas_env.envs.walk import run_walking

torques = []
step = AtlasSimulation.step
def recording_step(sim, torque):
    torques.append(np.array(torque, dtype=float))
    step(sim, torque)
AtlasSimulation.step = recording_step
keep, runs = [], []
for shift in shifts:
    keep += [np.empty(n)[n % 3:] for n in range(1, shift + 1)] + [bytearray(8 * n + 24) for n in range(shift)]
    torques.clear()
    result = run_walking(speed_mps=0.4, steps={steps}, effects=sys.argv[1], seed={seed}, config=ControllerConfig())
    runs.append((shift, result.fell, np.stack(torques)))
sys.stdout.buffer.write(pickle.dumps(runs))
"""


def _walks_in_heap_layouts(effects: str) -> list[tuple[int, bool, np.ndarray]]:
    script = _CHILD.format(steps=STEPS, seed=SEED)
    children = [subprocess.Popen([sys.executable, "-c", script, effects, ",".join(map(str, shifts))],
                                 stdout=subprocess.PIPE, stderr=subprocess.PIPE) for shifts in HEAP_SHIFTS]
    runs = []
    for child in children:
        stdout, stderr = child.communicate(timeout=600)
        assert child.returncode == 0, stderr.decode()
        runs += pickle.loads(stdout)
    return runs


@pytest.mark.slow
@pytest.mark.parametrize("effects", ["none", "default"])
def test_a_seeded_walk_sends_the_same_torques_whatever_the_heap_layout(effects):
    (_, fell, first_run), *others = _walks_in_heap_layouts(effects)
    assert not fell, "the walk fell"
    for shift, _, torques in others:
        assert torques.shape == first_run.shape, f"heap shift {shift}: {len(torques)} physics ticks, not {len(first_run)}"
        differs = (torques != first_run).any(axis=1)
        tick = int(np.argmax(differs))
        assert not differs.any(), (f"heap shift {shift}: the torques differ from physics tick {tick} (of "
                                   f"{len(torques)}) on, by {np.abs(torques[tick] - first_run[tick]).max():.2e} N m there")
