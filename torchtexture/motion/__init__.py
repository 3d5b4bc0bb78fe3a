"""The data: skeletons and FK, motions, BVH read/write, the feet, and the DOF table.

Imports nothing of torchtexture's but :mod:`torchtexture.errors` and tiny shared helpers.
"""
