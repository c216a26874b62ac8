"""The simulated arena: world model, scene generators, VLP-16 and RGB-D rendering, world service.

Import the submodules you need (`services.sim.scenes`, `.lidar`, `.camera`); this package
imports nothing heavy, so `services.sim.lidar` is the only place open3d is loaded.
"""
