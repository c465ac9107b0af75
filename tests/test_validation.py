"""Task numbers that would make PI² meaningless or NaN are refused with one line."""

import pytest

from pi2jax.tasks import make_task


@pytest.mark.parametrize("overrides, message", [
    ({"sigma2_traj": -1.0}, "exploration variance sigma2_traj must be finite and >= 0"),
    ({"sigma2_gain": float("nan")}, "exploration variance sigma2_gain must be finite"),
    ({"sigma2_traj": 0.0, "sigma2_gain": 0.0}, "at least one exploration variance must be > 0"),
    ({"gamma": 0.0}, "noise decay gamma must be in (0, 1]"),
    ({"gamma": 1.5}, "noise decay gamma must be in (0, 1]"),
    ({"n_rollouts": 1}, "n_rollouts must be >= 2"),
    ({"n_elite": -1}, "n_elite must be >= 0"),
    ({"n_rollouts": 2, "n_elite": 3}, "n_elite = 3 exceeds n_rollouts = 2"),
])
def test_bad_task_numbers_are_one_line_errors(overrides, message):
    with pytest.raises(ValueError) as err:
        make_task("phantom_viapoint", **overrides)
    assert message in str(err.value) and "\n" not in str(err.value)


def test_a_gain_range_upside_down_is_refused(monkeypatch):
    from pi2jax.tasks import phantom_viapoint

    monkeypatch.setattr(phantom_viapoint, "K_MAX", 0.1)
    with pytest.raises(ValueError, match="0 <= K_min <= K_max"):
        phantom_viapoint.make_task()
