import jax.numpy as jnp
import numpy as np

from pi2jax.maths import dmp, gains


def test_constant_gains_give_a_constant_schedule():
    psi = dmp.basis(10, 500, 0.002).psi
    theta = gains.constant_gains(6.0, 3, 10)
    kp = gains.gain_schedule(psi, theta, jnp.full(3, 0.5), jnp.full(3, 30.0))
    np.testing.assert_allclose(np.asarray(kp), 6.0, rtol=1e-6)
    per_joint = gains.gain_schedule(psi, gains.constant_gains(jnp.array([60.0, 25.0, 6.0]), 3, 10), 0.0 * jnp.ones(3), 100 * jnp.ones(3))
    np.testing.assert_allclose(np.asarray(per_joint[123]), [60.0, 25.0, 6.0], rtol=1e-6)


def test_gains_never_leave_bounds_under_extreme_noise():
    psi = dmp.basis(10, 500, 0.002).psi
    rng = np.random.default_rng(0)
    k_min, k_max = jnp.array([0.2, 0.5, 0.3]), jnp.array([10.0, 20.0, 30.0])
    theta = jnp.asarray(rng.normal(0, 1e6, (500, 3, 10)))  # per-step noise, huge
    kp = np.asarray(gains.gain_schedule(psi, theta, k_min, k_max))
    assert np.all(kp >= np.asarray(k_min)) and np.all(kp <= np.asarray(k_max))
    assert np.any(kp == np.asarray(k_min)) and np.any(kp == np.asarray(k_max))


def test_damping_is_xi_sqrt_kp():
    kp = jnp.array([[4.0, 9.0], [0.0, 1.0]])
    np.testing.assert_allclose(np.asarray(gains.damping(kp, jnp.array([0.5, 2.0]))), [[1.0, 6.0], [0.0, 2.0]])
