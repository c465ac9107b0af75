"""The benchmark's baselines simulate the same roll-outs as pi2jax, and the script writes its files."""

import json

import jax
import mujoco
import mujoco.rollout
import numpy as np
import pytest

from benchmarks import throughput
from pi2jax.physics.rollout import simulate


@pytest.mark.slow  # full tier: a benchmark tool
def test_numpy_loop_and_c_floor_run_the_same_rollouts_as_mjx(phantom_task):
    task = phantom_task.replace(spec=phantom_task.spec.replace(n_rollouts=2))
    plans = throughput.sample_plans(task)
    assert plans.q_d.shape == (3, 1000, 3)
    q_numpy = throughput.numpy_loop_method(task, plans)[1]()
    state, _ = throughput.c_floor_method(task, plans)[1]()
    adr = mujoco.mj_stateSize(mujoco.MjModel.from_xml_path(task.info.model_file), mujoco.mjtState.mjSTATE_TIME)
    q_floor = np.concatenate([np.asarray(task.data.qpos)[None, None].repeat(3, 0), state[:, :-1, adr:adr + 3]], axis=1)
    np.testing.assert_allclose(q_floor, q_numpy, atol=1e-9)
    f32 = jax.tree.map(lambda x: np.asarray(x, np.float32), plans)
    rec = jax.jit(jax.vmap(simulate, in_axes=(None, None, 0, None, None)), static_argnums=3)(
        task.model, task.data, f32, task.spec.wiring, task.hyper.tau_limit)
    np.testing.assert_allclose(np.asarray(rec.q), q_numpy, atol=2e-4)
    assert np.max(np.abs(q_numpy[0] - q_numpy[1])) > 1e-3  # the samples differ


def test_benchmark_writes_json_markdown_and_plot(tmp_path):
    assert throughput.main(["--tasks", "phantom_viapoint", "--rollouts", "2", "--reps", "1",
                            "--methods", "numpy-loop", "c-floor", "--out", str(tmp_path)]) == 0
    (js,) = tmp_path.glob("*.json")
    data = json.loads(js.read_text())
    assert {"cpu", "cores", "jax", "jaxlib", "mujoco", "mujoco-mjx", "XLA_FLAGS"} <= set(data["machine"])
    rows = data["results"]
    assert {r["method"] for r in rows} == {"numpy-loop", "c-floor"}
    floor = next(r for r in rows if r["method"] == "c-floor")
    assert floor["ratio_to_c-floor"] == 1.0 and floor["steps_per_s"] > 0
    assert "| phantom_viapoint | 2 | c-floor |" in js.with_suffix(".md").read_text()
    assert js.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"


@pytest.mark.slow  # full tier: a benchmark tool
def test_the_profile_prefixes_add_up_to_the_physics_step(phantom_task):
    """benchmarks.profile times prefixes of pi2jax.physics.mjx_step.step: its last prefix, with Euler integration,
    is the step itself."""
    from mujoco.mjx._src import forward

    from benchmarks import profile
    from pi2jax.physics import mjx_step as physics
    from pi2jax.maths.small_linalg import unrolled_cholesky

    name, solver_prefix, _ = profile._stages()[-1]
    assert name == "solver"

    def via_prefix(m, d):
        d = solver_prefix(m, d)
        with unrolled_cholesky():
            return forward.euler(m, d)

    a = jax.jit(via_prefix)(phantom_task.model, phantom_task.data)
    b = jax.jit(physics.step)(phantom_task.model, phantom_task.data)
    np.testing.assert_allclose(a.qvel, b.qvel, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose(a.qpos, b.qpos, rtol=1e-6, atol=1e-9)


def test_the_gravity_compensated_kuka_stays_off_its_limits():
    """In MuJoCo's C engine the first iteration's roll-outs of the product task (gravity fed forward)
    never touch a joint limit; those of the variant without the feed-forward do."""
    from pi2jax.physics.model_source import open_model

    def constraint_rows(task):
        plans = throughput.sample_plans(task)
        m, w = open_model(task.info.model_file), task.spec.wiring
        d, lim, rows = mujoco.MjData(m), np.asarray(task.hyper.tau_limit), 0
        qi, di, ai = list(w.qpos_idx), list(w.dof_idx), list(w.act_idx)
        for k in range(plans.q_d.shape[0]):
            mujoco.mj_resetData(m, d)
            d.qpos[:] = np.asarray(task.data.qpos)
            for i in range(plans.q_d.shape[1]):
                err, err_dot = d.qpos[qi] - plans.q_d[k, i], d.qvel[di] - plans.qd_d[k, i]
                d.ctrl[ai] = np.clip(-plans.kp[k, i] * err - plans.kd[k, i] * err_dot, -lim, lim)
                mujoco.mj_step(m, d)
                rows += d.nefc
        return rows

    task = throughput.task_with_rollouts("kuka_viapoint", 2)
    assert np.all(np.asarray(task.model.body_gravcomp)[1:] == 1)
    assert constraint_rows(task) == 0
    no_ff = throughput.task_with_rollouts("kuka_viapoint_no_feedforward", 2)
    assert no_ff.info.name == "kuka_viapoint_no_feedforward"
    assert np.all(np.asarray(no_ff.model.body_gravcomp) == 0)
    assert constraint_rows(no_ff) > 0


@pytest.mark.slow  # full tier: a benchmark tool
def test_the_native_overhead_timers_see_the_engines_calls_and_are_removed():
    from benchmarks import native_overhead
    from pi2jax.engines.mujoco import MuJoCo, pd_actuator_model

    row = native_overhead.measure("phantom_viapoint", 2, reps=1)
    assert set(native_overhead.PARTS) < set(row)
    assert all(row[part] > 0 for part in ("C roll-outs", "controls", "start states", "round trip"))
    assert row["C roll-outs"] + row["controls"] < row["iteration"]
    task = throughput.task_with_rollouts("phantom_viapoint", 2)
    spec, info = task.spec, task.info
    native = pd_actuator_model(MuJoCo(info.model_file, spec.wiring))
    assert not {"run", "controls", "initial_states"} & set(vars(native))
    assert isinstance(native.pool, mujoco.rollout.Rollout)  # the timers are gone after the measurement
