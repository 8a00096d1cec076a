"""`roboboat-view`: the Rerun sink of the telemetry key space (docs/telemetry.md#viewer)."""
