"""Statistics of a campaign's rows: exact rate intervals, delays, minimum detectable magnitude.

The rates (false alarms, detections, isolations) come with exact Clopper-Pearson 95 %
intervals (:func:`clopper_pearson`); the minimum detectable magnitude of a fault family is
interpolated on its detection-probability curve (:func:`minimum_detectable`);
:func:`campaign_statistics` gives all the figures of a table's rows, the work of
:meth:`~bondgraph.campaign.table.CampaignTable.statistics`.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

__all__ = ["DETECTION_LEVEL", "campaign_statistics", "clopper_pearson", "minimum_detectable"]

#: Detection probability that defines the minimum detectable magnitude.
DETECTION_LEVEL = 0.95


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) confidence interval of a rate of k in n.

    Examples
    --------
    >>> lo, hi = clopper_pearson(0, 200)
    >>> lo, round(hi, 4)
    (0.0, 0.0183)
    """
    from scipy.stats import beta

    if n <= 0:
        return (float("nan"), float("nan"))
    a = 1.0 - level
    lo = 0.0 if k == 0 else float(beta.ppf(a / 2, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1 - a / 2, k + 1, n - k))
    return (lo, hi)


def _rate(k: int, n: int) -> dict[str, Any]:
    lo, hi = clopper_pearson(k, n)
    return {"count": k, "runs": n, "rate": (k / n) if n else None, "ci95": [lo, hi] if n else None}


def _quantiles(values: Sequence[float]) -> tuple[float | None, float | None]:
    if not values:
        return (None, None)
    arr = np.asarray(values, dtype=float)
    return (float(np.median(arr)), float(np.percentile(arr, 90)))


def minimum_detectable(
    curve: Sequence[tuple[float, float]], level: float = DETECTION_LEVEL
) -> tuple[float | None, bool]:
    """The smallest magnitude detected with probability ``level``, and whether it is a bound.

    Parameters
    ----------
    curve : sequence of (float, float)
        ``(magnitude, detection probability)`` pairs, by increasing magnitude.
    level : float

    Returns
    -------
    magnitude : float or None
        The first swept magnitude whose probability reaches ``level``, linearly
        interpolated from the one before it; None when none reaches it.
    below_sweep : bool
        True when the smallest swept magnitude already reaches it (the returned magnitude
        is then an upper bound).

    Examples
    --------
    >>> minimum_detectable([(0.5, 0.5), (1.0, 1.0)], 0.95)
    (0.95, False)
    >>> minimum_detectable([(0.5, 1.0)], 0.95), minimum_detectable([(0.5, 0.2)], 0.95)
    ((0.5, True), (None, False))
    """
    prev = None
    for m, p in curve:
        if p >= level:
            if prev is None:
                return m, True
            m0, p0 = prev
            return m0 + (level - p0) / (p - p0) * (m - m0), False
        prev = (m, p)
    return None, False


def campaign_statistics(
    rows: Iterable[dict[str, Any]], level: float = DETECTION_LEVEL
) -> dict[str, Any]:
    """The campaign's figures from its rows, as plain values (JSON-ready).

    Parameters
    ----------
    rows : iterable of dict
        The rows of a :class:`~bondgraph.campaign.table.CampaignTable`.
    level : float
        Detection probability defining the minimum detectable magnitude.

    Returns
    -------
    dict
        ``runs``, ``errors`` (runs whose worker raised; left out of everything else),
        ``healthy``: the false-alarm rate on the healthy runs (``false_alarms``,
        ``false_alarm_rate``, ``ci95``, the ARRs that fired); ``pre_fault``: false
        alarms of the faulty runs before their onset; ``families``: per fault family,
        ``runs``, ``detection_rate`` and ``missed_detection_rate`` with their ``_ci95``,
        ``median_delay``, ``p90_delay``, ``minimum_detectable`` (relative and absolute
        magnitude with detection probability >= ``level``, interpolated linearly
        between swept magnitudes; ``below_sweep`` when the smallest magnitude already
        reaches it; None when none does), ``isolation_accuracy`` (isolated ==
        injected, over the detected runs, an unisolated one counting as wrong),
        ``wrong_isolated`` (runs where another fault was isolated),
        ``truth_consistent_rate`` (the injected fault among the ``candidates``, the
        consistent hypotheses, over the detected runs),
        estimation error relative to the injected magnitude (median and p90 of its
        absolute value), and ``by_magnitude``, the same per relative magnitude.
        Rates come with Clopper-Pearson 95 % intervals.

    Examples
    --------
    >>> rows = [{"index": i, "family": None, "false_alarm": i == 0, "error": None}
    ...         for i in range(3)]
    >>> s = campaign_statistics(rows)["healthy"]
    >>> s["false_alarms"], round(s["false_alarm_rate"], 4), [round(x, 4) for x in s["ci95"]]
    (1, 0.3333, [0.0084, 0.9057])
    """
    rows = list(rows)
    ok = [r for r in rows if not r.get("error")]
    healthy = [r for r in ok if r.get("family") is None]
    faulty = [r for r in ok if r.get("family") is not None]
    fa = [r for r in healthy if r.get("false_alarm")]
    fired: dict[str, int] = {}
    for r in fa:
        for n in filter(None, str(r.get("false_alarm_arrs") or "").split(";")):
            fired[n] = fired.get(n, 0) + 1
    h = _rate(len(fa), len(healthy))
    out: dict[str, Any] = {
        "runs": len(rows),
        "errors": len(rows) - len(ok),
        "healthy": {
            "runs": len(healthy),
            "false_alarms": len(fa),
            "false_alarm_rate": h["rate"],
            "ci95": h["ci95"],
            "arrs": fired,
        },
    }
    pre = _rate(sum(bool(r.get("false_alarm")) for r in faulty), len(faulty))
    out["pre_fault"] = {
        "runs": len(faulty),
        "false_alarms": pre["count"],
        "rate": pre["rate"],
        "ci95": pre["ci95"],
    }
    families: dict[str, Any] = {}
    for name in dict.fromkeys(r["family"] for r in faulty):
        fam_rows = [r for r in faulty if r["family"] == name]
        fam = _group(fam_rows)
        by_mag = []
        for rel in sorted({float(r["relative"]) for r in fam_rows}):
            sub = [r for r in fam_rows if float(r["relative"]) == rel]
            g = _group(sub)
            g = {"relative": rel, "magnitude": float(sub[0]["magnitude"]), **g}
            by_mag.append(g)
        curve = [(g["relative"], g["detection_rate"]) for g in by_mag]
        mdm, below = minimum_detectable(curve, level)
        ref = by_mag[0]["magnitude"] / by_mag[0]["relative"] if by_mag else None
        fam["minimum_detectable"] = (
            None
            if mdm is None
            else {
                "relative": mdm,
                "magnitude": mdm * ref,
                "below_sweep": below,
                "level": level,
            }
        )
        fam["target"] = fam_rows[0].get("fault_target")
        fam["by_magnitude"] = by_mag
        families[name] = fam
    out["families"] = families
    return out


def _group(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """The detection, delay, isolation and estimation figures of one group of faulty rows."""
    n = len(rows)
    det = [r for r in rows if r.get("detected")]
    d = _rate(len(det), n)
    lo, hi = d["ci95"] or (None, None)
    med, p90 = _quantiles(
        [float(r["detection_delay"]) for r in det if r.get("detection_delay") is not None]
    )
    iso = [r for r in det if r.get("isolated") is not None]
    iso_ok = [r for r in iso if r.get("isolated") == r.get("fault_target")]
    i = _rate(len(iso_ok), len(det))  # a detection left unisolated counts as a miss
    wrong = [r for r in iso if r.get("isolated") != r.get("fault_target")]
    among = [r for r in det if r.get("fault_target") in str(r.get("candidates") or "").split(";")]
    c = _rate(len(among), len(det))
    errs = [abs(float(r["estimate_error"])) for r in det if r.get("estimate_error") is not None]
    e_med, e_p90 = _quantiles(errs)
    return {
        "runs": n,
        "detected": len(det),
        "detection_rate": d["rate"],
        "detection_ci95": d["ci95"],
        "missed_detection_rate": None if d["rate"] is None else 1.0 - d["rate"],
        "missed_ci95": None if lo is None else [1.0 - hi, 1.0 - lo],
        "median_delay": med,
        "p90_delay": p90,
        "isolated_runs": len(iso),
        "isolation_accuracy": i["rate"],
        "isolation_ci95": i["ci95"],
        "wrong_isolated": len(wrong),
        "truth_consistent_rate": c["rate"],
        "truth_consistent_ci95": c["ci95"],
        "estimated_runs": len(errs),
        "estimation_error_median": e_med,
        "estimation_error_p90": e_p90,
    }
