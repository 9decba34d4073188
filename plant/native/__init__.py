"""The plant's compiled code: the servo model's C twin (servo.c) and the MuJoCo step loop (steps.c), built on
first use (build.library) and driven through ctypes (servo.NativeServoArray); the FMU build compiles the
same servo.c."""
