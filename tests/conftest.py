import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


@pytest.fixture(scope="session")
def robot():
    from atlas_env.robot import load_robot_model

    return load_robot_model()


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: runs longer than about 10 s")
