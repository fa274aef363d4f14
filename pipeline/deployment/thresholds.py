"""The thresholds an exported model is deployed at, chosen on validation with a one-sided
Clopper-Pearson bound: the safe threshold (its false-negative rate) and the cascade's high threshold (its
false-positive rate), each scored on the test split."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats


@dataclass(frozen=True)
class Threshold:
    """A decision threshold (collision iff p >= value) chosen on validation so that the one-sided
    Clopper-Pearson upper bound of the validation FN rate is at most the target, with what it costs on
    the test split."""

    value: float
    target_fnr: float
    confidence: float
    validation_collisions: int
    validation_misses: int  # collisions with p < value
    validation_fnr: float
    validation_fnr_upper: float  # one-sided Clopper-Pearson upper bound at `confidence`
    # validation_fnr_upper <= target_fnr (False: too few validation collisions even at 0 misses)
    bound_met: bool
    test_fnr: float
    test_fnr_upper: float
    test_fpr: float


def fnr_upper_bound(misses: int, collisions: int, confidence: float) -> float:
    """One-sided Clopper-Pearson upper bound of a false-negative rate seen as misses / collisions (and of
    a false-positive rate as false alarms / free configurations)."""
    if misses >= collisions:
        return 1.0
    return float(stats.beta.ppf(confidence, misses + 1, collisions - misses))


def safe_threshold(
    p_val: np.ndarray,
    y_val: np.ndarray,
    p_test: np.ndarray,
    y_test: np.ndarray,
    target_fnr: float,
    confidence: float = 0.95,
) -> Threshold:
    """The largest threshold whose validation misses k keep the Clopper-Pearson upper bound of the FN rate
    within `target_fnr` (a point estimate within the target is not enough: it exceeds it on test about
    half the time). Where no k does, even 0, the threshold admits no validation miss and `bound_met` is
    False; with no validation collision at all it is 0 (every configuration collides). Scored on the test
    split."""
    p_coll = np.sort(np.asarray(p_val)[np.asarray(y_val, bool)])
    n = len(p_coll)
    allowed = 0  # the bound grows with k: the largest k within the target, by bisection
    hi = n - 1
    while allowed < hi:
        mid = (allowed + hi + 1) // 2
        if fnr_upper_bound(mid, n, confidence) <= target_fnr:
            allowed = mid
        else:
            hi = mid - 1
    value = float(p_coll[allowed]) if n else 0.0  # no validation collision, no information: all collide
    misses = int(np.sum(p_coll < value))  # <= allowed: ties at the threshold count as caught
    upper = fnr_upper_bound(misses, n, confidence)
    y_test = np.asarray(y_test, bool)
    test_miss = int(np.sum(np.asarray(p_test)[y_test] < value))
    return Threshold(
        value=value,
        target_fnr=target_fnr,
        confidence=confidence,
        validation_collisions=n,
        validation_misses=misses,
        validation_fnr=misses / n if n else float("nan"),
        validation_fnr_upper=upper,
        bound_met=upper <= target_fnr,
        test_fnr=test_miss / y_test.sum(),
        test_fnr_upper=fnr_upper_bound(test_miss, int(y_test.sum()), confidence),
        test_fpr=float(np.mean(np.asarray(p_test)[~y_test] >= value)),
    )


@dataclass(frozen=True)
class HighThreshold:
    """The cascade's high threshold (collision without asking the exact checker iff p >= value): the
    smallest whose one-sided Clopper-Pearson upper bound of the validation false-positive rate is at most
    the target, with its test rate."""

    value: float
    target_fpr: float
    confidence: float
    validation_free: int
    validation_false_alarms: int  # free configurations with p >= value
    validation_fpr_upper: float
    test_fpr: float


def high_threshold(
    p_val: np.ndarray,
    y_val: np.ndarray,
    p_test: np.ndarray,
    y_test: np.ndarray,
    target_fpr: float,
    confidence: float = 0.95,
) -> HighThreshold:
    """The smallest threshold above all but k validation free configurations, k the largest whose
    Clopper-Pearson bound (the safe threshold's rule, on false alarms) is within `target_fpr`: just above
    the (k + 1)-th largest free probability. With no free validation configuration it is 1 (+ an ulp)."""
    free = np.sort(np.asarray(p_val, np.float64)[~np.asarray(y_val, bool)])[::-1]
    n = len(free)
    allowed = 0
    hi = n - 1
    while allowed < hi:
        mid = (allowed + hi + 1) // 2
        if fnr_upper_bound(mid, n, confidence) <= target_fpr:
            allowed = mid
        else:
            hi = mid - 1
    value = float(np.nextafter(free[allowed] if n else 1.0, np.inf))
    alarms = int(np.sum(free >= value))
    y_test = np.asarray(y_test, bool)
    return HighThreshold(
        value=value,
        target_fpr=target_fpr,
        confidence=confidence,
        validation_free=n,
        validation_false_alarms=alarms,
        validation_fpr_upper=fnr_upper_bound(alarms, n, confidence),
        test_fpr=float(np.mean(np.asarray(p_test)[~y_test] >= value)),
    )
