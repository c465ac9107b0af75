"""The lowered iteration kept on disk (pi2jax.learner.exported) gives the traced iteration's results."""

import jax
import numpy as np
import pytest

from pi2jax.learner import exported
from pi2jax.learner import iteration as it
from pi2jax.base.sharding import rollout_mesh
from pi2jax.tasks import make_task


def _three_updates(step, task):
    state, key = it.init(task), jax.random.PRNGKey(0)
    for _ in range(3):
        key, sub = jax.random.split(key)
        state, metrics = step(state, sub)
    return jax.device_get((state, metrics.cost))


@pytest.mark.slow  # full tier: a start-up optimisation
def test_a_loaded_iteration_equals_the_traced_one_and_a_bad_cache_is_rebuilt(tmp_path, dwell_task):
    task = dwell_task  # the CLI's iteration of the example: its compilation is shared with the CLI tests
    mesh = rollout_mesh(task.spec.n_rollouts + 1)
    traced = it.CompiledIteration(task, mesh)
    first = it.CompiledIteration(task, mesh, export_dir=tmp_path)  # traces, stores
    second = it.CompiledIteration(task, mesh, export_dir=tmp_path)  # loads
    assert not first.from_export and second.from_export
    assert len(list(tmp_path.glob("*.exported"))) == 1 and not list(tmp_path.glob(".*"))
    want = _three_updates(traced, task)
    for step in (first, second):
        got = _three_updates(step, task)
        for a, b in zip(jax.tree.leaves(want), jax.tree.leaves(got)):
            np.testing.assert_array_equal(a, b)
    # a corrupt file is traced again and rewritten; an unwritable directory is not written (the
    # iteration is then traced every time, as above)
    (path,) = tmp_path.glob("*.exported")
    stored = exported.load(tmp_path, path.stem)
    path.write_bytes(b"not a serialised function")
    assert exported.load(tmp_path, path.stem) is None
    assert not it.CompiledIteration(task, mesh, export_dir=tmp_path).from_export
    assert exported.load(tmp_path, path.stem) is not None
    blocked = tmp_path / "file"
    blocked.write_text("")
    assert exported.store(blocked / "sub", path.stem, stored) is False
    assert exported.load(blocked / "sub", path.stem) is None and blocked.read_text() == ""


def test_the_fingerprint_follows_what_shapes_the_function(tmp_path):
    task = make_task("examples.planar_dwell:make_task", duration=0.2)
    example = (it.init(task), jax.random.PRNGKey(0))
    key = exported.fingerprint(task, example, ("cpu:0",))
    assert key == exported.fingerprint(make_task("examples.planar_dwell:make_task", duration=0.2), example, ("cpu:0",))
    other_k = make_task("examples.planar_dwell:make_task", duration=0.2, n_rollouts=3)
    other_n = make_task("examples.planar_dwell:make_task", duration=0.3)
    assert key != exported.fingerprint(other_k, (it.init(other_k), example[1]), ("cpu:0",))
    assert key != exported.fingerprint(other_n, (it.init(other_n), example[1]), ("cpu:0",))
    assert key != exported.fingerprint(task, example, ("cpu:0", "cpu:1"))
    # tunable numbers are inputs, not part of the program: same fingerprint
    louder = task.replace(hyper=task.hyper._replace(h=task.hyper.h * 2))
    assert key == exported.fingerprint(louder, example, ("cpu:0",))
    # a model whose static structure differs (another solver iteration count) is another program
    opt = task.model.opt.replace(iterations=task.model.opt.iterations + 1)
    assert key != exported.fingerprint(task.replace(model=task.model.replace(opt=opt)), example, ("cpu:0",))
