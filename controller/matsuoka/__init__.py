"""Seed B: sine-output Matsuoka oscillator, its stability, the six-CPG ring, CA-CMAC, Huang gait plan, ZMP."""
