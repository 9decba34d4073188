"""Plant: the RedBot biped as a MuJoCo model or an FMU, behind one interface, with a hobby-servo model."""
