# A plug-in plant: the class and its constructor's keyword arguments (Ts is the sampling period).
_target_: motor_plugin.DCMotor
name: dc_motor
Ts: 5.0e-3
J: 1.0e-3
c: 2.0e-5
