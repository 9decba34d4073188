"""RedBotPlant.fmu: C sources (MuJoCo C API + servo model) and the build step (fmu/plant/build.py)."""
