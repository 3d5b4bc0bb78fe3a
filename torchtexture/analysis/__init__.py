"""What a take is made of: contacts and phases, frequency bands, style statistics, the
``info`` summary. Imports only :mod:`torchtexture.motion` (and the shared helpers)."""
