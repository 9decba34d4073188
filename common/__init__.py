"""What every role shares, and nothing of any role: config model, errors, role flags, process
lifecycle, clock, statistics, registries, the robot description."""
