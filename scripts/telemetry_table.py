"""Print the key-space table of docs/telemetry.md from links/telemetry.py (the one place
the key space is written; tests/test_telemetry_bus.py checks the page holds it).

    python scripts/telemetry_table.py
"""

from __future__ import annotations

from links import telemetry as keys


def rate_text(rate_hz: float | None) -> str:
    if rate_hz is None:
        return "on query (`get`)"
    return "on event" if rate_hz == 0 else f"{rate_hz:g} Hz"


def table() -> str:
    rows = ["| key `roboboat/<sysid>/…` | default rate | fields (unit in the name) | what |",
            "|---|---|---|---|"]
    for t in keys.TOPICS:
        fields = ", ".join(f"`{f}`" for f in t.fields)
        rows.append(f"| `{t.program}/{t.name}` | {rate_text(t.rate_hz)} | {fields} | {t.doc} |")
    return "\n".join(rows)


if __name__ == "__main__":
    print(table())
