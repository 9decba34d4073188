"""Deployment over several hosts: the Zenoh router role, TLS certificates and access-control profiles,
the shipped Zenoh profiles, the container health check."""
