"""The paper's table "computation results comparison" (C++, i7-7700K, MA86), printed beside the
measured one."""

from __future__ import annotations

# BOMP: I, F, T (s) and v*.
PAPER_BOMP = {
    "S1C1": (2.82, 0.30, 3.12, 17.14), "S1C2": (2.45, 0.27, 2.72, 13.07), "S1C3": (2.41, 0.36, 2.77, 17.33),
    "S2C1": (3.85, 0.30, 4.15, 15.73), "S2C2": (3.55, 0.27, 3.82, 19.40), "S2C3": (1.56, 0.62, 2.18, 14.88),
    "S3C1": (4.25, 0.49, 4.74, 17.36), "S3C2": (4.36, 0.32, 4.68, 14.55), "S3C3": (3.82, 0.44, 4.26, 19.65),
    "S4C1": (5.05, 0.45, 5.50, 16.58), "S4C2": (6.03, 0.59, 6.62, 17.81), "S4C3": (6.95, 0.35, 7.30, 18.35),
}
# MJAC: I is BOMP's ("∗"), then F, T (s) and v*.
PAPER_MJAC = {
    "S1C1": (42.46, 45.28, 16.52), "S1C2": (10.20, 12.65, 12.76), "S1C3": (17.40, 19.81, 17.18),
    "S2C1": (21.86, 25.71, 15.41), "S2C2": (14.81, 18.36, 19.13), "S2C3": (12.54, 14.10, 14.88),
    "S3C1": (33.22, 37.47, 16.65), "S3C2": (19.34, 23.70, 13.73), "S3C3": (57.08, 60.90, 18.11),
    "S4C1": (31.18, 36.23, 16.39), "S4C2": (42.68, 48.11, 14.64), "S4C3": (26.92, 33.87, 15.89),
}
# AC: I, F, T (s) and v*; None where AC failed (all in the initial stage).
PAPER_AC = {
    "S1C1": (86.43, 62.61, 149.04, 16.98), "S1C2": (96.34, 58.50, 154.84, 14.64), "S1C3": (83.15, 58.47, 141.62, 17.58),
    "S2C1": (94.01, 50.95, 144.96, 15.26), "S2C2": None, "S2C3": (80.82, 46.84, 127.66, 14.88),
    "S3C1": None, "S3C2": (132.64, 71.00, 203.64, 13.57), "S3C3": (123.78, 84.73, 208.51, 18.46),
    "S4C1": None, "S4C2": None, "S4C3": None,
}


def paper_total_s(method: str, case: str) -> float | None:
    """The paper's T for a method and case (None: not reported or failed)."""
    if method == "bomp" and case in PAPER_BOMP:
        return PAPER_BOMP[case][2]
    if method == "mjac" and case in PAPER_MJAC:
        return PAPER_MJAC[case][1]
    if method == "ac" and PAPER_AC.get(case):
        return PAPER_AC[case][2]
    return None
