"""Sharing a tree with what it needs: its requirements (``requirements``), bundles
(``bundle``: pack and unpack, data only) and new plugins started from the shipped examples
(``scaffold``). Nothing here is on the edit commands' path."""
