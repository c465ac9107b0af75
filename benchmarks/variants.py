"""Benchmark-only variants of the product's tasks, to separate what a task's physics costs from what
its poses cost. ``benchmarks.throughput``, ``benchmarks.profile`` and ``benchmarks.ablations`` take
their names in ``--tasks`` next to the product's tasks.

  kuka_viapoint_gravcomp   the KUKA with gravity compensated in the model (``gravcomp="1"`` on every
                           moving body): the PD law no longer holds the arm up, so no joint comes near
                           its limit (0.51 rad from the nearest in the first iteration's roll-outs,
                           where today's task rests GA2 on its lower limit), and no constraint row acts
"""

from __future__ import annotations

import mujoco

from pi2jax.robot_files import robot_path


def kuka_viapoint_gravcomp(**overrides):
    """``kuka_viapoint`` (same cost, poses, gains and noise) on the gravity-compensated KUKA model."""
    from pi2jax.tasks import kuka_viapoint

    spec = mujoco.MjSpec.from_file(str(robot_path("kuka_lwr.xml")))
    for body in spec.bodies:
        body.gravcomp = 1.0
    task = kuka_viapoint.make_task(xml=spec.to_xml(), **overrides)
    return task.replace(spec=task.spec.replace(name="kuka_viapoint_gravcomp"))


VARIANTS = {"kuka_viapoint_gravcomp": kuka_viapoint_gravcomp}
