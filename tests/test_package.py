"""The installed package finds its robot models from any working directory, quietly."""

import subprocess
import sys

import mujoco
import pytest

from pi2jax.physics.robot_files import robot_path


def test_models_found_from_any_directory(tmp_path):
    code = "from pi2jax.physics.robot_files import robot_path; import mujoco; m = mujoco.MjModel.from_xml_path(str(robot_path('phantom.xml'))); print(m.njnt)"
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "3"


def test_phantom_model_has_what_the_task_needs():
    m = mujoco.MjModel.from_xml_path(str(robot_path("phantom.xml")))
    assert abs(m.opt.timestep - 0.002) < 1e-12
    for name in ("SR", "SFE", "EB"):
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name) >= 0
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, name) >= 0
    assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee") >= 0


@pytest.mark.slow  # full tier: a fresh interpreter
def test_importing_pi2jax_mjx_is_quiet(tmp_path):
    r = subprocess.run([sys.executable, "-c", "import pi2jax.physics.rollout"], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "warp" not in (r.stdout + r.stderr).lower()
