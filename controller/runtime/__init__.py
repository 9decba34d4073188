"""The real-time side of the controller: tick loop, live re-configuration, the role process."""
