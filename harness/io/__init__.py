"""Readers and writers: glTF, OBJ/PLY sequences, NPZ caches, PLY output, manifests, assets."""
