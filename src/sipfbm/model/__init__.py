"""The model: kinematics, the generated kernels, forward dynamics of any rig, linearization, the CasADi form.

Imports no simulator, controller or command line.
"""
