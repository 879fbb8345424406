"""Statistics of success counts: the Wilson score interval and the exact McNemar test of paired runs."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

#: the standard normal quantile of a two-sided 95 % interval
Z95 = 1.959963984540054


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval (fractions in [0, 1]) of ``successes`` out of ``n``; (0, 1) when n = 0.

    Unlike the normal approximation it stays inside [0, 1] and is not empty at 0 or n successes.
    """
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got {successes} of {n}")
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def sign_test_p(b: int, c: int) -> float:
    """Two-sided exact binomial (sign) test of ``b`` against ``c`` outcomes under p = 1/2: the
    probability of a split at least as uneven as b : c; 1 when b + c = 0."""
    if b < 0 or c < 0:
        raise ValueError(f"counts must be >= 0, got {b}, {c}")
    n = b + c
    if n == 0:
        return 1.0
    k = min(b, c)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2.0**n
    return min(1.0, 2.0 * tail)


@dataclass(frozen=True)
class PairedComparison:
    """Two controllers' successes on the same goals (episode i of each went to the same goal)."""

    n: int  #: paired episodes
    successes_a: int
    successes_b: int
    only_a: int  #: goals A reached and B did not
    only_b: int  #: goals B reached and A did not
    p_value: float  #: exact McNemar (sign test on the discordant pairs), two-sided

    def to_json(self) -> dict[str, float | int]:
        return {"n": self.n, "successes_a": self.successes_a, "successes_b": self.successes_b,
                "only_a": self.only_a, "only_b": self.only_b, "p_value": self.p_value}


def mcnemar_exact(a: Sequence[bool], b: Sequence[bool]) -> PairedComparison:
    """The exact McNemar test of the paired outcomes ``a[i]``, ``b[i]`` (same goal i)."""
    if len(a) != len(b):
        raise ValueError(f"paired outcomes need equal lengths, got {len(a)} and {len(b)}")
    only_a = sum(1 for x, y in zip(a, b, strict=True) if x and not y)
    only_b = sum(1 for x, y in zip(a, b, strict=True) if y and not x)
    return PairedComparison(n=len(a), successes_a=sum(map(bool, a)), successes_b=sum(map(bool, b)),
                            only_a=only_a, only_b=only_b, p_value=sign_test_p(only_a, only_b))
