"""Parity tests: each module checks one C re-implementation in fmu/ against the Python it re-implements."""
