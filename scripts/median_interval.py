#!/usr/bin/env python3
"""The median of a few benchmark repetitions, with an interval for the median they sample.

    python3 scripts/median_interval.py 1.69 1.44 1.56 1.62 1.77
    -> median 1.620, 93.75 % interval [1.440, 1.770] (order statistics 1 and 5 of 5)

The interval is distribution-free: for n independent repetitions, the k-th smallest and k-th
largest values bracket the median of the distribution they come from with probability
1 - 2 P(Binomial(n, 1/2) <= k - 1), whatever that distribution is (a host's load is neither
normal nor stable). The narrowest pair with at least 90 % is printed, with its exact level:
93.75 % for 5 repetitions (the range), 96.09 % for 9 (the 2nd and 8th), none for fewer than 5.
Repetitions minutes apart on a shared machine are not quite independent (the load drifts), so
read it as the spread of that hour, not of the machine.

Checked by simulation (`--check`): 20,000 sets of 5 and of 9 draws from a skewed distribution
(lognormal) bracket its median at the stated levels.
"""
import math
import random
import statistics
import sys

LEVEL = 0.90


def interval(xs, level=LEVEL):
    """(low, high, coverage, k) or None when no pair of order statistics reaches `level`."""
    xs = sorted(xs)
    n = len(xs)
    best = None
    for k in range(1, n // 2 + 1):
        coverage = 1.0 - 2.0 * sum(math.comb(n, i) for i in range(k)) / 2.0**n
        if coverage >= level:
            best = (xs[k - 1], xs[n - k], coverage, k)
    return best


def describe(xs, fmt="%.3f"):
    """One line: the median and its interval (or why there is none)."""
    m = fmt % statistics.median(xs)
    iv = interval(xs)
    if iv is None:
        return "median %s (under 5 repetitions: no %d %% interval)" % (m, round(LEVEL * 100))
    lo, hi, cov, k = iv
    return "median %s, %.2f %% interval [%s, %s] (order statistics %d and %d of %d)" % (
        m, math.floor(cov * 10000) / 100, fmt % lo, fmt % hi, k, len(xs) + 1 - k, len(xs))


def check():
    rng = random.Random(1)
    for n in (5, 9):
        hits = trials = 0
        for _ in range(20000):
            xs = [rng.lognormvariate(0.5, 0.3) for _ in range(n)]
            lo, hi, cov, _ = interval(xs)
            hits += lo <= math.exp(0.5) <= hi
            trials += 1
        print("n = %d: %.4f of the intervals hold the median (stated %.4f)" % (n, hits / trials, cov))
        if hits / trials < cov - 0.01:
            sys.exit("the interval's coverage is below its stated level")


if __name__ == "__main__":
    if sys.argv[1:] == ["--check"]:
        check()
    elif len(sys.argv) < 2:
        sys.exit(__doc__)
    else:
        try:
            values = [float(v) for v in sys.argv[1:]]
        except ValueError as e:
            sys.exit("median_interval.py: expected numbers: %s" % e)
        print(describe(values))
