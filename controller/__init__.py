"""Controller: spiking IFA CPG, breeder GA, seed-B Matsuoka CPG and CA-CMAC (pure), plus a thin tick loop."""
