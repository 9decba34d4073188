"""Seed A: IFA neurons, the RedBot network, burst detection, breeder GA, staged fitness, parameter files."""
