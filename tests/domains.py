"""The ROS domains of the DDS tests: the default range, and the rule that module ranges do not overlap."""

from __future__ import annotations

import pytest

DEFAULT_DOMAIN_IDS = range(160, 220)  # the node and harness tests: more than 20 of them


def check_domain_ranges(ranges: dict[str, range]) -> None:
    """Modules with ranges of their own share no ROS domain with another range (the default
    included), so that no two modules' DDS traffic meets."""
    distinct = {r for r in ranges.values()} | {DEFAULT_DOMAIN_IDS}
    for a in distinct:
        for b in distinct:
            if a != b and set(a) & set(b):
                owners = sorted(m for m, r in ranges.items() if r in (a, b))
                raise pytest.UsageError(f"ROS domain ranges {a} and {b} overlap ({', '.join(owners)})")
