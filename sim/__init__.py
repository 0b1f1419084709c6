"""The MuJoCo virtual machine: the only package that imports mujoco and rerun."""
