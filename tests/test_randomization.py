"""Randomization levels as data, the per-episode draw, and the unperceived terrain."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from atlas_env.envs.atlas_walk import AtlasWalkEnv
from atlas_env.envs.commands import COMMAND_LIMITS, CommandRanges, VelocityCommand
from atlas_env.envs.effects import EFFECT_NAMES
from atlas_env.envs.randomization import (LEVELS, RANDOMIZATION_LEVELS, RandomizationConfig, draw_episode,
                                          randomization_config)
from atlas_env.envs.simulation import AtlasSimulation
from atlas_env.envs.terrain import TILE_PREFIX, Terrain, draw_terrain

MASS_KG = 175.0


def _draws(config, n=200, episode_s=10.0):
    return [draw_episode(config, np.random.default_rng(s), episode_s, MASS_KG) for s in range(n)]


def test_levels_round_trip_through_dicts():
    for task in LEVELS:
        for level in RANDOMIZATION_LEVELS:
            config = randomization_config(level, task)
            assert RandomizationConfig.from_dict(config.to_dict()) == config
    import yaml

    hard = randomization_config("hard")
    assert RandomizationConfig.from_dict(yaml.safe_load(yaml.safe_dump(hard.to_dict()))) == hard


def test_overrides_and_their_errors():
    config = randomization_config({"level": "hard", "friction_range": [0.2, 0.3]})
    assert config.friction_range == (0.2, 0.3) and config.terrain_height_range_m is not None
    assert randomization_config({"friction_range": (0.5, 0.6)}).push_interval_s == (5.0, 15.0)  # on nominal
    with pytest.raises(ValueError, match="unknown randomization keys"):
        randomization_config({"friction": 0.5})
    with pytest.raises(ValueError, match="unknown effects"):
        randomization_config({"effects": ["imu", "gremlins"]})
    with pytest.raises(ValueError, match="not in effects"):
        randomization_config({"level": "none", "friction_range": (0.4, 1.0)})
    with pytest.raises(ValueError, match="low <= high"):
        randomization_config({"friction_range": (1.0, 0.4)})
    with pytest.raises(ValueError, match="outside the controller's range"):
        randomization_config({"command": {"forward_mps": (0.0, 0.8)}})
    with pytest.raises(ValueError, match="unknown randomization level"):
        randomization_config({"level": "extreme"})


def test_none_draws_nothing_and_nominal_is_the_training_distribution():
    none = _draws(randomization_config("none"), 5)
    assert all(d.effects().enabled == () and d.pushes == () and d.terrain is None for d in none)
    nominal = _draws(randomization_config("nominal"))
    friction = np.array([d.friction for d in nominal])
    assert 0.4 <= friction.min() and friction.max() <= 1.0 and friction.std() > 0.1
    stiction = np.array([d.stiction_scale for d in nominal])
    assert 0.5 <= stiction.min() and stiction.max() <= 2.0
    assert all(d.terrain is None for d in nominal)
    assert set(nominal[0].effects().enabled) == set(EFFECT_NAMES) - {"pushes"}  # pushes: drawn here, not by the sim
    speeds = np.array([d.command.forward_mps for d in nominal])
    assert 0.2 <= speeds.min() and speeds.max() <= 0.5
    assert all(d.command.lateral_mps == 0 and d.command.yaw_rate_radps == 0 for d in nominal)


def test_hard_widens_every_range_and_adds_terrain():
    nominal, hard = randomization_config("nominal"), randomization_config("hard")
    for name in ("friction_range", "stiction_scale_range", "chest_mass_fraction_range"):
        (nl, nh), (hl, hh) = getattr(nominal, name), getattr(hard, name)
        assert hl <= nl and hh >= nh and (hh - hl) > (nh - nl), name
    assert sum(hard.push_velocity_change_m_s) > sum(nominal.push_velocity_change_m_s)  # stronger on average
    assert hard.push_velocity_change_m_s[1] >= nominal.push_velocity_change_m_s[1]
    assert hard.push_interval_s[1] < nominal.push_interval_s[1]  # more frequent
    assert hard.imu_noise_scale_range[1] > 1.0 and hard.encoder_noise_scale_range[1] > 1.0
    draws = _draws(hard, 50)
    assert np.mean([len(d.pushes) for d in draws]) > np.mean([len(d.pushes) for d in _draws(nominal, 50)])
    assert all(d.terrain is not None and d.terrain.summary()["max_height_m"] > 0.01 for d in draws)
    assert max(abs(d.command.lateral_mps) for d in draws) > 0.1


def test_draws_are_pure_functions_of_the_generator_and_independent_per_parameter():
    config = randomization_config("hard")
    a = draw_episode(config, np.random.default_rng(3), 10.0, MASS_KG)
    b = draw_episode(config, np.random.default_rng(3), 10.0, MASS_KG)
    assert a.to_info() == b.to_info() and np.array_equal(a.terrain.heights_m, b.terrain.heights_m)
    wider = draw_episode(randomization_config({"level": "hard", "friction_range": (0.1, 1.5)}),
                         np.random.default_rng(3), 10.0, MASS_KG)
    assert wider.friction != a.friction and wider.stiction_scale == a.stiction_scale and wider.pushes == a.pushes
    fixed_friction = draw_episode(randomization_config({"level": "hard", "friction_range": None}),
                                  np.random.default_rng(3), 10.0, MASS_KG)
    assert fixed_friction.friction is None and fixed_friction.stiction_scale == a.stiction_scale
    assert fixed_friction.pushes == a.pushes and np.array_equal(fixed_friction.terrain.heights_m, a.terrain.heights_m)


def test_the_draw_reaches_the_simulation():
    draw = draw_episode(randomization_config("hard"), np.random.default_rng(5), 10.0, MASS_KG)
    effects = draw.effects()
    assert effects.slip.friction == draw.friction and effects.model_error.chest_mass_fraction == draw.chest_mass_fraction
    sim = AtlasSimulation(effects=effects, terrain=draw.terrain)
    from atlas_env.robot import load_robot_model

    sim.reset(load_robot_model().q_nominal, rng=np.random.default_rng(0))
    m = sim.model
    assert m.geom_friction[m.geom("l_sole").id, 0] == pytest.approx(draw.friction)
    knee = m.joint("l_leg_kny").dofadr[0]
    assert m.dof_frictionloss[knee] == pytest.approx(10.0 * draw.stiction_scale[0] + AtlasSimulation().model.dof_frictionloss[knee])


def test_info_reports_the_draw_at_reset():
    env = AtlasWalkEnv(randomization="hard", episode_s=0.4)
    _, info = env.reset(seed=4)
    assert info["randomization"] == env.draw.to_info()
    assert info["randomization"]["terrain"]["tiles_raised"] > 0 and info["command"] == info["randomization"]["command"]
    assert AtlasWalkEnv(randomization="hard", episode_s=0.4).reset(seed=5)[1]["randomization"] != info["randomization"]


# ---- terrain ------------------------------------------------------------------------------------------------

def test_tiles_are_where_the_terrain_says_and_the_start_is_flat():
    terrain = draw_terrain(np.random.default_rng(0), (0.01, 0.04), 0.5, 0.5, 3.0, flat_half_width_m=0.4)
    assert terrain.height_at(0.0, 0.0) == 0.0 and terrain.height_at(0.3, -0.3) == 0.0
    model = terrain.scene_model()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    tiles = [i for i in range(model.ngeom) if model.geom(i).name.startswith(TILE_PREFIX)]
    assert len(tiles) == int((terrain.heights_m > 0).sum()) > 10
    geomgroup = np.zeros(6, np.uint8)
    geomgroup[0] = 1  # the floor and the tiles (the robot's geoms are in other groups)
    geom_id = np.zeros(1, np.int32)
    for x, y in np.random.default_rng(1).uniform(-2.9, 2.9, (40, 2)):
        depth = mujoco.mj_ray(model, data, np.array([x, y, 1.0]), np.array([0.0, 0.0, -1.0]), geomgroup, 1, -1, geom_id)
        assert 1.0 - depth == pytest.approx(terrain.height_at(x, y), abs=1e-9)


def test_a_raised_tile_carries_the_robot_and_a_knee_on_it_is_a_fall():
    heights = np.full((8, 8), 0.03)  # 4 m x 4 m raised 3 cm around the start: the robot falls onto tiles
    terrain = Terrain(tile_m=0.5, heights_m=heights)
    sim = AtlasSimulation(terrain=terrain)
    from atlas_env.robot import load_robot_model

    q = load_robot_model().q_nominal.copy()
    q[2] += 0.035
    sim.reset(q)
    for _ in range(300):
        sim.step(np.zeros(30))
    assert sim.sole_normal_forces().sum() > 500.0  # the soles stand on the tile, above the floor
    assert sim.data.xpos[sim.model.body("l_foot").id, 2] > 0.03
    for _ in range(3000):  # no torque: the robot collapses onto the tile
        sim.step(np.zeros(30))
    assert sim.robot_touches_floor_with_other_than_feet()


def test_bad_terrain_is_refused():
    with pytest.raises(ValueError):
        Terrain(tile_m=0.5, heights_m=-np.ones((2, 2)))
    with pytest.raises(ValueError):
        randomization_config({"level": "hard", "terrain_tile_m": 0.05})


def test_commands():
    with pytest.raises(ValueError, match="outside"):
        VelocityCommand(forward_mps=COMMAND_LIMITS.forward_mps[1] + 0.01)
    with pytest.raises(ValueError, match="finite"):
        VelocityCommand(forward_mps=float("nan"))
    ranges = CommandRanges(forward_mps=(0.4, 0.55), lateral_mps=(-0.2, 0.2))
    rng = np.random.default_rng(0)
    for _ in range(200):
        c = ranges.sample(rng)
        COMMAND_LIMITS.check(c)
    with pytest.raises(ValueError):
        CommandRanges(forward_mps=(0.55, 0.55), lateral_mps=(0.2, 0.2))  # no supported command in the box
