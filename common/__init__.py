"""The bottom layer every package may import: errors, the TOML reader, rotations, timing.

Nothing here imports ``devices``, ``sim``, ``render`` or ``interact``.
"""
