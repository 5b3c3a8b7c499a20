"""Interchange export of bakes: USD, glTF 2.0 binary and PC2 point caches (``smear export``)."""
