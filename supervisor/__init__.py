"""Supervisor: timestamps all traffic and reports jitter, latency, gaps and deadline misses."""
