"""The training-free crowd (placement, plans per character, batched synthesis, export).

Empty until the crowd export; the one wing that may import both :mod:`torchtexture.style`
and :mod:`torchtexture.physics`.
"""
