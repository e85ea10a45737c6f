"""selfmotion: redundant robot arms controlled through FMI co-simulation.

The repository's top folders are installed as the subpackages of this one name:
`selfmotion.robot` (arm models), `selfmotion.fmu` (the FMU build), `selfmotion.controllers`
(control laws) and `selfmotion.cosim` (the co-simulation master and its command line).
"""
