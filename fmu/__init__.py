"""FMU build: C sources, modelDescription and the build step for RedBotPlant.fmu and SpikingCPG.fmu."""
