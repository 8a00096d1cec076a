"""What a rehearsal is held to against the offline runner (docs/rehearsal.md#tolerances),
shared by the rehearsal test files."""

from __future__ import annotations

from pathlib import Path

from rehearsal.report import FIGURES
from tests.mavlink_vehicle_stub import REPO

THESIS = REPO / "missions" / "thesis"


def within(rehearsed: float, offline: float, rel: float, floor: float) -> bool:
    return abs(rehearsed - offline) <= max(rel * abs(offline), floor)


def assert_matches_offline(m: dict, ref: dict) -> None:
    """docs/rehearsal.md#tolerances: mean and max e_xy within 5 % or 5 mm; mean
    |e_psi| within 5 % or 0.05 deg."""
    for key in ("mean", "max"):
        assert within(m["e_xy_m"][key], ref["e_xy_m"][key], 0.05, 0.005), (
            f"e_xy {key}: rehearsal {m['e_xy_m'][key]:.4f} m vs offline "
            f"{ref['e_xy_m'][key]:.4f} m")
    assert within(m["e_psi_deg"]["mean"], ref["e_psi_deg"]["mean"], 0.05, 0.05), (
        f"mean |e_psi|: rehearsal {m['e_psi_deg']['mean']:.3f} deg vs offline "
        f"{ref['e_psi_deg']['mean']:.3f} deg")
    assert m["samples"] == ref["samples"]


def assert_figures(folder: Path) -> None:
    for name in FIGURES:
        data = (folder / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000, name
