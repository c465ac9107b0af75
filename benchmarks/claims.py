"""Every claim of the paper's Section 5 about results, as a number per training run and a test.

A claim's ``value(h, s, c)`` reads one run: h, its history (column -> (U + 1,) array over updates 0..U);
s, its summary.json; c, its replay in MuJoCo's C engine (:func:`benchmarks.reproduction.seed_checks`).
``holds(value)`` says whether that run meets the claim. Over seeds, a claim is "reproduced" when every
seed meets it, "partly" when at least half do, and "not reproduced" otherwise; a claim whose value is
None for every seed (nothing in this project can measure it) is "not tested".
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

PHANTOM_JOINTS = ("SR", "SFE", "EB")
KUKA_JOINTS = tuple(f"GA{i}" for i in range(1, 7))
VIA_WEIGHT = 2000.0  # W_via of Eq. 23: cost_via / W_via is the via-point error
DOOR_WEIGHT, PSI_MAX = 1e4, 0.3  # the door's terminal cost: 1e4 (psi_max - psi_N)


@dataclass(frozen=True)
class Claim:
    """section: where the paper says it; paper: what it says (quoted or closely paraphrased);
    quantity: what we measure, with its unit; criterion: ``holds`` in words."""

    section: str
    paper: str
    quantity: str
    criterion: str
    value: Callable[[dict, dict, dict], float | None]
    holds: Callable[[float], bool]


def verdict(values, holds) -> tuple[int, int, str]:
    """(seeds meeting the claim, seeds measured, "reproduced" | "partly" | "not reproduced" |
    "not tested")."""
    measured = [v for v in values if v is not None]  # NaN and inf fail the criterion
    if not measured:
        return 0, 0, "not tested"
    n_ok = sum(bool(holds(v)) for v in measured)
    if n_ok == len(values):
        return n_ok, len(values), "reproduced"
    return n_ok, len(values), "partly" if 2 * n_ok >= len(values) else "not reproduced"


def _first(mask) -> float:
    """The first update where ``mask`` holds (inf: never)."""
    idx = np.flatnonzero(mask)
    return float(idx[0]) if idx.size else float("inf")


def _longest_failure_after_success(success) -> float:
    """Longest run of failed evaluations after the first success (inf: never succeeded)."""
    success = np.asarray(success, bool)
    first = np.flatnonzero(success)
    if not first.size:
        return float("inf")
    longest = run = 0
    for ok in success[first[0]:]:
        run = 0 if ok else run + 1
        longest = max(longest, run)
    return float(longest)


def _failures_after_success(success) -> float:
    """Failed evaluations after the first success (NaN, which meets no criterion: never
    succeeded)."""
    success = np.asarray(success, bool)
    first = np.flatnonzero(success)
    return float(np.sum(~success[first[0]:])) if first.size else float("nan")


def _at_first_success(cost, success) -> float:
    """cost at the first successful update over cost at update 0 (NaN, which meets no
    criterion: never succeeded)."""
    first = np.flatnonzero(np.asarray(success, bool))
    return float(cost[first[0]] / cost[0]) if first.size else float("nan")


def _early_peak(cost_gain, last=10) -> float:
    """Largest gain cost in updates 1..last over the initial one."""
    return float(np.max(cost_gain[1:last + 1]) / cost_gain[0])


def local_peak_times(kp, dt) -> list[np.ndarray]:
    """Per joint, the times [s] of the local maxima of its gain schedule kp: (N, D) (a plateau
    counts once, at its start)."""
    kp = np.asarray(kp, float)
    rising = np.diff(kp, axis=0) > 0  # (N - 1, D)
    falling = np.diff(kp, axis=0) < 0
    out = []
    for j in range(kp.shape[1]):
        peaks, up = [], False
        for i in range(kp.shape[0] - 1):
            if rising[i, j]:
                up, start = True, i + 1
            elif falling[i, j] and up:
                peaks.append(start * dt)
                up = False
        out.append(np.asarray(peaks))
    return out


PROMINENCE = 0.1  # a local gain peak that counts: this share of the joint's peak above its K_min


def prominent_peak_times(kp, dt, k_min, prominence: float = PROMINENCE) -> list[np.ndarray]:
    """Per joint, the times [s] of the local maxima of kp: (N, D) that stand out: each rises above
    the higher of the lowest gains between it and the next higher gain on either side (or the
    schedule's end) by at least ``prominence`` times (the joint's largest gain - k_min (D,))."""
    kp = np.asarray(kp, float)
    k_min = np.broadcast_to(np.asarray(k_min, float), (kp.shape[1],))
    out = []
    for j, times in enumerate(local_peak_times(kp, dt)):
        x = kp[:, j]
        need = prominence * max(float(x.max() - k_min[j]), 1e-12)
        kept = []
        for t in times:
            i = round(t / dt)
            left = x[:i + 1][::-1]
            higher = np.flatnonzero(left > x[i])
            left_min = left[:higher[0]].min() if higher.size else left.min()
            right = x[i:]
            higher = np.flatnonzero(right > x[i])
            right_min = right[:higher[0]].min() if higher.size else right.min()
            if x[i] - max(left_min, right_min) >= need:
                kept.append(t)
        out.append(np.asarray(kept))
    return out


def schedules_alike(kp_a, kp_b, r_min: float = 0.8, flat: float = 1e-3) -> float:
    """How many joints' gain schedules kp_a, kp_b: (N, D) have the same shape: a correlation over
    time of at least ``r_min``; a joint flat in both (a spread below ``flat`` of its mean) counts
    as alike, flat in one alone as not."""
    a, b = np.asarray(kp_a, float), np.asarray(kp_b, float)
    n = 0
    for j in range(a.shape[1]):
        fa = a[:, j].std() < flat * max(abs(a[:, j].mean()), 1e-12)
        fb = b[:, j].std() < flat * max(abs(b[:, j].mean()), 1e-12)
        if fa or fb:
            n += fa and fb
        else:
            n += np.corrcoef(a[:, j], b[:, j])[0, 1] >= r_min
    return float(n)


def joints_peaking_in(c, key, windows) -> float | None:
    """How many joints have a local gain peak in their window (lo, hi) [s]; c[key]: the per-joint
    peak times from :func:`local_peak_times` (None when not measured)."""
    if key not in c:
        return None
    return float(sum(np.any((np.asarray(t) >= lo) & (np.asarray(t) <= hi))
                     for t, (lo, hi) in zip(c[key], windows)))


IN_C = "(the learned policy also succeeds in MuJoCo's C engine)"  # every task's check of that


def _succeeds_in_c(quantity: str) -> Claim:
    """Our check that the learned policy, replayed in MuJoCo C, meets the task's success measure
    (``quantity`` says which)."""
    return Claim("ours", IN_C, quantity, "1", lambda h, s, c: c.get("success"), lambda v: v == 1)


def _inside_ranges() -> Claim:
    """Our check that every joint stays inside its range (``pi2jax.tasks.joint_limits``)."""
    return Claim("ours", "(physically sane: every joint inside its range)", "largest excursion past "
                 "a joint limit, MJX evaluation [rad]", "<= 0.01",
                 lambda h, s, c: s["joint_limit_excess_rad"], lambda v: v <= 0.01)


def gain_rank(s, prefix, joint) -> float:
    """The KUKA joint's rank (1 = highest) by summary numbers ``<prefix>_<joint>``."""
    values = [s[f"{prefix}_{j}"] for j in KUKA_JOINTS]
    return float(1 + sorted(values, reverse=True).index(s[f"{prefix}_{joint}"]))


def ratio_to_runner_up(s, prefix, joint) -> float:
    """The KUKA joint's summary number ``<prefix>_<joint>`` over the highest other joint's."""
    others = [s[f"{prefix}_{j}"] for j in KUKA_JOINTS if j != joint]
    return float(s[f"{prefix}_{joint}"] / max(others))


PHANTOM_VIAPOINT = (
    Claim("5.1.3", "passes the joint-space via-points with small error after less than 20 updates",
          "sum of the 3 via-point errors at update 20 [rad]", "< 0.03 (3 x 10 mrad)",
          lambda h, s, c: h["cost_via"][20] / VIA_WEIGHT, lambda v: v < 0.03),
    Claim("5.1.3", "(the same, by the largest error)", "largest via-point error at update 20 [rad]",
          "< 0.01", lambda h, s, c: c.get("via_error_max_update_20"), lambda v: v < 0.01),
    Claim("5.1.3", "small remaining via-point error after 100 updates",
          "largest via-point error after 100 updates [rad]", "< 0.01",
          lambda h, s, c: max(s[f"via_error_{j}"] for j in PHANTOM_JOINTS), lambda v: v < 0.01),
    Claim("5.1.3", "after t = 1.6 s, all gains drop to their pre-specified minimum values",
          "largest K_P after 1.6 s, above K_min [%]", "< 1 %",
          lambda h, s, c: 100 * s["kp_after_1.6s_over_kmin"], lambda v: v < 1.0),
    Claim("5.1.3", "(from when)", "time from which every gain stays within 1 % of K_min [s]",
          "<= 1.6 s", lambda h, s, c: s["gains_at_kmin_from_s"], lambda v: v <= 1.6),
    Claim("5.1.3", "the peaks of the gains correspond roughly to the times where the joint passes "
          "through its intermediate point", "joints with a local gain peak within 0.2 s of their "
          "via-point (of 3)", "3",
          lambda h, s, c: joints_peaking_in(c, "kp_local_peaks_s",
                                            [(t - 0.2, t + 0.2) for t in (0.4, 0.8, 1.2)]),
          lambda v: v == 3),
    Claim("5.1.3", "(the same, peaks of at least 10 % prominence)", "joints with a prominent "
          "local gain peak within 0.2 s of their via-point (of 3)", "3",
          lambda h, s, c: joints_peaking_in(c, "kp_prominent_peaks_s",
                                            [(t - 0.2, t + 0.2) for t in (0.4, 0.8, 1.2)]),
          lambda v: v == 3),
    Claim("5.1.3", "(the same, for each joint's largest gain)", "joints whose largest gain lies "
          "within 0.2 s of their via-point (of 3)", "3",
          lambda h, s, c: float(sum(abs(s[f"kp_peak_time_{j}"] - t) <= 0.2
                                    for j, t in zip(PHANTOM_JOINTS, (0.4, 0.8, 1.2)))),
          lambda v: v == 3),
    _inside_ranges(),
    _succeeds_in_c("C replay: every via-point error < 0.01 rad (1/0)"),
)

KUKA_VIAPOINT = (
    Claim("5.1.3", "learns to pass the task-space via-point after only 30 updates",
          "via-point distance at update 30 [cm]", "< 1 cm",
          lambda h, s, c: 100 * h["cost_via"][30] / VIA_WEIGHT, lambda v: v < 1.0),
    Claim("5.1.3", "(passing it, over the updates around 30)",
          "share of updates 20-40 within 1 cm [%]", ">= 80 %",
          lambda h, s, c: 100 * float(np.mean(h["cost_via"][20:41] / VIA_WEIGHT < 0.01)),
          lambda v: v >= 80),
    Claim("5.1.2", "(the via-point after 100 updates)", "via-point distance after 100 updates [cm]",
          "< 1 cm", lambda h, s, c: 100 * s["via_distance_m"], lambda v: v < 1.0),
    Claim("5.1.3", "after 100 updates the peaks of most gains occur just before the end-effector "
          "passes through the intermediate goal", "joints with a local gain peak in the 0.25 s "
          "before t = 0.5 s (of 6)", ">= 4",
          lambda h, s, c: joints_peaking_in(c, "kp_local_peaks_s", [(0.25, 0.5)] * 6),
          lambda v: v >= 4),
    Claim("5.1.3", "(the same, peaks of at least 10 % prominence)", "joints with a prominent local "
          "gain peak in the 0.25 s before t = 0.5 s (of 6)", ">= 4",
          lambda h, s, c: joints_peaking_in(c, "kp_prominent_peaks_s", [(0.25, 0.5)] * 6),
          lambda v: v >= 4),
    Claim("5.1.3", "(the same, for each joint's largest gain)", "joints whose largest gain lies in "
          "the 0.25 s before t = 0.5 s (of 6)", ">= 4",
          lambda h, s, c: s["joints_peaking_0.25s_before_via"], lambda v: v >= 4),
    Claim("5.1.3", "and in many cases decrease to the minimum gain directly afterwards",
          "joints within 10 % of K_min from t = 0.6 s (of 6)", ">= 3",
          lambda h, s, c: s["joints_at_kmin_0.1s_after_via"], lambda v: v >= 3),
    Claim("5.1.3", "GA2 must support the weight of the distal links: its gains are by far the "
          "highest", "rank of GA2 by mean gain (1 = highest)", "1",
          lambda h, s, c: gain_rank(s, "kp_mean", "GA2"), lambda v: v == 1),
    Claim("5.1.3", "(by far)", "GA2's mean gain over the next highest joint's", ">= 1.5",
          lambda h, s, c: ratio_to_runner_up(s, "kp_mean", "GA2"), lambda v: v >= 1.5),
    Claim("5.1.3", "especially at the intermediate goal", "rank of GA2 by gain at t = 0.5 s", "1",
          lambda h, s, c: gain_rank(s, "kp_at_via", "GA2"), lambda v: v == 1),
    Claim("5.1.3", "after 30 updates the basic shape of the gain schedule has been determined",
          "joints whose update-30 schedule correlates with the final one, r >= 0.8 (of 6)", ">= 4",
          lambda h, s, c: c.get("joints_shaped_by_update_30"), lambda v: v >= 4),
    Claim("5.1.3", "two phases: first the via-point is learned, then PI² lowers the gains as much "
          "as the task permits", "gain cost at update 100 over update 30", "< 1",
          lambda h, s, c: h["cost_gain"][100] / h["cost_gain"][30], lambda v: v < 1.0),
    Claim("ours", "(physically sane: no joint rests on a limit)", "time any joint is within "
          "0.01 rad of a limit, MJX evaluation [s]", "0",
          lambda h, s, c: s["time_at_joint_limit_s"], lambda v: v == 0),
    Claim("ours", "(the arm ends at its goal pose)", "MJX evaluation: end-effector at t = 1 s "
          "from its goal-pose position [cm]", "< 5 cm",
          lambda h, s, c: 100 * s["ee_goal_distance_m"], lambda v: v < 5.0),
    Claim("ours", "(physically sane: the arm comes to rest at its goal)", "C replay, final pose "
          "and gains held 10 s: time after the motion until the end-effector stays within 5 cm "
          "of its goal [s]", "< 10 s", lambda h, s, c: c.get("settle_s"), lambda v: v < 10.0),
    Claim("ours", "(physically sane, after the hold)", "C replay with the hold: smallest joint "
          "distance from a limit [rad]", "> 0.05",
          lambda h, s, c: c.get("hold_limit_margin_rad"), lambda v: v > 0.05),
    _succeeds_in_c("C replay: via-point within 1 cm, no joint on a limit (1/0)"),
)

PHANTOM_SWITCH = (
    Claim("5.2.1", "the initial gains are too low to flip the switch",
          "initial evaluation flips the switch (1/0)", "0",
          lambda h, s, c: float(h["cost_switch"][0] == 0), lambda v: v == 0),
    Claim("5.2.1", "(learning makes the robot flip it)", "final evaluation flips it (1/0)", "1",
          lambda h, s, c: s["switch_flipped"], lambda v: v == 1),
    Claim("5.2.1", "(how fast: Fig. 10 shows the simulated robot's first phase after 4 updates)",
          "first update whose evaluation flips it", "<= 10",
          lambda h, s, c: _first(h["cost_switch"] == 0), lambda v: v <= 10),
    Claim("5.2.3", "first phase: the gains are increased to achieve the task (Fig. 10, dashed: "
          "much higher than initially)", "largest gain cost in updates 1-10 over the initial",
          ">= 1.5", lambda h, s, c: _early_peak(h["cost_gain"]), lambda v: v >= 1.5),
    Claim("5.2.3", "second phase: the gains are lowered overall",
          "gain cost at update 100 over its maximum", "< 0.9", lambda h, s, c: h["cost_gain"][-1] / h["cost_gain"].max(),
          lambda v: v < 0.9),
    Claim("5.2.3", "a peak in the elbow (EB) gain when the end-effector comes into contact with "
          "the switch", "EB gain peak minus the lever's motion onset [s]", "within +-0.05 s",
          lambda h, s, c: s["kp_peak_time_EB_s"] - s["lever_moves_at_s"],
          lambda v: abs(v) <= 0.05),
    Claim("5.2.3", "after a spike (gains lowered too much) the switch is flipped again one update "
          "later, thanks to the elites", "longest run of failed evaluations after the first "
          "success", "<= 1", lambda h, s, c: _longest_failure_after_success(h["cost_switch"] == 0),
          lambda v: v <= 1),
    Claim("5.2.3", "(spikes occur: the gains are sometimes lowered too much)",
          "failed evaluations after the first success", ">= 1",
          lambda h, s, c: _failures_after_success(h["cost_switch"] == 0), lambda v: v >= 1),
    Claim("5.2.3", "learning is faster on the real robot than in simulation",
          "(no real robot here)", "-", lambda h, s, c: None, lambda v: False),
    _inside_ranges(),
    _succeeds_in_c("C replay flips the switch (1/0)"),
)

CBI_DOOR = (
    Claim("5.2.2", "the initial gains are too low to overcome the door's static friction",
          "door angle reached by the initial policy [rad]", "< 0.005",
          lambda h, s, c: PSI_MAX - h["cost_door"][0] / DOOR_WEIGHT, lambda v: v < 0.005),
    Claim("5.2.2", "(after learning the door is opened to psi_max = 0.3 rad)",
          "final evaluation reaches psi_max (1/0)", "1", lambda h, s, c: s["door_open"],
          lambda v: v == 1),
    Claim("5.2.3", "first phase: the task is achieved in the first few updates",
          "first update whose evaluation reaches psi_max", "<= 10",
          lambda h, s, c: _first(h["cost_door"] <= 1e-6), lambda v: v <= 10),
    Claim("5.2.3", "(first phase: the total cost falls while the gains rise)",
          "total cost at the first opening over the initial", "< 1",
          lambda h, s, c: _at_first_success(h["cost"], h["cost_door"] <= 1e-6), lambda v: v < 1),
    Claim("5.2.3", "(and the gain cost rises)", "gain cost at the first opening over the initial",
          "> 1", lambda h, s, c: _at_first_success(h["cost_gain"], h["cost_door"] <= 1e-6),
          lambda v: v > 1),
    Claim("5.2.3", "the cost due to the gains increases dramatically in the first few updates "
          "(Fig. 11, log scale)", "largest gain cost in updates 1-10 over the initial", ">= 2",
          lambda h, s, c: _early_peak(h["cost_gain"]), lambda v: v >= 2.0),
    Claim("5.2.3", "a peak in the elbow gain before contact, as the elbow must be lifted to reach "
          "the door", "EB gain peak minus the door's motion onset [s]", "< 0",
          lambda h, s, c: s["kp_peak_time_EB_s"] - s["door_moves_at_s"], lambda v: v < 0),
    Claim("5.2.3", "during door opening the gains of the shoulder (SFE) increase",
          "SFE mean gain while the door opens over before it moves", "> 1",
          lambda h, s, c: s["kp_SFE_opening_over_before"], lambda v: v > 1),
    Claim("5.2.3", "second phase: the gains are lowered overall",
          "gain cost at update 100 over its maximum", "< 0.9", lambda h, s, c: h["cost_gain"][-1] / h["cost_gain"].max(),
          lambda v: v < 0.9),
    Claim("5.2.3", "after 100 updates the sum of the gains is 25 % lower than at initialization",
          "gain cost at update 100 over the initial", "<= 0.75",
          lambda h, s, c: h["cost_gain"][-1] / h["cost_gain"][0], lambda v: v <= 0.75),
    Claim("5.2.3", "after a spike (the door not opened) it is opened again one update later, "
          "thanks to the elites", "longest run of failed evaluations after the first success",
          "<= 1", lambda h, s, c: _longest_failure_after_success(h["cost_door"] <= 1e-6),
          lambda v: v <= 1),
    Claim("5.2.3", "(spikes occur: the gains are sometimes lowered too much)",
          "failed evaluations after the first success", ">= 1",
          lambda h, s, c: _failures_after_success(h["cost_door"] <= 1e-6), lambda v: v >= 1),
    _inside_ranges(),
    _succeeds_in_c("C replay reaches psi_max (1/0)"),
)

CLAIMS = {"phantom_viapoint": PHANTOM_VIAPOINT, "kuka_viapoint": KUKA_VIAPOINT,
          "phantom_switch": PHANTOM_SWITCH, "cbi_door": CBI_DOOR}
