"""Telemetry for the unicycle: wire format, serial recording, decoding, replay against the twin."""
