"""Walking in the physics: the controller's CPG source and the MuJoCo plant in one process, in lock step
(no bus), and the evolution that scores gaits by walking them (Ray as the engine)."""
