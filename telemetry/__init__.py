"""The Zenoh edge both programs publish through (docs/telemetry.md): session options,
a rate-limited non-blocking publisher. The key space itself is links/telemetry.py."""
