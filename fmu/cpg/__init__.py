"""SpikingCPG.fmu: the IFA network of a parameter file as a C co-simulation FMU (build.py builds it)."""
